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


def test_sideways_segments_count_neither_way():
    # road_angles.sideways_deg: a segment within it of +-90 deg (a driveway beside the ego) is
    # neither ahead nor behind; at 0 only +-90 itself is.
    ang = np.array([2.0, 176.0, 280.0, 95.0])
    assert count_ahead_behind(ang) == (2, 2)
    assert count_ahead_behind(ang, 15.0) == (1, 1)
    assert count_ahead_behind(np.array([90.0, 270.0])) == (0, 0)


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


def test_column_extremes_kernel_matches_numpy_argmin_argmax():
    # The compiled per-column reduction gives what np.argmin / np.argmax over the masked
    # squared ranges gave (first row of ties; a NaN is the extreme), to the bit.
    from curbnet.stages.road_angles import column_extremes
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-30, 30, (16, 50, 3)).astype(np.float32)
    xyz[3, :10] = xyz[5, :10]                                   # ties: the first row wins
    xyz[7, 20, 0] = np.nan                                      # a NaN column
    blocking, drivable = rng.random((16, 50)) < 0.3, rng.random((16, 50)) < 0.5
    blocking[:, 40:], drivable[:, 45:] = False, False           # columns without any
    blocking[[3, 5], :10] = True
    blocking[7, 20] = drivable[7, 20] = True
    r2 = xyz[..., 0] ** 2 + xyz[..., 1] ** 2
    cols = np.arange(50)
    near_row, near_r2, far_row, far_r2 = column_extremes(xyz, blocking, drivable)
    for row, val, fill, arg, mask in ((near_row, near_r2, np.inf, np.argmin, blocking),
                                      (far_row, far_r2, -np.inf, np.argmax, drivable)):
        masked = np.where(mask, r2, fill)
        want = arg(masked, axis=0)
        assert np.array_equal(row, want)
        assert np.array_equal(val, masked[want, cols], equal_nan=True) and val.dtype == np.float32
    # The height test inside the pass: blocking & (z >= min_z), compared in float32 as NumPy does.
    z_min = float(np.median(xyz[..., 2]))
    low = column_extremes(xyz, blocking & (xyz[..., 2] >= z_min), drivable)
    for got, want in zip(column_extremes(xyz, blocking, drivable, np.float32(z_min), True), low):
        assert np.array_equal(got, want, equal_nan=True)


def test_beam_profile_kernels_match_numpy():
    # column_points / reduce_at and the compiled circular median give what the NumPy
    # version (fancy index, ufunc.at, pad + sliding window + partition) gave, to the bit.
    from curbnet.stages.road_angles import (beam_profile, circular_median, circular_median_numpy, column_points,
                                            reduce_at)
    rng = np.random.default_rng(4)
    xyz = rng.uniform(-40, 40, (16, 360, 3)).astype(np.float32)
    r2 = np.where(rng.random(360) < 0.8, rng.uniform(0, 900, 360), np.inf).astype(np.float32)
    row = rng.integers(0, 16, 360)
    ok = np.isfinite(r2)
    rc, p = column_points(xyz, row, r2)
    assert np.array_equal(rc, np.sqrt(np.where(ok, r2.astype(np.float64), 0.0))[ok])
    assert np.array_equal(p, xyz[row[ok], np.arange(360)[ok]])
    idx, v = rng.integers(0, 50, 400), rng.uniform(0, 30, 400)
    for smallest, ufunc, start in ((True, np.minimum, 30.0), (False, np.maximum, 0.0)):
        got, want = np.full(50, start), np.full(50, start)
        reduce_at(got, idx, v, smallest)
        ufunc.at(want, idx, v)
        assert np.array_equal(got, want)
    for size in (1, 4, 5, 9):
        x = np.round(rng.random(90), 1)                         # ties
        assert np.array_equal(circular_median(x, size), circular_median_numpy(x, size))
    scan = make_scan()
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    _, off = split_on_off(scan.labels, roi)
    cfg = RoadAnglesConfig()
    drivable = roi & np.isin(scan.labels, DRIVABLE_IDS)
    want = beam_profile(scan.xyz, off & (scan.xyz[..., 2] >= cfg.min_height), cfg, drivable)
    assert np.array_equal(beam_profile(scan.xyz, off, cfg, drivable, cfg.min_height), want)
    assert np.ptp(want) > 0.1
