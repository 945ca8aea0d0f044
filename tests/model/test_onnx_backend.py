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


def test_shipped_int8_export_is_of_the_shipped_weights_and_the_default_without_amx():
    """`python -m curbnet.model.int8` after every change of curbnet/weights/rangenet.pt."""
    from curbnet.model.infer import bf16_is_fast
    from curbnet.model.onnx_backend import int8_path
    assert int8_path(DEFAULT_CHECKPOINT).is_file()
    q8 = LabelPredictor.from_checkpoint(precision="int8")
    assert (q8.precision, q8.backend, q8.net.precision) == ("int8", "onnxruntime", "int8")
    assert q8.net.digest == q8.weights_digest
    if not bf16_is_fast():
        assert LabelPredictor.from_checkpoint().precision == "int8"
    f32 = LabelPredictor.from_checkpoint(precision="fp32")
    scan = street()
    a, b = q8.predict_all(scan, None, scan.valid), f32.predict_all(scan, None, scan.valid)
    on = scan.valid
    assert (a.labels[on] == b.labels[on]).mean() > 0.97            # measured 0.985 on random input
    assert np.abs(a.curb[on] - b.curb[on]).mean() < 0.02


def test_int8_export_round_trips_and_a_stale_one_is_never_used(tmp_path):
    pytest.importorskip("onnx")
    from curbnet.model import onnx_backend
    path = tiny_checkpoint(tmp_path, 0)
    model = load_checkpoint(path)[0]
    rng = np.random.default_rng(0)
    inputs = [rng.standard_normal((1, 5, 32, 6)).astype(np.float32) for _ in range(4)]
    onnx_backend.quantize(onnx_backend.export(model), inputs, onnx_backend.int8_path(path))
    pred = LabelPredictor.from_checkpoint(path, columns=None)
    assert (pred.precision, pred.backend) == ("int8", "onnxruntime") or pred.precision == "bf16"
    ref = LabelPredictor.from_checkpoint(path, precision="fp32", backend="torch", columns=None)
    x = torch.from_numpy(inputs[0]).permute(0, 3, 1, 2)[0]
    y8, y32 = pred.logits(x).detach().numpy(), ref.logits(x).detach().numpy()
    assert np.abs(y8 - y32).max() < 0.1 * np.abs(y32).max()        # int8 steps, not another network
    # The int8 file handed over as the float32 export is not run as float32.
    assert LabelPredictor(model, ref.stats, precision="fp32", onnx_model=onnx_backend.int8_path(path)).backend == "torch"
    other = tiny_checkpoint(tmp_path, 1)                           # other weights, the old int8 export beside them
    onnx_backend.int8_path(path).rename(onnx_backend.int8_path(other))
    assert LabelPredictor.from_checkpoint(other, precision="auto").precision in ("fp32", "bf16")
    with pytest.raises(CurbnetInputError, match="not the int8 export"):
        LabelPredictor.from_checkpoint(other, precision="int8")
    with pytest.raises(CurbnetInputError, match="onnxruntime backend"):
        LabelPredictor.from_checkpoint(other, precision="int8", backend="torch")
    with pytest.raises(CurbnetInputError, match="int8 export beside"):
        LabelPredictor.from_checkpoint(tiny_checkpoint(tmp_path, 2), precision="int8")
    with pytest.raises(CurbnetInputError, match="no calibration inputs"):
        onnx_backend.quantize(onnx_backend.export(model), [])


def test_int8_command_without_the_data_is_a_one_line_error(tmp_path, capsys):
    from curbnet.model import int8
    path = tiny_checkpoint(tmp_path, 0)
    assert int8.main([str(path), "--data", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "nowhere" in err and "PandaSet 002" in err
    assert not onnx_path(path).exists() and not onnx_path(path).with_suffix(".int8.onnx").exists()
