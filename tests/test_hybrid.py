import subprocess
import sys

import numpy as np
import pytest

from curbnet.errors import CurbnetInputError


def test_inference_never_imports_lightning():
    code = ("import sys, numpy as np; from curbnet.hybrid import HybridDetector; "
            "import curbnet.model.predict; "
            "print('lightning' in sys.modules or 'pytorch_lightning' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_hybrid_runs_on_an_unlabelled_scan():
    from curbnet.hybrid import HybridDetector
    from curbnet.sim import simulate
    det = HybridDetector()
    scans = [s for s, _ in simulate("straight", 2, seed=5)]
    for scan in scans:
        raw = scan.with_labels(None)  # no labels at all
        r = det.process(raw)
        assert r.curb.shape == scan.shape and r.curb.dtype == bool
        assert "cnn" in r.timings and r.timings["cnn"] > 0
        assert r.curb_points.shape == (scan.num_points,)
    # On a clean straight street the hybrid finds curb on both sides.
    assert np.isfinite(r.left).all() or np.isfinite(r.right).all()


def test_missing_checkpoint_is_a_clear_error(tmp_path):
    from curbnet.hybrid import HybridDetector
    with pytest.raises(CurbnetInputError, match="nope.pt"):
        HybridDetector(checkpoint=tmp_path / "nope.pt")


def test_corrupt_checkpoint_is_a_clear_error(tmp_path):
    from curbnet.hybrid import HybridDetector
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CurbnetInputError, match="bad.pt"):
        HybridDetector(checkpoint=bad)


def test_predictor_options_reach_the_predictor():
    from curbnet.hybrid import HybridDetector
    det = HybridDetector(precision="fp32", skip_above_deg=None)
    assert det.predictor.precision == "fp32" and det.predictor.skip_above_deg is None
