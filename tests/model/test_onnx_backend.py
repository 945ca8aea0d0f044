"""ONNX Runtime inference: the shipped export matches the shipped weights; a stale export is never used."""
from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("onnxruntime")

from curbnet.errors import CurbnetInputError
from curbnet.model import LabelPredictor, ModelConfig
from curbnet.model.checkpoint import load_checkpoint, save_checkpoint
from curbnet.model.inputs import CHANNELS, NormStats
from curbnet.model.onnx_backend import OrtNet, onnx_path, weights_digest
from curbnet.model.predict import DEFAULT_CHECKPOINT


def street():
    from curbnet.sim import simulate
    return next(iter(simulate("straight", 1, seed=4)))[0]


def test_shipped_export_is_of_the_shipped_weights_and_agrees_with_torch():
    """`python -m curbnet.model.onnx_backend` after every change of curbnet/weights/rangenet.pt."""
    assert onnx_path(DEFAULT_CHECKPOINT).is_file()
    ort = LabelPredictor.from_checkpoint(precision="fp32")
    assert ort.backend == "onnxruntime"
    ref = LabelPredictor.from_checkpoint(precision="fp32", backend="torch", compiled=False)
    scan = street()
    a, b = ort.predict_all(scan, None, scan.valid), ref.predict_all(scan, None, scan.valid)
    assert (a.labels == b.labels).mean() > 0.9999
    np.testing.assert_allclose(a.curb, b.curb, atol=1e-4)
    np.testing.assert_allclose(a.confidence, b.confidence, atol=1e-4)


def tiny_checkpoint(tmp_path, seed: int):
    torch.manual_seed(seed)
    cfg = ModelConfig(widths=(8, 12), blocks=(0, 1))
    stats = NormStats((0.0,) * 6, (1.0,) * 6, channels=CHANNELS)
    return save_checkpoint(tmp_path / f"m{seed}.pt", cfg.build(), cfg, stats)


def test_stale_export_falls_back_to_torch_and_export_round_trips(tmp_path):
    pytest.importorskip("onnx")
    from curbnet.model import onnx_backend
    path = tiny_checkpoint(tmp_path, 0)
    assert LabelPredictor.from_checkpoint(path, precision="fp32").backend == "torch"    # no export beside it
    pred = LabelPredictor.from_checkpoint(path, precision="fp32", backend="onnxruntime")  # exported in memory
    assert pred.backend == "onnxruntime"
    onnx_backend.main([str(path)])
    assert LabelPredictor.from_checkpoint(path, precision="fp32").backend == "onnxruntime"
    net = OrtNet(onnx_path(path))
    assert net.digest == pred.weights_digest == weights_digest(load_checkpoint(path)[0])
    x = torch.randn(1, 6, 5, 32)
    np.testing.assert_allclose(net(x).numpy(), pred.model(x)[0].permute(1, 2, 0).detach().numpy(), atol=1e-4)
    other = tiny_checkpoint(tmp_path, 1)                                 # other weights, the old export beside them
    onnx_path(path).rename(onnx_path(other))
    assert LabelPredictor.from_checkpoint(other, precision="fp32").backend == "torch"
    with pytest.raises(CurbnetInputError, match="float32"):
        LabelPredictor.from_checkpoint(other, precision="bf16", backend="onnxruntime")
    with pytest.raises(CurbnetInputError, match="backend"):
        LabelPredictor.from_checkpoint(other, backend="tensorrt")
