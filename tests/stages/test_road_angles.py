import numpy as np

from curbnet.classes import DRIVABLE_IDS
from curbnet.stages.road_angles import (RoadAnglesConfig, count_ahead_behind, forward_rear, merge_angles,
                                 road_angles)
from curbnet.stages.fitting import left_of
from curbnet.stages.roi import RoiConfig, roi_mask, split_on_off
from synthetic_scan import make_scan


def _angles(scan):
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    _, off = split_on_off(scan.labels, roi)
    cfg = RoadAnglesConfig()
    blocking = off & (scan.xyz[..., 2] >= cfg.min_height)
    return road_angles(scan.xyz, blocking, cfg, roi & np.isin(scan.labels, DRIVABLE_IDS))


def _circ(a, b):
    return abs((a - b + 180) % 360 - 180)


def test_straight_street_gives_forward_and_rear():
    ang = _angles(make_scan())
    assert len(ang) == 2
    assert min(_circ(a, 0) for a in ang) < 5 and min(_circ(a, 180) for a in ang) < 5
    assert count_ahead_behind(ang) == (1, 1)


def test_cross_street_ahead_adds_segments_ahead():
    ang = _angles(make_scan(cross_street=(10.0, 22.0)))
    ahead, behind = count_ahead_behind(ang)
    assert ahead > behind, ang


def test_merge_wraps_and_defaults():
    assert np.allclose(merge_angles(np.array([2.0, 10.0, 355.0]), 30.0), [2.3333], atol=1e-3)
    assert forward_rear(np.zeros(0)) == (0.0, 180.0)
    fwd, rear = forward_rear(np.array([10.0, 170.0, 270.0]))
    assert (fwd, rear) == (10.0, 170.0)
    assert road_angles(np.zeros((4, 8, 3), np.float32), np.zeros((4, 8), bool), RoadAnglesConfig()).size == 0


def test_left_of_splits_by_road_directions():
    xy = np.array([[5.0, 3.0], [5.0, -3.0], [-5.0, 3.0], [-5.0, -3.0]])
    assert left_of(xy, 0.0, 180.0).tolist() == [True, False, True, False]
    # Road bending left ahead (forward at 40 deg): a point at 20 deg is now on the right.
    assert left_of(np.array([[10.0, 3.6]]), 40.0, 180.0).tolist() == [False]
