"""The scans whose network inputs set the int8 export's activation ranges (`onnx_backend.quantize`).

Only the training side: PandaSet 002 frames 00-40 (every fifth, of the training frames 00-44) and
simulated validation streets (seed 50000: the curve, parked cars with driveways and the
intersection, frames 0, 3 and 6 of each) on the Pandar64 and on the HDL-64E, 27 scans. Neither the
002 test frames, the SemanticKITTI frame nor the generalization seeds (>= 90000) are read. The
inputs are those the hybrid gives the network (its ground model's height channel, the HDL-64E's
columns resampled to the network's), recorded as it runs each sequence in order.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import CurbnetInputError

PANDASET_FRAMES = range(0, 45, 5)                            # 002 training frames read
SIM_STREETS = ("curve", "parked-driveways", "intersection")
SIM_SEED = 50000                                             # validation seeds: 50000-53000
SIM_FRAMES, SIM_KEEP = 7, (0, 3, 6)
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
    from ..detector import DetectorConfig
    from ..hybrid import HybridDetector
    from ..io import load_sequence
    from ..sim.generate import simulate
    root = Path(data if data is not None else os.environ.get("CURBNET_DATA", "../shared/data"))
    seq = root / "pandaset" / "002"
    if not seq.is_dir():
        raise CurbnetInputError(seq, "no PandaSet 002 here: the int8 ranges are taken from its training frames")
    cfg = DetectorConfig(threads=1)

    def hybrid() -> tuple[HybridDetector, _Recorder]:
        det = HybridDetector(cfg, checkpoint, precision="fp32")
        rec = _Recorder(det.predictor.net)
        det.predictor.net = rec
        return det, rec

    det, rec = hybrid()
    frames = list(load_sequence(seq))
    for k in PANDASET_FRAMES:
        det.process(frames[k])
    inputs = list(rec.inputs)
    for sensor in SIM_SENSORS:
        for street in SIM_STREETS:
            det, rec = hybrid()
            for scan, _ in simulate(street, SIM_FRAMES, SIM_SEED, sensor=sensor):
                det.process(scan)
            inputs += [rec.inputs[i] for i in SIM_KEEP]
    return inputs
