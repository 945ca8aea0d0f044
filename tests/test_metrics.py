import numpy as np

from curbnet.metrics import CurbCounts, curb_counts


def test_point_and_tolerance_scores():
    xyz = np.zeros((1, 6, 3), np.float32)
    xyz[0, :, 0] = [0.0, 0.1, 1.0, 2.0, 2.1, 5.0]
    valid = np.ones((1, 6), bool)
    truth = np.array([[True, False, True, True, False, False]])
    pred = np.array([[True, True, False, False, True, True]])
    c = curb_counts(pred, truth, xyz, valid, tau=0.15)
    assert (c.tp, c.fp, c.fn) == (1, 3, 2)
    s = c.scores()
    assert np.isclose(s["precision"], 0.25) and np.isclose(s["recall"], 1 / 3)
    assert np.isclose(s["f1"], 2 * 0.25 / 3 / (0.25 + 1 / 3))
    # Within 0.15 m: pred 0, 0.1, 2.1 are near truth; truth 0 and 2.0 are near a prediction.
    assert np.isclose(s["tol_precision"], 3 / 4) and np.isclose(s["tol_recall"], 2 / 3)


def test_counts_add_and_empty():
    xyz = np.zeros((2, 2, 3), np.float32)
    valid = np.ones((2, 2), bool)
    empty = np.zeros((2, 2), bool)
    tot = CurbCounts()
    tot += curb_counts(empty, empty, xyz, valid)
    assert np.isnan(tot.scores()["precision"])
    tot += curb_counts(valid, valid, xyz, valid)
    assert tot.tp == 4 and tot.scores()["f1"] == 1.0
    assert curb_counts(valid, valid, xyz, ~valid).tp == 0      # invalid cells never count


# --- issue 6: accuracy, multi-tolerance, drift, smoothness, jitter, stage times -------------------

from curbnet.metrics import (DRIFT_X, ScoreBoard, curve_jitter, curve_xy, drift_summary, lateral_drift,  # noqa: E402
                             polyline_y, slope_rate, stage_ms, tangent_angle_change)


def _line_cells(xs):
    xyz = np.zeros((1, len(xs), 3), np.float32)
    xyz[0, :, 0] = xs
    return xyz, np.ones((1, len(xs)), bool)


def test_accuracy_counts_true_negatives():
    xyz, valid = _line_cells([0.0, 1.0, 2.0, 3.0, 4.0])
    truth = np.array([[True, True, False, False, False]])
    pred = np.array([[True, False, True, False, False]])
    s = curb_counts(pred, truth, xyz, valid).scores()
    assert np.isclose(s["accuracy"], 3 / 5)          # tp 1 + tn 2 of 5


def test_tolerance_levels_by_hand():
    # Truth at x = 0; detections 0.04, 0.12, 0.25 and 1.0 m away: within 0.05 / 0.10 / 0.15 / 0.20 / 0.30 m.
    xyz, valid = _line_cells([0.0, 0.04, 0.12, 0.25, 1.0])
    truth = np.array([[True, False, False, False, False]])
    pred = ~truth
    b = ScoreBoard()
    b.add(pred, truth, xyz, valid)
    s = b.scores()
    assert [s[f"tol_p@{t:.2f}"] for t in (0.05, 0.10, 0.15, 0.20, 0.30)] == [0.25, 0.25, 0.5, 0.5, 0.75]
    assert [s[f"tol_r@{t:.2f}"] for t in (0.05, 0.10, 0.15, 0.20, 0.30)] == [1.0] * 5
    assert s["precision"] == 0.0 and s["tol_precision"] == 0.5      # 0.15 m is the default column
    b.add(pred, truth, xyz, valid)                                    # counts add over frames
    assert b.scores()["tol_p@0.30"] == 0.75 and b.frames == 2


def test_drift_of_a_known_offset():
    x = np.arange(-10.0, 40.5, 0.5)
    truth = [np.column_stack([x, 5.0 + 0.01 * x])]               # a slanted true curb
    d = lateral_drift(np.array([0.0, 0.01, 5.3]), truth)         # the same line 0.3 m to the left
    assert np.allclose(d, 0.3) and d.size == DRIFT_X.size
    s = drift_summary(np.stack([d, np.full_like(d, np.nan)]))
    assert np.isclose(s["mean"], 0.3) and np.isclose(s["max"], 0.3) and s["coverage"] == 0.5
    assert np.isnan(lateral_drift(np.full(3, np.nan), truth)).all()          # no fit: no sample
    short = [np.column_stack([np.arange(0.0, 10.5, 0.5), np.full(21, 5.0)])]  # truth only to 10 m
    d2 = lateral_drift(np.array([0.0, 0.0, 4.0]), short)
    assert np.isfinite(d2).sum() == 21 and np.allclose(d2[np.isfinite(d2)], 1.0)


def test_polyline_uses_increasing_run_only():
    seg = np.array([[0.0, 1.0], [2.0, 2.0], [4.0, 3.0], [3.0, 9.0]])   # turns back after x = 4
    y, ok = polyline_y([seg], np.array([1.0, 3.0, 5.0]))
    assert ok.tolist() == [True, True, False] and np.allclose(y[:2], [1.5, 2.5])


def test_smoothness_straight_is_zero_and_circle_is_its_curvature():
    line = curve_xy(np.array([0.0, 0.2, -3.0]))
    assert np.allclose(slope_rate(line), 0.0) and np.allclose(tangent_angle_change(line), 0.0)
    assert np.allclose(slope_rate(curve_xy(np.array([0.01, 0.0, 0.0]))), 0.02)    # 2a
    r = 50.0
    th = np.linspace(0.0, 0.6, 200)
    arc = np.column_stack([r * np.sin(th), r * (1 - np.cos(th))])                 # circle of radius 50 m
    assert np.allclose(tangent_angle_change(arc), np.degrees(1.0 / r), rtol=1e-3)


def test_jitter_follows_the_ego_motion():
    prev_pose, pose = np.eye(4), np.eye(4)
    pose[0, 3] = 1.0                                      # 1 m forward: a straight curb stays put
    c = np.array([0.0, 0.0, 5.0])
    assert np.allclose(curve_jitter(c, pose, c, prev_pose), 0.0)
    pose[1, 3] = 0.2                                      # and 0.2 m to the left: the curb is 0.2 m nearer
    assert np.allclose(curve_jitter(c, pose, c, prev_pose), 0.2)
    assert np.allclose(curve_jitter(np.array([0.0, 0.0, 4.8]), pose, c, prev_pose), 0.0)
    assert np.isnan(curve_jitter(np.full(3, np.nan), pose, c, prev_pose)).all()


def test_stage_ms_medians():
    s = stage_ms([{"a": 1.0, "b": 2.0}, {"a": 3.0, "b": 2.0}, {"a": 5.0, "b": 10.0}])
    assert s == {"a": 3.0, "b": 2.0, "total": 5.0}


def test_scored_cells_are_valid_returns_within_the_horizontal_range():
    from curbnet.metrics import SCORED_RANGE_M, scored_cells
    xyz = np.zeros((1, 4, 3), np.float32)
    xyz[0, :, 0] = [29.9, 30.1, 10.0, 0.0]
    xyz[0, :, 2] = [0.0, 0.0, 0.0, 40.0]        # height does not count: horizontal range only
    valid = np.array([[True, True, False, True]])
    assert SCORED_RANGE_M == 30.0
    assert scored_cells(xyz, valid).tolist() == [[True, False, False, True]]
    assert scored_cells(xyz, valid, 20.0).tolist() == [[False, False, False, True]]
