import numpy as np
import pytest

from curbnet.stages.features import FeatureConfig, curb_features, vertical_continuity
from curbnet.stages.roi import RoiConfig, roi_mask, split_on_off
from synthetic_scan import make_scan


def _run(scan, cfg=FeatureConfig(), score=None):
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    on, _ = split_on_off(scan.labels, roi)
    return curb_features(scan.xyz, on, cfg, score)[:2]


def test_candidates_lie_on_the_curbs():
    scan = make_scan(noise=0.01)
    curb, foot = _run(scan)
    y = scan.xyz[curb][:, 1]
    assert curb.sum() > 300
    assert np.mean(np.abs(np.abs(y) - 5.0) < 0.3) > 0.95
    assert (foot <= curb).all() and foot.sum() > 100
    # Both sides, ahead and behind.
    p = scan.xyz[curb]
    for sx in (1, -1):
        for sy in (1, -1):
            assert ((np.sign(p[:, 0]) == sx) & (np.sign(p[:, 1]) == sy)).sum() > 20


def test_far_steep_crossings_are_kept():
    # Beyond 15 m the rings cross the curb steeply: the road/sidewalk range jump must survive.
    scan = make_scan(noise=0.01)
    curb, _ = _run(scan)
    r = np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])
    assert (curb & (r > 15) & (r < 30)).sum() > 40


def test_no_curb_no_candidates_on_crowned_sloped_road():
    scan = make_scan(left=40.0, right=-40.0, wall=60.0, noise=0.01)
    xyz = scan.xyz.copy()
    y = xyz[..., 1]
    # A 2.5 % cross-slope plus a 10 cm crown over a 10 m road: no curb anywhere.
    xyz[..., 2] += np.where(scan.valid, 0.025 * y - 0.1 * np.clip(np.abs(y) / 5.0, 0, 1) ** 2, 0)
    scan.xyz = xyz.astype(np.float32)
    curb, _ = _run(scan)
    assert curb.sum() < 10


def test_score_is_evidence_not_a_gate_unless_asked():
    scan = make_scan()
    base, _ = _run(scan)
    low, _ = _run(scan, score=np.zeros(scan.shape, np.float32))            # an uninformative score
    assert base.any() and (low == base).all()                             # changes nothing
    gate = FeatureConfig(score_gate=0.5)
    gated, _ = _run(scan, gate, score=np.zeros(scan.shape, np.float32))
    assert not gated.any()
    plain = FeatureConfig(score_gate=0.5, limit_at_min=1.0, limit_at_confident=1.0)   # gate only
    kept, _ = _run(scan, plain, score=np.ones(scan.shape, np.float32))
    assert (kept == base).all()


def test_confident_score_relaxes_and_a_weak_one_tightens_the_limits():
    from curbnet.stages.features import limit_scale
    cfg = FeatureConfig(score_min=0.5, score_confident=0.9, limit_at_min=1.5, limit_at_confident=0.5)
    assert np.allclose(limit_scale(np.array([0.0, 0.5, 0.7, 0.9, 1.0]), cfg), [1.5, 1.5, 1.0, 0.5, 0.5])
    low = make_scan(curb_height=0.035, noise=0.003)       # below the 5 cm height_min
    none, _ = _run(low)
    relaxed, _ = _run(low, cfg, score=np.ones(low.shape, np.float32))
    assert none.sum() < relaxed.sum() / 10 and relaxed.any()
    tall = make_scan(curb_height=0.06, noise=0.003)       # 6 cm: passes 5 cm, fails 1.5 x 5 cm
    base, _ = _run(tall)
    tight, _ = _run(tall, cfg, score=np.full(tall.shape, 0.5, np.float32))
    assert base.any() and tight.sum() < base.sum() / 10


def test_vertical_continuity():
    cand = np.zeros((3, 40), bool)
    cand[0, 5] = cand[1, 9] = True      # within 12 columns of each other: both kept
    cand[2, 35] = True                  # alone
    out = vertical_continuity(cand, 12)
    assert out[0, 5] and out[1, 9] and not out[2, 35]
    assert not vertical_continuity(cand, 2)[0, 5]


def test_sorted_search_matches_numpy_including_ties():
    from curbnet.stages.features import sorted_search
    rng = np.random.default_rng(0)
    s = np.cumsum(rng.choice([0.0, 0.05, 0.3, 2.0], 5000))      # repeated values (collapsed faces)
    for d in (-1.2, -0.1, 0.0, 0.1, 1.2):
        for side in ("left", "right"):
            assert np.array_equal(sorted_search(s, s + d, side), np.searchsorted(s, s + d, side))


def test_feet_lie_on_the_curb_bottom_edge():
    scan = make_scan(noise=0.01)                         # vertical faces at |y| = 5 m, road at z = -1.8 m
    _, foot = _run(scan)
    p = scan.xyz[foot]
    assert len(p) > 100
    assert np.median(np.abs(np.abs(p[:, 1]) - 5.0)) < 0.05
    assert np.median(p[:, 2]) < -1.8 + 0.03             # road level, not the sidewalk top


def _line(z_of_y, y=None, cfg=FeatureConfig()):
    """One column-like line of points at x = 10 m crossing y (m), and its curb and fit masks."""
    from curbnet.stages.features import line_candidates
    y = np.arange(2.0, 9.0, 0.05) if y is None else y
    p = np.column_stack([np.full(y.size, 10.0), y, z_of_y(y)])
    zero = np.zeros(y.size, np.int64)
    return p, line_candidates(p, zero, zero, 1856, False, cfg).masks(y.size)


def test_a_step_down_away_from_the_road_is_no_foot():
    p, (curb, fit) = _line(lambda y: np.where(y < 5.0, 0.0, 0.15))        # rises away from the ego
    assert fit.any() and np.all(np.abs(p[fit, 1] - 5.0) < 0.15) and np.all(p[fit, 2] < 0.05)
    _, (curb, fit) = _line(lambda y: np.where(y < 5.0, 0.15, 0.0))        # drops away: a sidewalk's back edge
    assert curb.any() and not fit.any()


def test_a_smeared_face_is_a_step_but_a_steady_slope_is_not():
    # A ring meeting a curb at a shallow angle climbs 0.15 m over 0.8 m of arc; the road-line step
    # (the far side above the road side's own line) finds it, and the foot is the face's bottom.
    # Range noise (1 cm, seeded) as on a real ring.
    noise = np.random.default_rng(0).normal(0, 0.01, 140)
    ramp = lambda y: np.clip((y - 4.5) / 0.8, 0, 1) * 0.15 + noise      # noqa: E731
    cfg = FeatureConfig()
    p, (curb, fit) = _line(ramp)
    assert curb.any() and fit.any() and np.all(p[fit, 2] < 0.15 * cfg.face_fraction + 0.05)
    assert np.all((p[fit, 1] > 4.2) & (p[fit, 1] < 4.8))              # the foot end of the ramp
    _, (curb, _) = _line(lambda y: 0.06 * y + noise)                 # a 6 % slope the whole way
    assert not curb.any()


def test_a_low_curb_beside_a_road_falling_to_the_gutter():
    # Real streets: a 6 cm curb at the end of a road that falls 3 cm per metre towards it, the
    # sidewalk draining back at 2 %. The road-line step reads the 6 cm plus the fall the road
    # would have continued; the foot is the gutter (the bottom of the face), not a point inside
    # the road, also where the face is smeared over 0.6 m (a shallow crossing).
    noise = np.random.default_rng(1).normal(0, 0.003, 140)
    gutter = lambda y: np.where(y < 5.0, -0.03 * (y - 5.0), 0.06 + 0.02 * (y - 5.0)) + noise   # noqa: E731
    p, (curb, fit) = _line(gutter)
    assert curb.any() and fit.any()
    assert np.all(np.abs(p[fit, 1] - 5.0) < 0.15), np.round(p[fit, 1], 2)
    smeared = lambda y: np.where(y < 5.0, -0.03 * (y - 5.0), np.minimum(0.1 * (y - 5.0), 0.06)) + noise   # noqa: E731
    p, (_, fit) = _line(smeared)
    assert fit.any() and np.all(np.abs(p[fit, 1] - 5.0) < 0.15), np.round(p[fit, 1], 2)


def test_the_lower_limit_follows_the_lines_noise():
    # A 4 cm step passes on a smooth line (0.3 cm noise), not on a rough one (3 cm): the limit is
    # step_t standard errors of the line's own measured noise, at least height_min.
    cfg = FeatureConfig(height_min=0.02, height_min_per_m=0.0)
    step = lambda y, n: np.where(y < 5.0, 0.0, 0.04) + n               # noqa: E731
    y = np.arange(2.0, 9.0, 0.05)
    smooth = np.random.default_rng(2).normal(0, 0.003, y.size)
    rough = np.random.default_rng(2).normal(0, 0.03, y.size)
    assert _line(lambda y: step(y, smooth), y, cfg)[1][1].any()
    assert not _line(lambda y: step(y, rough), y, cfg)[1][0].any()
    from curbnet.stages.features.road_line import line_noise
    resid = np.concatenate([np.full(50, 0.002), np.full(5, 0.05), np.full(40, 0.01)])   # two lines, a few outliers
    line = np.concatenate([np.zeros(55, np.int64), np.ones(40, np.int64)])
    assert np.allclose(line_noise(resid, line, 3), [0.0025, 0.0105, 0.0065], atol=1e-9)   # median; empty line: median of lines


def test_a_road_turning_uphill_is_no_curb():
    # The grade rising from 3 % to 15 % reads as a step above the road line, but it keeps
    # climbing beyond the raised side window: no curb (road_line.levels_off).
    y = np.arange(2.0, 12.0, 0.3)                                     # a sparse column
    hill = lambda y: 0.03 * y + 0.12 * np.maximum(y - 6.0, 0)          # noqa: E731
    _, (curb, _) = _line(hill, y)
    assert not curb.any()
    off = FeatureConfig(level_ratio=0.0, column_rise_ratio=0.0)
    assert _line(hill, y, off)[1][0].any()                            # without the tests it would be
    assert not _line(hill, y, FeatureConfig(level_ratio=0.0))[1][0].any()   # the raised window climbs too


def test_a_ramp_along_a_column_is_no_curb_but_a_curb_on_a_sloped_road_is():
    # 002 frame 34, without labels: a column climbs 8 % for 2.3 m from a flat road to a car's
    # shadow (the car itself off-road, so nothing lies beyond). It stands above the road line by
    # 9 cm, but the raised side keeps climbing inside its own window (road_line.raised_climbs).
    y = np.arange(2.0, 7.3, 0.35)                                     # a sparse column, 0.35 m a ring gap
    noise = np.random.default_rng(5).normal(0, 0.003, y.size)
    ramp = lambda y: 0.08 * np.maximum(y - 5.0, 0) + noise           # noqa: E731
    assert not _line(ramp, y)[1][0].any()
    assert _line(ramp, y, FeatureConfig(column_rise_ratio=0.0))[1][0].any()   # without the test it would be
    # A 6 cm curb at a gutter: the road falls 4 % towards it, the sidewalk rises 2 % away.
    curb = lambda y: np.where(y < 5.0, -0.04 * (y - 5.0), 0.06 + 0.02 * (y - 5.0))   # noqa: E731
    p, (found, _) = _line(lambda y: curb(y) + noise, y)
    assert found.any() and np.all(np.abs(p[found, 1] - 5.0) < 0.4)   # across a ring gap: a candidate, no foot
    p, (_, fit) = _line(curb, np.arange(2.0, 9.0, 0.05))              # dense: its foot is fitted
    assert fit.any() and np.all(np.abs(p[fit, 1] - 5.0) < 0.15)


def test_a_foot_across_a_ring_gap_is_not_fitted():
    # A sparse line jumps from the road straight onto the sidewalk top 0.8 m further: the curb
    # lies somewhere in the gap, so the crossing is a curb candidate but gives no fit points.
    y = np.array([3.0, 3.6, 4.2, 4.8, 5.4, 6.2, 7.0, 7.6, 8.2, 8.8])
    p, (curb, fit) = _line(lambda y: np.where(y < 5.8, 0.0, 0.15), y)
    assert curb.any() and not fit.any()


def test_line_agreement_keeps_lines_and_drops_heaps_and_loners():
    from curbnet.stages.features import line_agreement
    cfg = FeatureConfig()
    x = np.arange(0.0, 6.0, 0.5)
    curb = np.column_stack([x, 5.0 + np.random.default_rng(3).normal(0, 0.03, x.size)])   # 12 rings cross a curb
    heap = np.random.default_rng(4).normal([10.0, -3.0], 0.4, (8, 2))                    # noise steps in a heap
    alone = np.array([[20.0, 0.0]])
    xy = np.concatenate([curb, heap, alone])
    line = np.arange(len(xy))                                                            # each on its own ring
    keep = line_agreement(xy, line, cfg)
    assert keep[:12].all() and not keep[12:].any()
    same = np.zeros(len(xy), np.int64)                   # all on one line: no other line agrees
    assert not line_agreement(xy, same, cfg).any()
    assert line_agreement(xy, same, FeatureConfig(agree_m=0.0)).all()


def _scan_lines(scan):
    """The ring-order and column-order lines curb_features builds: (p, line, col, ring) each."""
    from curbnet.stages.roi import road_rows
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    on, _ = split_on_off(scan.labels, roi)
    rows = road_rows(on)
    sub, w = on[rows], on.shape[1]
    flat = scan.xyz[rows].reshape(-1, 3)
    idx = np.flatnonzero(sub)
    tidx = np.flatnonzero(sub.T)
    cell = (tidx % sub.shape[0]) * w + tidx // sub.shape[0]
    return [(flat[idx].astype(np.float64), idx // w, idx % w, True),
            (flat[cell].astype(np.float64), tidx // sub.shape[0], tidx // sub.shape[0], False)]


def test_subset_fast_paths_agree_with_whole_line_computation(monkeypatch):
    # Columns are computed on the entries that can hold windows, steps on the entries with full
    # windows; forcing whole-line or subset computation everywhere must not change a cell.
    from curbnet.stages.features import line_windows
    from curbnet.stages.features import line_candidates
    cars = ((6.0, 10.5, -4.8, -3.0, 1.5), (-12.0, -8.0, 3.1, 4.9, 1.6))
    scan = make_scan(noise=0.01, cars=cars, curvature=0.004)
    cfg = FeatureConfig()
    for p, line, col, ring in _scan_lines(scan):
        cfg_all = FeatureConfig(eval_spacing_m=0.0)           # every entry evaluated (no thinning)
        ref = line_candidates(p, line, col, 1856, ring, cfg_all).masks(len(p))
        assert ref[0].any()
        for dense in (-1.0, 2.0):     # every subset whole / every subset as indices
            monkeypatch.setattr(line_windows, "DENSE", dense)
            got = line_candidates(p, line, col, 1856, ring, cfg_all).masks(len(p))
            assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1])
        monkeypatch.undo()


def test_window_edges_are_searchsorted_for_all_and_subsets():
    from curbnet.stages.features.line_windows import WindowEdges
    rng = np.random.default_rng(1)
    s = np.cumsum(rng.choice([0.0, 0.02, 0.05, 0.3, 100.0], 3000, p=[0.1, 0.4, 0.3, 0.19, 0.01]))
    sub = np.sort(rng.choice(s.size, 400, replace=False))
    for d in (-4.805, -1.205, -0.105, 0.105, 1.205, 2.405):
        e = WindowEdges(s)
        assert np.array_equal(e.at(d), np.searchsorted(s, s + d, "left"))
        assert np.array_equal(WindowEdges(s).at(d, sub), e.at(d)[sub])
        assert np.array_equal(WindowEdges(s, sub).at(d), e.at(d)[sub])
        assert np.array_equal(WindowEdges(s).restrict(sub).at(d), e.at(d)[sub])


def test_step_jumps_match_the_whole_array_form():
    from curbnet.stages.features.ring_continuity import step_jumps
    cfg = FeatureConfig()
    rng = np.random.default_rng(2)
    brk = rng.random(2000) < 0.2
    dxy, dz = rng.uniform(0, 1.5, 2000), rng.normal(0, 0.08, 2000)
    start = brk & ~np.concatenate([[False], brk[:-1]])      # runs of consecutive gaps, whole-array
    run = np.cumsum(start) - 1
    net = np.bincount(run[brk], dz[brk], run[-1] + 1)
    length = np.bincount(run[brk], dxy[brk], run[-1] + 1)
    ok = (np.abs(net) >= cfg.step_min) & (np.abs(net) <= cfg.step_max) & (length <= cfg.jump_max)
    assert np.array_equal(step_jumps(brk, dxy, dz, cfg), brk & ok[np.maximum(run, 0)])


def test_classes_must_agree_with_the_step(monkeypatch):
    # With classes, the raised side must be mostly sidewalk / ground and the road side mostly road:
    # a 15 cm step between two road-labelled surfaces (a car's shadow, a road bump) is no curb.
    from curbnet.stages.features import height_step, line_candidates
    y = np.arange(2.0, 9.0, 0.05)
    p = np.column_stack([np.full(y.size, 10.0), y, np.where(y < 5.0, 0.0, 0.15)])
    zero = np.zeros(y.size, np.int64)
    cfg = FeatureConfig(raised_share=0.5)
    walk = line_candidates(p, zero, zero, 1856, False, cfg, raised=y >= 5.0).masks(y.size)[1]
    assert walk.any() and np.all(np.abs(p[walk, 1] - 5.0) < 0.15)
    assert not line_candidates(p, zero, zero, 1856, False, cfg, raised=np.zeros(y.size, bool)).peak.size
    assert not line_candidates(p, zero, zero, 1856, False, cfg, raised=np.ones(y.size, bool)).peak.size
    # The work is bounded to the class edges; computing every entry finds the same crossings.
    everywhere = lambda edges, raised, c, far, rows: np.arange(edges.s.size) if rows is None else rows   # noqa: E731
    bounded = line_candidates(p, zero, zero, 1856, False, cfg, raised=y >= 5.0)
    monkeypatch.setattr(height_step, "class_edges", everywhere)
    whole = line_candidates(p, zero, zero, 1856, False, cfg, raised=y >= 5.0)
    assert np.array_equal(bounded.peak, whole.peak) and np.array_equal(bounded.entries, whole.entries)


def test_without_classes_a_step_within_the_ego_road_is_no_curb():
    # Label-free (no classes, the ground model's road given): a cross-slope change on the road that
    # climbs 7 cm over 1 m and levels off (002 frame 30, ring 59) reads as a step above the road
    # side's line. With the ground model's road on both sides it is no curb (road_both); a
    # 12 cm curb whose raised side the walk left keeps its crossing, and so does a step where the
    # ground model has no road to say (its road ended earlier: a far crossing).
    from curbnet.stages.features import line_candidates
    y = np.arange(2.0, 9.0, 0.05)
    zero = np.zeros(y.size, np.int64)
    noise = np.random.default_rng(4).normal(0, 0.003, y.size)
    kink = np.column_stack([np.full(y.size, 10.0), y, np.clip(0.07 * (y - 5.0), 0.0, 0.07) + noise])
    cfg, off = FeatureConfig(road_both=0.5), FeatureConfig()
    everywhere = np.ones(y.size, bool)
    assert line_candidates(kink, zero, zero, 1856, False, off, road=everywhere).peak.size    # the false step...
    assert not line_candidates(kink, zero, zero, 1856, False, cfg, road=everywhere).peak.size   # ...rejected
    assert line_candidates(kink, zero, zero, 1856, False, cfg, road=np.zeros(y.size, bool)).peak.size
    curb = np.column_stack([np.full(y.size, 10.0), y, np.where(y < 5.0, 0.0, 0.12) + noise])
    walk = line_candidates(curb, zero, zero, 1856, False, cfg, road=y < 5.0).masks(y.size)[1]
    assert walk.any() and np.all(np.abs(curb[walk, 1] - 5.0) < 0.15)
    assert not line_candidates(curb, zero, zero, 1856, False, cfg, road=everywhere).peak.size
    # With classes the rule is off: the class test decides, whatever the road says.
    assert line_candidates(curb, zero, zero, 1856, False, cfg, raised=y >= 5.0, road=everywhere).peak.size


def test_road_beyond_drops_each_columns_last_drivable_cell():
    from curbnet.stages.features import road_beyond
    drivable = np.array([[0, 0, 1],
                         [1, 0, 1],
                         [1, 1, 1]], bool)                            # rows highest (farthest) first
    assert road_beyond(drivable).tolist() == [[False, False, False], [False, False, True], [True, False, True]]


def test_line_agreement_tolerance_grows_with_range():
    # Feet scattered 0.25 m across a curb 25 m out fail the near-range tolerance, pass the far one.
    from curbnet.stages.features import line_agreement
    x = np.arange(-26.0, -20.0, 0.5)
    y = 14.0 + np.where(np.arange(x.size) % 2, 0.25, -0.25)                  # (12,) m, alternating sides
    xy, line = np.column_stack([x, y]), np.arange(x.size)
    assert not line_agreement(xy, line, FeatureConfig(agree_tol_per_m=0.0)).any()
    assert line_agreement(xy, line, FeatureConfig(agree_tol_per_m=0.01, agree_tol_from=10.0)).all()
    near = xy - [0.0, 12.0]                                                  # the same heap 4-6 m from the ego...
    near[:, 0] += 22.0
    assert not line_agreement(near, line, FeatureConfig(agree_tol_per_m=0.01, agree_tol_from=10.0)).any()


def test_spread_cells_marks_on_road_cells_near_marked_ones_only():
    from curbnet.stages.features.curb_foot import SPREAD_COLS, spread_cells
    h, w = 5, 200
    xyz = np.zeros((h, w, 3), np.float32)
    xyz[..., 0] = np.arange(w) * 0.05                                        # 5 cm between columns...
    xyz[..., 1] = np.arange(h)[:, None] * 0.1                                # ...10 cm between rows
    on = np.ones((h, w), bool)
    on[3, 100] = False                                                       # an off-road cell near the mark
    xyz[1, 101, 2] = 0.5                                                     # a cell 0.5 m above it
    marked = np.zeros((h, w), bool)
    marked[2, 100] = True
    out = spread_cells(xyz, on, marked, marked, FeatureConfig(spread_m=0.16, spread_dz=0.3))
    d = np.hypot(xyz[..., 0] - xyz[2, 100, 0], xyz[..., 1] - xyz[2, 100, 1])
    expect = on & (d <= 0.16) & (np.abs(xyz[..., 2]) <= 0.3)
    assert (out == (expect | marked)).all() and out.sum() == 7 + 4 + 4   # rows 2, 1 (one too high), 3 (one off-road)
    assert (spread_cells(xyz, on, marked, marked, FeatureConfig(spread_m=0.0)) == marked).all()
    # The search wraps in azimuth: a mark in column 0 reaches the last columns.
    xyz[..., 0] = (np.arange(w) - (np.arange(w) >= w - SPREAD_COLS) * w) * 0.05
    m0 = np.zeros((h, w), bool)
    m0[2, 0] = True
    assert spread_cells(xyz, on, m0, m0, FeatureConfig(spread_m=0.16))[2, w - 1]
    # The feet given as their flat cells (the feature stage has them) give the same strip.
    feet = np.zeros((h, w), bool)
    feet[[0, 2, 2, 4], [5, 0, 100, 150]] = True
    cells = np.flatnonzero(feet)
    cfg = FeatureConfig(spread_m=0.16)
    assert (spread_cells(xyz, on, feet, None, cfg, cells) == spread_cells(xyz, on, feet, feet, cfg)).all()
    assert (spread_cells(xyz, on, m0, None, cfg, np.zeros(0, np.int64)) == m0).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spread_cells_in_row_halves_match_candidates_then_reach(seed):
    # spread_cells (kernels.spread_rows, in halves of the rows on a worker or in line) marks what its
    # candidates followed by their reach marked (spread_cells_reference), to the bit: feet at the
    # halves' border (reaching both), at the image's edges and across the azimuth wrap, cells on the
    # ball's surface, cells too high.
    from concurrent.futures import ThreadPoolExecutor
    from curbnet.stages.features.curb_foot import spread_cells, spread_cells_reference
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(3, 24)), int(rng.integers(40, 300))
    xyz = np.zeros((h, w, 3), np.float32)
    xyz[..., 0] = np.arange(w) * 0.04
    xyz[..., 1] = np.arange(h)[:, None] * 0.07
    xyz[..., 2] = rng.normal(0, 0.15, (h, w))
    on, marked = rng.random((h, w)) < 0.8, rng.random((h, w)) < 0.05
    feet = marked & (rng.random((h, w)) < 0.5)
    feet[[0, h // 2, h // 2 - 1, h - 1], [0, w // 2, 3, w - 1]] = True
    marked |= feet
    cfg = FeatureConfig(spread_m=float(rng.uniform(0.08, 0.3)), spread_dz=float(rng.uniform(0.05, 0.4)))
    want = spread_cells_reference(xyz, on, marked, feet, cfg)
    with ThreadPoolExecutor(1) as pool:
        got = spread_cells(xyz, on, marked, None, cfg, np.flatnonzero(feet), pool)
    assert np.array_equal(got, want) and np.array_equal(spread_cells(xyz, on, marked, feet, cfg), want)
    assert (want & ~marked).sum() > 5                                   # the strip marks cells


def test_line_noise_kernel_matches_numpy():
    # The compiled histogram median (road_line.line_noise) is line_noise_numpy's, to the bit:
    # NaN residuals, empty lines (an odd and an even number of others), residuals past the last bin.
    from curbnet.stages.features.road_line import line_noise, line_noise_numpy
    rng = np.random.default_rng(16)
    for n_lines, empty in ((12, [3, 7]), (9, [0]), (4, [0, 1, 2, 3]), (5, [])):
        line = rng.integers(0, n_lines, 800)
        line = line[~np.isin(line, empty)]
        resid = rng.gamma(2.0, 0.01, line.size)
        resid[::17] = np.nan
        resid[::29] = 0.3
        got, want = line_noise(resid, line, n_lines), line_noise_numpy(resid, line, n_lines)
        assert np.array_equal(got, want)


def test_without_classes_the_columns_need_a_larger_step(monkeypatch):
    # Label-free, the column search has no class test to keep a crown or a cross-slope out, so its
    # steps must reach column_height_min; the rings keep height_min, and with classes so do the columns.
    from curbnet import stages
    from curbnet.stages.roi import class_mask
    from curbnet.classes import GROUND, SIDEWALK
    scan = make_scan(curb_height=0.07, noise=0.005)          # a 7 cm curb: below 9 cm
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    on, _ = split_on_off(scan.labels, roi)
    raised = class_mask(scan.labels, (GROUND, SIDEWALK))
    seen = []                                                # (ring?, height_min) of each search
    search = stages.features.line_candidates

    def spy(p, line, col, width, ring, cfg, *a, **k):
        seen.append((ring, cfg.height_min))
        return search(p, line, col, width, ring, cfg, *a, **k)

    monkeypatch.setattr(stages.features, "line_candidates", spy)

    def curb(cfg, classes):
        seen.clear()
        return int(curb_features(scan.xyz, on, cfg, None, raised if classes else None).curb.sum())

    plain, strict = FeatureConfig(column_height_min=0.0), FeatureConfig(column_height_min=0.09)
    n_plain = curb(plain, False)
    assert seen == [(True, 0.05), (False, 0.05)]
    n_strict = curb(strict, False)
    assert seen == [(True, 0.05), (False, 0.09)]
    assert 0 < n_strict < n_plain                            # the columns' 7 cm crossings are gone
    assert curb(strict, True) == curb(plain, True)           # with classes nothing changes
    assert seen == [(True, 0.05), (False, 0.05)]


def test_beyond_raised_marks_a_second_step_up_but_not_the_curb_beyond_a_median():
    from curbnet.stages.features.height_step import beyond_raised
    s = np.arange(40.0)                                               # (M,) m of arc, one entry a metre
    one = np.zeros(40, np.int64)

    def marked(peaks, after, line=one, reach=12.0, apart=2.4):
        return beyond_raised(np.array(peaks), np.array(after), line, s, reach, apart).tolist()

    # road, the curb up at 5, the sidewalk, its back edge up at 9: the second is no curb
    assert marked([5, 9], [False, False]) == [False, True]
    assert marked([9, 13], [True, True]) == [True, False]             # the same seen from the other end
    # a median: up at 5, down to the road at 8, the far curb up at 14: every step stays
    assert marked([5, 8, 14], [False, True, False]) == [False, False, False]
    assert marked([5, 6], [False, False]) == [False, False]           # within side_far: one crossing
    assert marked([5, 20], [False, False]) == [False, False]          # beyond reach
    two = np.repeat([0, 1], 20)
    assert marked([15, 25], [False, False], line=two) == [False, False]   # other lines


def test_without_classes_a_sidewalks_back_edge_is_no_curb():
    # Along one line: road, a 15 cm curb at 5 m, a 3 m sidewalk, a 10 cm step up to a verge at 8 m.
    # Both are steps; without classes the second lies on the first one's raised top and is marked
    # (dropped after the line agreement). With classes the class test decides (nothing marked).
    from curbnet.stages.features import line_candidates
    y = np.arange(2.0, 11.0, 0.05)
    zero = np.zeros(y.size, np.int64)
    noise = np.random.default_rng(6).normal(0, 0.003, y.size)
    p = np.column_stack([np.full(y.size, 10.0), y, np.where(y < 5.0, 0.0, 0.15) + np.where(y < 8.0, 0.0, 0.10) + noise])
    c = line_candidates(p, zero, zero, 1856, False, FeatureConfig())
    at = p[c.peak, 1]
    assert np.sum(np.abs(at - 5.0) < 0.3) >= 1 and np.sum(np.abs(at - 8.0) < 0.3) >= 1, np.round(at, 2)
    assert c.beyond.tolist() == (np.abs(at - 8.0) < 0.3).tolist()
    assert not line_candidates(p, zero, zero, 1856, False, FeatureConfig(back_edge_m=0.0)).beyond.any()
    with_classes = line_candidates(p, zero, zero, 1856, False, FeatureConfig(), raised=y >= 5.0)
    assert not with_classes.beyond.any()
