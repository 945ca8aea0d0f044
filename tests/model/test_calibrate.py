"""Curb score calibration: Platt scaling recovers a known miscalibration, the checkpoint carries it, the
predictor applies it; reliability bins."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from curbnet.errors import CurbnetInputError
from curbnet.model.calibrate import calibrate_checkpoint, fit_platt, reliability, sigmoid
from curbnet.model.checkpoint import curb_calibration, load_checkpoint


def test_platt_recovers_a_known_scaling():
    rng = np.random.default_rng(0)
    z = rng.normal(-3, 2, 200_000)
    t = rng.random(z.size) < sigmoid(0.5 * z - 1.0)          # truth drawn from sigmoid(0.5 z - 1)
    a, b = fit_platt(z, t)
    assert a == pytest.approx(0.5, abs=0.03) and b == pytest.approx(-1.0, abs=0.08)
    before, after = reliability(sigmoid(z), t), reliability(sigmoid(a * z + b), t)
    assert after["ece"] < 0.01 < before["ece"] and sum(after["count"]) == z.size
    with pytest.raises(CurbnetInputError, match="curb and non-curb"):
        fit_platt(z, np.zeros(z.size, bool))


def test_calibrated_checkpoint_is_applied_and_stays_safe(tmp_path):
    from curbnet.model import LabelPredictor
    from test_model import _saved, tiny_scan
    path, _ = _saved(tmp_path)
    frames = [tiny_scan(i) for i in range(3)]
    cal = calibrate_checkpoint(path, tmp_path / "cal.pt", frames, threads=1)
    assert cal["method"] == "platt" and cal["a"] > 0 and cal["curb_cells"] > 0
    blob = torch.load(tmp_path / "cal.pt", weights_only=True)            # still plain data
    assert curb_calibration(blob) == (cal["a"], cal["b"])
    load_checkpoint(tmp_path / "cal.pt")
    raw = LabelPredictor.from_checkpoint(path, precision="fp32")
    calib = LabelPredictor.from_checkpoint(tmp_path / "cal.pt", precision="fp32")
    scan = frames[0][0]
    hwk, r0 = raw.logits_of(scan)
    want = sigmoid(cal["a"] * hwk[..., -1].numpy() + cal["b"])[scan.valid[r0:]]
    got = calib.predict(scan)[1][r0:][scan.valid[r0:]]
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_a_broken_calibration_is_one_line():
    with pytest.raises(CurbnetInputError, match="calibration"):
        curb_calibration({"calibration": {"a": -1.0, "b": 0.0}}, "x.pt")
    with pytest.raises(CurbnetInputError, match="calibration"):
        curb_calibration({"calibration": {"a": "x"}}, "x.pt")
    assert curb_calibration({}) == (1.0, 0.0)
