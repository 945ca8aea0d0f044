"""Each baseline finds a clean synthetic curb (tests/synthetic_scan.py: curbs at y = +-5 m, 15 cm)."""
import numpy as np
import pytest

from curbnet.baselines import LearnedDetector, SeedDetector, SunDetector, WangDetector, ZhangDetector
from curbnet.baselines.common import RingWindows
from curbnet.baselines.zhang2018 import ZhangConfig, ground_plane, road_sectors
from curbnet.hybrid import HybridDetector
from curbnet.stages.road_angles import RoadAnglesConfig
from synthetic_scan import make_scan, straight_sequence


@pytest.fixture(scope="module")
def clean():
    return list(straight_sequence(3, noise=0.005))


def _near_curb(scan, mask, tol=0.3):
    """Share of the mask's cells within tol (m) of the curb lines y = +-5."""
    y = scan.xyz[..., 1][mask & scan.valid]
    return float((np.abs(np.abs(y) - 5.0) <= tol).mean()) if y.size else 0.0


def _finds_curb(det, scans):
    det.reset()
    for scan in scans:
        r = det.process(scan)
    assert r.curb.sum() > 50
    assert _near_curb(scans[-1], r.curb) > 0.8                          # the points are on the curbs
    assert abs(r.left[2] - 5.0) < 0.3 and abs(r.right[2] + 5.0) < 0.3   # both sides fitted there
    assert abs(r.left[1]) < 0.05 and abs(r.right[1]) < 0.05             # and parallel to the road
    assert r.timings and all(v >= 0 for v in r.timings.values())
    return r


@pytest.mark.parametrize("cls", [SeedDetector, WangDetector, SunDetector, ZhangDetector])
def test_geometric_baselines_find_a_clean_curb(clean, cls):
    _finds_curb(cls(), clean)


def test_no_curb_no_fit():
    flat = make_scan(curb_height=0.0, noise=0.005)
    for cls in (WangDetector, SunDetector, ZhangDetector):
        r = cls().process(flat)
        assert not np.isfinite(r.left).all() and not np.isfinite(r.right).all()
        assert _near_curb(flat, r.curb) < 1.0 or r.curb.sum() < 30


class _Oracle:
    """A stand-in for LabelPredictor: the scan's labels, curb score 1 within 0.2 m of |y| = 5."""

    def predict(self, scan):
        score = (np.abs(np.abs(scan.xyz[..., 1]) - 5.0) <= 0.2) & scan.valid
        return scan.labels.copy(), score.astype(np.float32)


def test_learned_only_thresholds_the_score(clean):
    r = _finds_curb(LearnedDetector(predictor=_Oracle()), clean)
    assert "cnn" in r.timings
    high = LearnedDetector(predictor=_Oracle())
    high.config.threshold = 1.5                   # nothing reaches it
    assert not high.process(clean[0]).curb.any()


def test_hybrid_finds_a_clean_curb(clean):
    _finds_curb(HybridDetector(predictor=_Oracle()), clean)


def test_zhang_segments_the_road_without_labels(clean):
    scan = clean[0]
    scan_nolab = type(scan)(scan.xyz, scan.intensity, scan.valid, None, scan.pose, scan.timestamp, name="nolabels")
    r = ZhangDetector().process(scan_nolab)       # never reads labels
    assert abs(r.left[2] - 5.0) < 0.3
    plane = ground_plane(scan.xyz, scan.valid, ZhangConfig())
    assert abs(plane[0] + 1.8) < 0.05 and np.abs(plane[1:]).max() < 0.01    # the road plane, 1.8 m below
    # Road region: the road between the curbs is in it, the building walls are not (but for their
    # lowest 0.3 m, which a geometric ground segmentation cannot tell from ground).
    road = scan.valid & (np.abs(scan.xyz[..., 1]) < 4.0)
    wall = scan.labels == 13
    assert r.on_road[road].mean() > 0.8 and r.on_road[wall].mean() < 0.05


def test_toe_finding_sectors():
    prof = np.full(360, 0.3)
    prof[350:] = prof[:10] = 1.0                   # a road ahead, 20 deg wide
    prof[170:190] = 1.0                            # and behind
    inside, centres = road_sectors(prof, RoadAnglesConfig())
    assert inside.sum() == 40 and inside[0] and inside[180] and not inside[90]
    assert np.allclose(sorted(centres), [0.5, 180.5], atol=1.0) or len(centres) == 2


def test_ring_windows_stay_on_one_ring():
    xyz = np.zeros((2, 6, 3), np.float32)
    xyz[..., 0] = np.arange(6.0)
    xyz[1, :, 2] = 1.0
    rw = RingWindows.build(xyz, np.ones((2, 6), bool), 2)
    zr, _ = rw.z_range_std()
    assert np.allclose(zr, 0.0)                    # no window reaches into the other ring
    assert rw.inside.sum(1).tolist() == [3, 4, 5, 5, 4, 3] * 2
