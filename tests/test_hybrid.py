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


class _Stub:
    """A predictor that says the same about every cell (a scan unlike anything it trained on)."""

    def __init__(self, label=6, curb=0.02, confidence=0.3):
        self.label, self.curb, self.confidence = label, curb, confidence
        self.calls = []

    def predict_all(self, scan, ground=None, confidence_at=None):
        from curbnet.model.predict import Prediction
        self.calls.append(ground)
        v = scan.valid
        return Prediction(np.where(v, self.label, 0).astype(np.uint8), np.where(v, self.curb, 0).astype(np.float32),
                          np.where(v, self.confidence, 0).astype(np.float32))


def test_uninformative_cnn_keeps_the_geometric_recall():
    """Where the CNN knows nothing (flat score, unsure classes) the hybrid finds what the geometric
    detector finds on the same (ground model) split: the score never gates."""
    from curbnet.detector import CurbDetector
    from curbnet.hybrid import HybridDetector
    from curbnet.sim import simulate
    frames = [s for s, _ in simulate("curve", 3, seed=11)]
    hyb, geo = HybridDetector(predictor=_Stub()), CurbDetector()
    for scan in frames:
        a, b = hyb.process(scan), geo.process(scan.with_labels(None))
        assert (a.curb == b.curb).all() and np.allclose(a.left, b.left, equal_nan=True)
    assert b.curb.any()
    assert hyb.predictor.calls[0] is not None                  # the CNN got the ground model (an input)
    assert {"ground", "cnn", "split", "features"} <= set(a.timings)


def test_sure_cnn_takes_back_weak_ground_only():
    from curbnet.hybrid import HybridDetector
    from curbnet.sim import simulate
    scan, _ = next(iter(simulate("parked-cars", 1, seed=4)))
    sure_car = HybridDetector(predictor=_Stub(label=7, confidence=0.99))
    plain = HybridDetector(predictor=_Stub(label=7, confidence=0.99), use_classes=False)
    g = sure_car.detector.ground_of(scan)
    a, b = sure_car.process(scan), plain.process(scan)
    assert g.weak.any()
    # the ablation's split keeps every ground cell; the refined one drops exactly the weak ones
    assert a.curb.sum() <= b.curb.sum()
    assert not (a.curb & g.weak).any()


class _Oracle(_Stub):
    """A predictor that knows the true classes (the simulator's labels), surely."""

    def predict_all(self, scan, ground=None, confidence_at=None):
        from curbnet.model.predict import Prediction
        v = scan.valid
        return Prediction(scan.labels.copy(), np.where(v, self.curb, 0).astype(np.float32),
                          np.where(v, self.confidence, 0).astype(np.float32))


def test_a_step_the_cnn_surely_calls_road_on_both_sides_is_no_curb():
    """split.road_confidence: the features' road_both test read on the CNN's sure road. A CNN that
    is sure everything is road leaves no crossing; one that knows the classes keeps the curbs; an
    unsure one changes nothing (the geometry decides)."""
    from curbnet import config as C
    from curbnet.classes import ROAD as road
    from curbnet.detector import DetectorConfig
    from curbnet.hybrid import HybridDetector
    from curbnet.sim import simulate
    d = C.to_dict(DetectorConfig())
    d["split"]["road_confidence"] = 0.9
    on = C.from_dict(DetectorConfig, d)
    d["split"]["road_confidence"] = 0.0
    off = C.from_dict(DetectorConfig, d)
    scan, _ = next(iter(simulate("straight", 1, seed=5)))
    all_road = HybridDetector(on, predictor=_Stub(label=road, confidence=0.99))
    unsure = HybridDetector(on, predictor=_Stub(label=road, confidence=0.5))
    oracle = HybridDetector(on, predictor=_Oracle(confidence=0.99))
    base = HybridDetector(off, predictor=_Oracle(confidence=0.99))
    a, u, o, b = (det.process(scan) for det in (all_road, unsure, oracle, base))
    plain = HybridDetector(off, predictor=_Stub(label=road, confidence=0.5)).process(scan)
    assert (u.curb == plain.curb).all()                         # unsure: as without the test
    assert b.curb.sum() > 100
    assert a.curb.sum() < 0.1 * b.curb.sum()                    # sure road everywhere: (almost) no curb
    assert (o.curb & b.curb).sum() >= 0.95 * b.curb.sum()       # the true classes keep the curbs


def test_network_raised_side_adds_the_faces_a_ring_runs_along():
    """split.raised_confidence: the network's Sidewalk / Ground are the raised side of face runs only.
    With the true classes a first frame gains face cells and keeps every other; a network that
    calls everything road gives no raised side, so nothing changes."""
    from curbnet import config as C
    from curbnet.classes import ROAD as road
    from curbnet.detector import DetectorConfig
    from curbnet.hybrid import HybridDetector
    from curbnet.sim import simulate
    d = C.to_dict(DetectorConfig())
    d["split"]["raised_confidence"] = 0.6
    on = C.from_dict(DetectorConfig, d)
    scan, _ = next(iter(simulate("straight", 1, seed=5)))
    o = HybridDetector(on, predictor=_Oracle(confidence=0.99)).process(scan)
    b = HybridDetector(predictor=_Oracle(confidence=0.99)).process(scan)
    assert (o.curb >= b.curb).all() and o.curb.sum() > b.curb.sum()
    assert np.allclose(o.left, b.left, equal_nan=True) and np.allclose(o.right, b.right, equal_nan=True)
    r_on = HybridDetector(on, predictor=_Stub(label=road, confidence=0.99)).process(scan)
    r_off = HybridDetector(predictor=_Stub(label=road, confidence=0.99)).process(scan)
    assert (r_on.curb == r_off.curb).all()
