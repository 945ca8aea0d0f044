"""RangeNet's forward through ONNX Runtime (float32): on CPUs without AMX it runs the same network
about a quarter faster than torch's oneDNN path (`infer.InferenceNet`; measured in the README).

The ONNX file is derived from a checkpoint (`export`, which needs the `onnx` package, an export-time
dependency only) and lives beside it (`rangenet.pt` -> `rangenet.onnx`); it records a digest of the
weights it was exported from (`weights_digest`), so a retrained checkpoint is never paired with a
stale export: `LabelPredictor` then runs torch. The graph takes the cell-major (1, h, W, C) input
`inputs.scan_to_tensor` builds and returns (1, h, W, K + 1) logits, the layout the decode reads,
so no copy is made on either side; rows and width are dynamic.

    python -m curbnet.model.onnx_backend [CHECKPOINT]       # writes CHECKPOINT.onnx
    python -m curbnet.model.int8 [CHECKPOINT]                # writes CHECKPOINT.int8.onnx (needs the data)

The int8 export (`quantize`) is ONNX Runtime's static quantization of the float32 one (QDQ:
per-channel int8 weights, uint8 activations, MinMax ranges), with the head, the last convolution
that writes the logits, kept in float32. Its ranges come from the network's inputs on scans of
the training side only (`int8.calibration_inputs`: PandaSet 002 frames 00-40, every fifth, and
simulated validation streets, seed 50000, on both shipped sensors). It runs the forward ~6-8 ms
faster on 2 cores without VNNI (47 and 57 x 1856 cells) and is what `LabelPredictor` takes by
default where it is present (precision "auto", CPUs without AMX; docs/results.md, "The forward in
int8 with its head in float32").
"""
from __future__ import annotations

import copy
import hashlib
import io
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..errors import CurbnetInputError
from .net import RangeNet, fuse_bn

DIGEST_KEY = "curbnet_weights_digest"
PRECISION_KEY = "curbnet_precision"      # "int8" in the int8 export; absent in the float32 one


def weights_digest(net: nn.Module) -> str:
    """sha256 (hex, 16 chars) of a model's state dict, keys and values in order. Digest the weights as
    trained (the checkpoint's, BatchNorm not folded): folding is arithmetic whose last bit depends on
    the CPU's SIMD (measured: the shipped export's folded digest did not match on an AMD EPYC with
    AVX2, so the predictor silently fell back to torch there)."""
    h = hashlib.sha256()
    for k, v in net.state_dict().items():
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


class _CellMajor(nn.Module):
    """RangeNet on a (1, h, W, C) input, logits out as (1, h, W, K + 1): the predictor's layouts."""

    def __init__(self, net: RangeNet):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)


def export(net: RangeNet, path: str | Path | None = None, digest: str | None = None) -> bytes:
    """The ONNX bytes of a RangeNet (BatchNorm folded, eval), with the digest of the weights as given
    (`weights_digest`: pass the checkpoint's model, not a folded one, or give `digest`); written
    atomically to `path` if given. Needs the `onnx` package (torch's exporter imports it)."""
    try:
        import onnx
    except ImportError:
        raise CurbnetInputError("onnx export", "needs the onnx package (pip install onnx==1.23.2)") from None
    digest = weights_digest(net) if digest is None else digest
    net = fuse_bn(copy.deepcopy(net).eval())
    buf = io.BytesIO()
    x = torch.zeros(1, 8, 64, net.downs[0][0][0].in_channels)   # (1, h, W, C) example
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")               # the TorchScript exporter's deprecation notices
        torch.onnx.export(_CellMajor(net), (x,), buf, input_names=["x"], output_names=["logits"],
                          dynamic_axes={"x": {1: "h", 2: "w"}, "logits": {1: "h", 2: "w"}},
                          dynamo=False, opset_version=17)
    model = onnx.load_from_string(buf.getvalue())
    entry = model.metadata_props.add()
    entry.key, entry.value = DIGEST_KEY, digest
    return _written(model.SerializeToString(), path)


def quantize(model: str | Path | bytes, inputs: list[np.ndarray], path: str | Path | None = None) -> bytes:
    """The int8 export of a float32 one (see the module docstring), with its weights digest; written
    atomically to `path` if given.

    model : the float32 export (`export`'s bytes, or its file)
    inputs : (1, h, W, C) float32 network inputs (`OrtNet`'s layout) whose ranges set the activations'
    """
    try:
        import onnx
        from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat,
                                              QuantType, quantize_static)
    except ImportError:
        raise CurbnetInputError("onnx int8 export", "needs onnx and onnxruntime (pip install onnx==1.23.2)") from None
    if not inputs:
        raise CurbnetInputError("onnx int8 export", "no calibration inputs")
    src = onnx.load_from_string(model) if isinstance(model, bytes) else onnx.load(str(model))
    convs = [n.name for n in src.graph.node if n.op_type == "Conv"]

    class Inputs(CalibrationDataReader):
        def __init__(self) -> None:
            self.it = iter(inputs)

        def get_next(self):
            x = next(self.it, None)
            return None if x is None else {"x": np.ascontiguousarray(x, dtype=np.float32)}

    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        f32, q8 = Path(tmp) / "f32.onnx", Path(tmp) / "int8.onnx"
        onnx.save(src, str(f32))
        # The head (the last Conv) stays float32: the logits' step there is what the decode reads.
        quantize_static(str(f32), str(q8), Inputs(), quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        calibrate_method=CalibrationMethod.MinMax, nodes_to_exclude=convs[-1:])
        out = onnx.load(str(q8))
    del out.metadata_props[:]
    for p in src.metadata_props:
        entry = out.metadata_props.add()
        entry.key, entry.value = p.key, p.value
    entry = out.metadata_props.add()
    entry.key, entry.value = PRECISION_KEY, "int8"
    return _written(out.SerializeToString(), path)


def _written(data: bytes, path: str | Path | None) -> bytes:
    """`data`, written atomically to `path` first if given (an export, `export` or `quantize`)."""
    if path is not None:
        from ..io.atomic import atomic_path
        with atomic_path(Path(path)) as tmp:
            Path(tmp).write_bytes(data)
    return data


def available() -> bool:
    try:
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


class OrtNet:
    """An ONNX Runtime session of an exported RangeNet; call like `infer.InferenceNet`.

    Parameters
    ----------
    model : the ONNX file (path) or its bytes
    threads : intra-op threads of the session (ORT's own pool, independent of torch's)

    Call with a (1, C, h, W) float32 tensor (any memory layout; the predictor's is cell-major, no
    copy then); returns (h, W, K + 1) float32 logits, cell-major.
    """

    def __init__(self, model: str | Path | bytes, threads: int = 1):
        import onnxruntime as ort
        so = ort.SessionOptions()
        so.intra_op_num_threads = int(threads)
        so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.log_severity_level = 3                     # warnings about unused initializers are not the user's
        if threads > 1:
            # The pool's threads sleep when a run ends instead of spinning for work: the stages after
            # the CNN run on the caller's thread, and a spinning worker on the other core (a
            # hyperthread sibling here) slowed them. PandaSet 002, `curbnet bench --labels model`,
            # 2 threads, 8 interleaved runs each: total 104.8 ms spinning, 93.1 ms not (CNN 50.9 / 48.1,
            # features 14.6 / 13.2 ms); 1 thread 125.0 ms.
            so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        src = model if isinstance(model, bytes) else str(model)
        try:
            self.session = ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise CurbnetInputError(model if not isinstance(model, bytes) else "onnx model",
                                    f"not a loadable ONNX model ({type(exc).__name__})") from None
        meta = self.session.get_modelmeta().custom_metadata_map
        self.digest = meta.get(DIGEST_KEY)                    # the weights it was exported from
        self.precision = meta.get(PRECISION_KEY, "fp32")      # "fp32" or "int8"
        self.threads = int(threads)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        nhwc = np.ascontiguousarray(x.permute(0, 2, 3, 1).numpy())   # (1, h, W, C): a view when cell-major
        y = self.session.run(None, {"x": nhwc})[0]                    # (1, h, W, K + 1)
        return torch.from_numpy(y[0])


def onnx_path(checkpoint: str | Path) -> Path:
    """Where a checkpoint's ONNX export lives: beside it, suffix .onnx."""
    return Path(checkpoint).with_suffix(".onnx")


def int8_path(checkpoint: str | Path) -> Path:
    """Where a checkpoint's int8 export lives: beside it, suffix .int8.onnx."""
    return Path(checkpoint).with_suffix(".int8.onnx")


def main(argv: list[str] | None = None) -> int:
    import argparse
    from .checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
    ap = argparse.ArgumentParser(description="export a RangeNet checkpoint to ONNX, beside it (for ONNX Runtime inference)")
    ap.add_argument("checkpoint", nargs="?", default=str(DEFAULT_CHECKPOINT))
    ap.add_argument("--out", default=None, help="default: CHECKPOINT with suffix .onnx")
    a = ap.parse_args(argv)
    model, _, _ = load_checkpoint(a.checkpoint)
    out = Path(a.out) if a.out else onnx_path(a.checkpoint)
    export(model, out)
    print(f"wrote {out} (weights {weights_digest(model)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
