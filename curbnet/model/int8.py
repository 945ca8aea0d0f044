"""The int8 export's activation ranges: the scans they come from, and the command that writes it.

    python -m curbnet.model.int8 [CHECKPOINT] [--data ROOT]   # writes CHECKPOINT.int8.onnx

`onnx_backend.quantize` makes the export; its ranges come from the network's inputs on scans of
the training side only: PandaSet 002 frames 00-40 (every fifth, of the training frames 00-44) and
simulated validation streets (seed 50000: the curve, parked cars with driveways and the
intersection, frames 0, 3 and 6 of each) on the Pandar64 and on the HDL-64E, 27 scans. Neither the
002 test frames, the SemanticKITTI frame nor the generalization seeds (>= 90000) are read. The
inputs are those the hybrid gives the network (the configured ground model's channel, the
HDL-64E's columns resampled to the network's).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ..errors import CurbnetInputError

PANDASET_FRAMES = range(0, 45, 5)                            # 002 training frames read
SIM_STREETS = ("curve", "parked-driveways", "intersection")
SIM_SEED = 50000                                             # validation seeds: 50000-53000
SIM_FRAMES = (0, 3, 6)
SIM_SENSORS = ("pandar64", "hdl64")


class _Recorder:
    """Calls the predictor's net and keeps each (1, h, W, C) float32 input it is given."""

    def __init__(self, net) -> None:
        self.net, self.inputs = net, []

    def __call__(self, x):
        self.inputs.append(np.ascontiguousarray(x.permute(0, 2, 3, 1).numpy()).copy())
        return self.net(x)


def calibration_inputs(checkpoint: str | Path | None = None, data: str | Path | None = None) -> list[np.ndarray]:
    """The network inputs of the calibration scans (module docstring): a list of (1, h, W, C) float32.

    checkpoint : RangeNet checkpoint (None: the shipped one); its float32 forward runs the scans
    data : data root holding pandaset/002 (None: $CURBNET_DATA, else ../shared/data)
    """
    from ..io import data_root, load_sequence
    from ..sim.generate import simulate
    from ..stages.ground import GroundConfig, GroundModeller
    from .predict import LabelPredictor
    root = Path(data) if data is not None else data_root()
    seq = root / "pandaset" / "002"
    if not seq.is_dir():
        raise CurbnetInputError(seq, "no PandaSet 002 here: the int8 ranges are taken from its training frames")
    pred = LabelPredictor.from_checkpoint(checkpoint, precision="fp32")
    rec = _Recorder(pred.net)
    pred.net = rec
    ground = GroundModeller(GroundConfig())                  # the detector's default ground model

    def run(scan) -> None:
        g = ground(scan.xyz, scan.valid)
        pred.predict_all(scan, g, g.ground)                  # as the hybrid asks (HybridDetector.predict)

    frames = list(load_sequence(seq))
    for k in PANDASET_FRAMES:
        run(frames[k])
    for sensor in SIM_SENSORS:
        for street in SIM_STREETS:
            for i, (scan, _) in enumerate(simulate(street, max(SIM_FRAMES) + 1, SIM_SEED, sensor=sensor)):
                if i in SIM_FRAMES:
                    run(scan)
    return rec.inputs


def main(argv: list[str] | None = None) -> int:
    import argparse
    from .checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
    from .onnx_backend import OrtNet, available, export, int8_path, onnx_path, quantize, weights_digest
    ap = argparse.ArgumentParser(description="write a RangeNet checkpoint's int8 export beside it (ONNX Runtime)")
    ap.add_argument("checkpoint", nargs="?", default=str(DEFAULT_CHECKPOINT))
    ap.add_argument("--out", default=None, help="default: CHECKPOINT with suffix .int8.onnx")
    ap.add_argument("--data", type=Path, default=None, help="data root (default: $CURBNET_DATA or ../shared/data)")
    a = ap.parse_args(argv)
    try:
        model, _, _ = load_checkpoint(a.checkpoint)
        digest = weights_digest(model)
        inputs = calibration_inputs(a.checkpoint, a.data)   # first: without the data nothing is written
        # Quantized from the float32 export beside the checkpoint (exported first where missing or stale).
        f32 = onnx_path(a.checkpoint)
        src = f32 if f32.is_file() and available() and OrtNet(f32).digest == digest else export(model, f32)
        out = Path(a.out) if a.out else int8_path(a.checkpoint)
        quantize(src, inputs, out)
    except CurbnetInputError as err:
        print(f"curbnet.model.int8: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out} (int8, head in float32, weights {digest}; activation ranges from {len(inputs)} scans)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
