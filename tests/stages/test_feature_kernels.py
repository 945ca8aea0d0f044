"""The feature stage's compiled kernels give, to the bit, what the NumPy code they replaced gave.

Each `_ref_*` below is that NumPy code, kept as the reference (tests compare with array_equal,
not a tolerance: `curbnet detect` outputs must not change, tests/regression).
"""
from __future__ import annotations

import numpy as np
import pytest

from curbnet.stages.features import FeatureConfig, line_candidates
from curbnet.stages.features import kernels as K
from curbnet.stages.features.curb_foot import RoadLines, find_feet
from curbnet.stages.features.line_windows import SideWindows, WindowEdges, prefix_sums, window_sum
from curbnet.stages.features.ring_continuity import LINE_BREAK, line_arc, step_jumps
from curbnet.stages.features.road_line import LineSums, road_line_step, side_fit

CFG = FeatureConfig()


# ---- NumPy references ------------------------------------------------------------------------------

def _ref_edges(ramp: np.ndarray, q: np.ndarray) -> np.ndarray:
    m = ramp.shape[0]
    pos = np.interp(q, ramp, np.arange(m, dtype=np.float64), left=0.0, right=float(m))
    return np.ceil(pos).astype(np.int64)


def _ref_line_arc(p, line, col, width, ring, cfg):
    m = p.shape[0]
    x, y = p[:, 0], p[:, 1]
    same = line[1:] == line[:-1]
    dx, dy = np.diff(x), np.diff(y)
    dxy = np.sqrt(dx * dx + dy * dy)
    if ring:
        r = np.sqrt(x * x + y * y)
        limit = cfg.continuity_k * np.maximum(r[1:], r[:-1]) * (2 * np.pi / width) * np.maximum(np.diff(col), 1)
        limit += cfg.continuity_slack
        cont = same & (dxy <= limit)
    else:
        cont = same & (dxy <= cfg.column_gap_max)
    step = step_jumps(same & ~cont, dxy, np.diff(p[:, 2]), cfg)
    inc = np.where(step, 0.0, dxy)
    inc[~same] = LINE_BREAK
    s = np.empty(m)
    s[0] = 0.0
    np.cumsum(inc, out=s[1:])
    return same, cont | step, s


def _ref_line_sums(s, same, z):
    m = s.shape[0]
    starts = np.flatnonzero(np.concatenate([[True], ~same]))
    u = s - np.repeat(s[starts], np.diff(np.append(starts, m)))
    return LineSums(u, prefix_sums(u), prefix_sums(u * u), prefix_sums(z), prefix_sums(u * z), prefix_sums(z * z))


def _ref_side_windows(edges: WindowEdges, cz, cfg) -> SideWindows:
    def at(d):
        return _ref_edges(edges.ramp, edges.q + d)
    b0, b1 = at(-cfg.side_far), at(-cfg.side_near)
    a0, a1 = at(cfg.side_near), at(cfg.side_far)
    nb, na = b1 - b0, a1 - a0
    enough = (nb >= cfg.min_side_points) & (na >= cfg.min_side_points)
    nb, na = np.maximum(nb, 1), np.maximum(na, 1)
    zb, za = window_sum(cz, b0, b1), window_sum(cz, a0, a1)
    return SideWindows(b0, b1, a0, a1, nb, na, zb, za, zb / nb, za / na, enough)


def _ref_find_feet(p, u, line, peak, road_after, road, tol, cfg):
    def walk(start, step, reach):
        m = p.shape[0]
        j = start[:, None] + step[:, None] * np.arange(cfg.max_window_points)[None, :]
        jc = np.clip(j, 0, m - 1)
        ok = (j >= 0) & (j < m) & (line[jc] == line[start][:, None])
        ok &= np.hypot(p[jc, 0] - p[start, 0][:, None], p[jc, 1] - p[start, 1][:, None]) <= reach
        return jc, ok
    z = p[:, 2]
    down = np.where(road_after, 1, -1)
    jc, ok = walk(peak, down, cfg.side_far)
    hit = ok & (road.above(z, u, jc) <= tol[:, None])
    found = hit.any(axis=1)
    pid = np.arange(peak.size)
    f = np.where(found, jc[pid, np.argmax(hit, axis=1)], peak)
    up, up_ok = walk(f, -down, cfg.side_far)
    on_line = np.cumprod(up_ok & (road.above(z, u, up) <= tol[:, None]), axis=1).astype(bool)
    last = np.maximum(on_line.sum(axis=1) - 1, 0)
    return np.where(found, up[pid, last], f), found


def _ref_foot_points(p, u, line, foot, found, road_after, road, step, tol, cfg, dense=True):
    from curbnet.stages.features.curb_foot import FACE_REACH_M, FACE_TOP, FOOT_NEIGHBOURS

    def walk(p, line, start, step_, k, reach):
        m = p.shape[0]
        j = start[:, None] + step_[:, None] * k[None, :]
        jc = np.clip(j, 0, m - 1)
        ok = (j >= 0) & (j < m) & (line[jc] == line[start][:, None])
        ok &= np.hypot(p[jc, 0] - p[start, 0][:, None], p[jc, 1] - p[start, 1][:, None]) <= reach
        return jc, ok
    m = p.shape[0]
    z = p[:, 2]
    pid = np.arange(foot.size)
    k = np.arange(cfg.max_window_points)
    down = np.where(road_after, 1, -1)                            # (P,) entry step towards the road
    f = foot
    if cfg.foot_gap_m > 0:
        nxt = np.clip(f - down, 0, m - 1)                         # (P,) the point after the foot, towards the raised side
        low = road.above(z, u, nxt[:, None])[:, 0] < cfg.face_fraction * step
        gap = np.hypot(p[nxt, 0] - p[f, 0], p[nxt, 1] - p[f, 1]) > cfg.foot_gap_m
        f = np.where(found & (line[nxt] == line[f]) & low & gap, nxt, f)
    nxt = np.clip(f - down, 0, m - 1)                             # (P,) next entry towards the raised side
    same = line[nxt] == line[f]
    near_next = same & (np.hypot(p[nxt, 0] - p[f, 0], p[nxt, 1] - p[f, 1]) <= cfg.foot_gap_m)
    on_face = dense & same & (road.above(z, u, nxt[:, None])[:, 0] < FACE_TOP * step)
    located = near_next | on_face if cfg.foot_gap_m > 0 else np.ones(f.size, dtype=bool)
    parts, owners = [f], [pid]
    if cfg.face_fraction > 0:
        # From the foot on up the face, while below face_fraction of the step, and no farther
        # than FACE_REACH_M: beyond it a line still "below" the road line runs along the raised side.
        wc, w_ok = walk(p, line, f, -down, k, FACE_REACH_M)
        w_ok &= road.above(z, u, wc) < (cfg.face_fraction * step)[:, None]
        run = np.cumprod(w_ok, axis=1).astype(bool)
        parts.append(wc[run])
        owners.append(np.broadcast_to(pid[:, None], run.shape)[run])
    # Road-level neighbours within foot_band_m of each foot.
    j = f[:, None] + np.arange(-FOOT_NEIGHBOURS, FOOT_NEIGHBOURS + 1)[None, :]   # (P, 2n+1) entries
    jc2 = np.clip(j, 0, m - 1)
    near = (j >= 0) & (j < m) & (line[jc2] == line[f][:, None]) & (road.above(z, u, jc2) <= tol[:, None])
    near &= np.hypot(p[jc2, 0] - p[f, 0][:, None], p[jc2, 1] - p[f, 1][:, None]) <= cfg.foot_band_m
    parts.append(jc2[near])
    owners.append(np.broadcast_to(pid[:, None], near.shape)[near])
    return f, located, np.concatenate(parts), np.concatenate(owners)


# ---- scenes ----------------------------------------------------------------------------------------

def _rings(seed: int, n_lines: int = 6, per: int = 700):
    """Points along rings of a street: a sloped road, a 4-12 cm curb, noise, gaps, repeated positions."""
    rng = np.random.default_rng(seed)
    pts, line, col = [], [], []
    for k in range(n_lines):
        r = 6.0 + 3.0 * k
        c = np.sort(rng.choice(1856, per, replace=False))
        a = c * 2 * np.pi / 1856
        x, y = r * np.cos(a), r * np.sin(a)
        y = np.where(rng.random(per) < 0.05, np.round(y, 1), y)        # some repeated positions
        h = rng.uniform(0.04, 0.12)
        z = -1.8 - 0.04 * np.abs(y) + np.where(np.abs(y) > 5.0, h, 0.0) + rng.normal(0, 0.008, per)
        pts.append(np.column_stack([x, y, z]))
        line.append(np.full(per, k))
        col.append(c)
    return np.concatenate(pts), np.concatenate(line), np.concatenate(col)


# ---- tests -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_window_edges_repeat_np_interp(seed):
    rng = np.random.default_rng(seed)
    s = np.cumsum(rng.choice([0.0, 1e-12, 0.02, 0.05, 0.3, 100.0], 5000, p=[0.1, 0.05, 0.35, 0.3, 0.19, 0.01]))
    ramp = s + np.arange(s.size) * 1e-9
    sub = np.sort(rng.choice(s.size, 700, replace=False))
    offsets = np.array([-4.8, -2.4, -0.1, 0.0, 1e-9, 0.1, 2.4, 4.8, 1e6, -1e6])
    for q in (s, s[sub], s[::-1].copy(), ramp):      # sorted, a subset, unsorted, the ramp itself
        got = K.window_edges(ramp, q, offsets)
        for k, d in enumerate(offsets):
            assert np.array_equal(got[k], _ref_edges(ramp, q + d)), d


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_walked_edges_repeat_np_interp(seed):
    # The kernels walk their sorted queries on (kernels._edge, the division skipped mid-interval): the same
    # entries, on collapsed steps (1e-12 m), line breaks, exact hits and queries off both ends.
    rng = np.random.default_rng(seed)
    s = np.cumsum(rng.choice([0.0, 1e-12, 0.02, 0.05, 0.3, 100.0], 5000, p=[0.1, 0.05, 0.35, 0.3, 0.19, 0.01]))
    ramp = s + np.arange(s.size) * 1e-9
    c = np.zeros((s.size + 1, K.SUMS_COLS))
    rows = np.sort(rng.choice(s.size, 700, replace=False))
    for near, far in ((0.1, 2.4), (0.0, 1e-9), (0.05, 1e6)):
        for q in (s, s[rows], s[::-1].copy(), ramp):     # sorted, a subset, unsorted, the ramp itself
            win = K.road_line_rows(ramp, q, c, np.zeros(0, np.int64), near, far, 2, 0.15, 0.02, 0.5, True)[0]
            for k, d in enumerate((-far, -near, near, far)):
                assert np.array_equal(win[k], _ref_edges(ramp, q + d)), d


@pytest.mark.parametrize("ring", [True, False])
def test_line_arc_kernel_matches_numpy(ring):
    p, line, col = _rings(3)
    cfg = FeatureConfig(continuity_k=1.0, column_gap_max=0.1)        # many broken gaps and steps
    for got, want in zip(line_arc(p, line, col, 1856, ring, cfg), _ref_line_arc(p, line, col, 1856, ring, cfg)):
        assert np.array_equal(got, want)


def test_line_sums_and_thinning_match_numpy():
    p, line, col = _rings(4)
    same, _, s = line_arc(p, line, col, 1856, True, CFG)
    raised = np.abs(p[:, 1]) > 5.0
    u, c = K.line_sums_kernel(s, same, p[:, 2].copy(), np.abs(p[:, 1]), raised)
    ref = _ref_line_sums(s, same, p[:, 2])
    assert np.array_equal(u, ref.u)
    for got, want in zip(c.T[:5], ref[1:]):
        assert np.array_equal(got, want)
    assert np.array_equal(c[:, 5], prefix_sums(np.abs(p[:, 1])))
    assert np.array_equal(c[:, 6], prefix_sums(raised.astype(np.float64)))
    for spacing in (0.08, 0.25, 1.0):
        b = np.floor(s / spacing)
        assert np.array_equal(K.thin_kernel(s, spacing), np.flatnonzero(np.concatenate([[True], b[1:] != b[:-1]])))
    # arc_tables: the ramp and two thinnings in one pass.
    for a, b in ((0.08, 0.25), (0.0, 0.25), (1.0, 0.0), (0.0, 0.0)):
        ramp, thin_a, thin_b = K.arc_tables(s, a, b)
        assert np.array_equal(ramp, WindowEdges(s).ramp)
        for got, spacing in ((thin_a, a), (thin_b, b)):
            assert np.array_equal(got, K.thin_kernel(s, spacing) if spacing > 0 else np.zeros(0, np.int64))
    for short in (s[:0], s[:1], s[:2]):                         # the first entry is written before the loop
        for a, b in ((0.08, 0.25), (0.0, 0.25), (0.0, 0.0)):
            ramp, thin_a, thin_b = K.arc_tables(short, a, b)
            assert np.array_equal(ramp, WindowEdges(short).ramp)
            for got, spacing in ((thin_a, a), (thin_b, b)):
                assert np.array_equal(got, K.thin_kernel(short, spacing) if spacing > 0 else np.zeros(0, np.int64))


@pytest.mark.parametrize("runs", ["wide", "short"])
def test_class_edge_rows_match_numpy(runs):
    # Rows inside one class's run skip their searches (kernels.class_edge_rows): the same rows
    # pass, for long runs (a road, its sidewalk) and short ones, rows sorted, thinned or unsorted.
    p, line, col = _rings(5)
    _, _, s = line_arc(p, line, col, 1856, True, CFG)
    rng = np.random.default_rng(5)
    raised = np.abs(p[:, 1]) > 5.0 if runs == "wide" else rng.random(s.size) < 0.03
    c = np.zeros((s.size + 1, K.SUMS_COLS))
    c[:, 6] = prefix_sums(raised.astype(np.float64))
    e = WindowEdges(s)
    i0, i1 = _ref_edges(e.ramp, s - CFG.side_far), _ref_edges(e.ramp, s + CFG.side_far)
    n_up = window_sum(c[:, 6], i0, i1)
    near = (n_up > 0) & (n_up < i1 - i0)
    assert near.any() and not near.all()
    assert np.array_equal(K.class_edge_rows(e.ramp, s, np.zeros(0, np.int64), raised, c, CFG.side_far),
                          np.flatnonzero(near))
    for rows in (np.arange(0, s.size, 3), np.sort(rng.choice(s.size, 500, replace=False)),
                 rng.permutation(s.size)[:2000]):
        assert np.array_equal(K.class_edge_rows(e.ramp, s, rows, raised, c, CFG.side_far), rows[near[rows]])


@pytest.mark.parametrize("outward_rise, inward_weight, clean", [(True, 0.5, False), (False, 0.5, True), (True, 1.0, False)])
def test_road_line_rows_match_side_windows_and_road_line_step(outward_rise, inward_weight, clean):
    from curbnet.stages.features.height_step import road_line_windows
    cfg = FeatureConfig(outward_rise=outward_rise, inward_weight=inward_weight, clean_windows=clean)
    p, line, col = _rings(6)
    same, pair_ok, s = line_arc(p, line, col, 1856, True, cfg)
    z = p[:, 2].copy()
    sums = _ref_line_sums(s, same, z)
    _, c = K.line_sums_kernel(s, same, z, np.abs(p[:, 1]), np.zeros(0, bool))
    rows = np.arange(0, s.size, 2)
    edges = WindowEdges(s).restrict(rows)
    w = _ref_side_windows(edges, sums.cz, cfg)
    bad = np.concatenate([[0], np.cumsum(same & ~pair_ok)]) if clean else None
    if bad is not None:
        w = w._replace(enough=w.enough & (bad[np.maximum(w.a1 - 1, 0)] - bad[w.b0] == 0))
    ay = prefix_sums(np.abs(p[:, 1]))
    outward = window_sum(ay, w.a0, w.a1) / w.na > window_sum(ay, w.b0, w.b1) / w.nb
    want = road_line_step(sums, w, cfg, outward if outward_rise else None)
    got_w, got = road_line_windows(edges, c, bad, cfg)
    for name in got_w._fields:   # the z sums and means are not computed there (nothing reads them)
        g, r = getattr(got_w, name), getattr(w, name)
        assert g is None if name in ("zb", "za", "mb", "ma") else np.array_equal(g, r)
    assert got_w.take(np.array([0, 2])).zb is None
    for g, r in zip(got, want):
        assert np.array_equal(g, r, equal_nan=True)
    assert np.array_equal(got.resid, side_fit(sums, w.b0, w.b1, cfg.road_slope_max).resid, equal_nan=True)


def _random_peaks(seed: int, cfg: FeatureConfig):
    """300 random peaks on the test rings, each with a road side and its fitted road line."""
    p, line, col = _rings(seed)
    same, _, s = line_arc(p, line, col, 1856, True, cfg)
    sums = _ref_line_sums(s, same, p[:, 2])
    rng = np.random.default_rng(seed)
    peak = np.sort(rng.choice(p.shape[0], 300, replace=False))
    after = rng.random(300) < 0.5
    e = WindowEdges(s)
    i0 = np.where(after, e.at(cfg.side_near, peak), e.at(-cfg.side_far, peak))
    i1 = np.where(after, e.at(cfg.side_far, peak), e.at(-cfg.side_near, peak))
    fit = side_fit(sums, i0, i1, cfg.road_slope_max)
    return p, line, sums, peak, after, RoadLines(fit.mean_u, fit.mean_z, fit.beta), rng


def test_find_feet_kernel_matches_the_walks():
    p, line, sums, peak, after, road, rng = _random_peaks(7, CFG)
    tol = rng.uniform(-0.03, 0.03, 300)                             # some find no road-level point
    got = find_feet(p, sums.u, line, peak, after, road, tol, CFG)
    want = _ref_find_feet(p, sums.u, line, peak, after, road, tol, CFG)
    assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    assert got[1].any() and not got[1].all()


def test_line_candidates_find_the_curbs_of_the_test_scene():
    # The kernels wired together still find the scene's curbs (their values are checked above).
    p, line, col = _rings(8)
    found = line_candidates(p, line, col, 1856, True, CFG)
    assert found.peak.size > 0
    assert np.all(np.abs(np.abs(p[found.foot, 1]) - 5.0) < 0.3)


def test_line_entries_order_cells_as_flatnonzero():
    rng = np.random.default_rng(9)
    sub = rng.random((7, 40)) < 0.6
    xyz = rng.normal(0, 10, (7, 40, 3)).astype(np.float32)
    flat = xyz.reshape(-1, 3)
    idx = np.flatnonzero(sub)
    ring_of = np.repeat(np.arange(7), sub.sum(axis=1))
    cell, line, other, p = K.line_entries(sub, xyz, True)
    assert np.array_equal(cell, idx) and np.array_equal(line, ring_of) and np.array_equal(other, idx - ring_of * 40)
    assert np.array_equal(p.T, flat[idx].astype(np.float64))
    tidx = np.flatnonzero(sub.T)
    col_of = np.repeat(np.arange(40), sub.sum(axis=0))
    row_of = tidx - col_of * 7
    cell, line, other, p = K.line_entries(sub, xyz, False)
    assert np.array_equal(cell, row_of * 40 + col_of) and np.array_equal(line, col_of) and np.array_equal(other, row_of)
    assert np.array_equal(p.T, flat[row_of * 40 + col_of].astype(np.float64))


@pytest.mark.parametrize("gap, face", [(0.2, 0.2), (0.0, 0.0), (0.05, 0.5)])
def test_foot_points_kernel_matches_numpy(gap, face):
    from curbnet.stages.features.curb_foot import foot_points
    cfg = FeatureConfig(foot_gap_m=gap, face_fraction=face)
    p, line, sums, peak, after, road, rng = _random_peaks(10, cfg)
    tol = rng.uniform(-0.01, 0.03, 300)
    foot, found = find_feet(p, sums.u, line, peak, after, road, tol, cfg)
    step = rng.uniform(0.03, 0.15, 300)
    for dense in (True, False):
        got = foot_points(p, sums.u, line, foot, found, after, road, step, tol, cfg, dense)
        want = _ref_foot_points(p, sums.u, line, foot, found, after, road, step, tol, cfg, dense)
        for g, w in zip(got, want):
            assert np.array_equal(g, w)
        assert got[2].size > 2 * peak.size


def test_before_resid_rows_match_the_side_windows():
    p, line, col = _rings(11)
    same, _, s = line_arc(p, line, col, 1856, True, CFG)
    sums = _ref_line_sums(s, same, p[:, 2])
    _, c = K.line_sums_kernel(s, same, p[:, 2].copy(), np.abs(p[:, 1]), np.zeros(0, bool))
    rows = np.arange(0, s.size, 5)
    edges = WindowEdges(s).restrict(rows)
    w = _ref_side_windows(edges, sums.cz, CFG)
    resid, enough = K.before_resid_rows(edges.ramp, s[rows], c, CFG.side_near, CFG.side_far, CFG.min_side_points,
                                        CFG.road_slope_max)
    assert np.array_equal(enough, w.enough) and not enough.all()
    want = side_fit(sums, w.b0[w.enough], w.b1[w.enough], CFG.road_slope_max).resid
    assert np.array_equal(resid[enough], want, equal_nan=True)


def _ref_limit(c, q, p, sums, noise, scale, w, edges, rl, c_raised, cfg, rise_ratio=0.0):
    """height_step.line_candidates' lower limits as NumPy computed them (road_line's functions)."""
    from curbnet.stages.features.road_line import levels_off, raised_climbs, sides_cover, step_limit
    lim = step_limit(rl.se[q], noise[c], np.hypot(p[c, 0], p[c, 1]), cfg)
    if scale is not None:
        lim = lim * scale[c]
    ok = sides_cover(sums, w, q, cfg) if cfg.side_cover > 0 else np.ones(c.shape[0], dtype=bool)
    if cfg.level_ratio > 0:
        ok &= levels_off(sums, edges, w, q, rl.road_after[q], rl.grade[q], rl.step[q], cfg)
    if c_raised is not None and cfg.raised_share > 0:
        wq = w.take(q)
        after = rl.road_after[q]
        r0, r1 = np.where(after, wq.b0, wq.a0), np.where(after, wq.b1, wq.a1)
        d0, d1 = np.where(after, wq.a0, wq.b0), np.where(after, wq.a1, wq.b1)
        n_r, n_d = np.maximum(r1 - r0, 1), np.maximum(d1 - d0, 1)
        ok &= window_sum(c_raised, r0, r1) >= cfg.raised_share * n_r
        ok &= n_d - window_sum(c_raised, d0, d1) >= cfg.raised_share * n_d
    if rise_ratio > 0:
        ok &= ~raised_climbs(sums, w, q, rl.road_after[q], rl.grade[q], rl.step[q], rise_ratio, cfg)
    return np.where(ok, lim, np.inf)


# rise: the column test's ratio (road_line.raised_climbs; the kernel takes it for columns without classes)
@pytest.mark.parametrize("cfg, rise", [(FeatureConfig(), 0.0), (FeatureConfig(level_needs_outer=True, side_cover=0.9), 0.0),
                                       (FeatureConfig(level_ratio=0.0, side_cover=0.0, raised_share=0.0, height_min_per_m=0.0), 0.0),
                                       (FeatureConfig(raised_share=0.9, height_min=0.0, step_t=30.0), 0.0),
                                       (FeatureConfig(), 0.75), (FeatureConfig(level_ratio=0.0), 0.2)])
def test_step_limit_rows_match_road_line(cfg, rise):
    from curbnet.stages.features.height_step import road_line_windows
    p, line, col = _rings(12)
    same, _, s = line_arc(p, line, col, 1856, True, cfg)
    raised = np.abs(p[:, 1]) > 5.0
    sums = _ref_line_sums(s, same, p[:, 2])
    _, csum = K.line_sums_kernel(s, same, p[:, 2].copy(), np.abs(p[:, 1]), raised)
    rows = np.arange(1, s.size, 2)
    edges = WindowEdges(s).restrict(rows)
    w, rl = road_line_windows(edges, csum, None, cfg)
    rng = np.random.default_rng(12)
    noise = rng.uniform(0.0, 0.02, s.size)
    for scale in (None, rng.uniform(0.5, 1.5, s.size)):
        q = np.sort(rng.choice(rows.size, 800, replace=False))          # candidate positions among the rows
        c = rows[q]
        want = _ref_limit(c, q, p, sums, noise, scale, w, edges, rl, csum[:, 6] if cfg.raised_share > 0 else None, cfg,
                          rise)
        got = K.step_limit_rows(c, q, p[:, 0].copy(), p[:, 1].copy(), sums.u, noise,
                                np.zeros(0) if scale is None else scale, np.stack([w.b0, w.b1, w.a0, w.a1]), rl.se,
                                rl.road_after, rl.grade, rl.step, edges.ramp, edges.q, csum, cfg.height_min,
                                cfg.step_t, cfg.height_min_per_m, cfg.height_min_from, cfg.side_cover, cfg.side_near,
                                cfg.side_far, cfg.level_ratio, cfg.min_side_points, cfg.level_needs_outer,
                                cfg.raised_share, 0.0, rise, cfg.road_slope_max)
        assert np.array_equal(got, want)
        if rise > 0:                                                   # the test bites on these rings
            plain = K.step_limit_rows(c, q, p[:, 0].copy(), p[:, 1].copy(), sums.u, noise,
                                      np.zeros(0) if scale is None else scale, np.stack([w.b0, w.b1, w.a0, w.a1]),
                                      rl.se, rl.road_after, rl.grade, rl.step, edges.ramp, edges.q, csum,
                                      cfg.height_min, cfg.step_t, cfg.height_min_per_m, cfg.height_min_from,
                                      cfg.side_cover, cfg.side_near, cfg.side_far, cfg.level_ratio,
                                      cfg.min_side_points, cfg.level_needs_outer, cfg.raised_share)
            assert (np.isinf(got) & np.isfinite(plain)).any()
        assert np.isfinite(got).any() and (cfg.level_ratio == 0 or not np.isfinite(got).all())   # tests off: all pass


@pytest.mark.parametrize("seed", [0, 1])
def test_neighbour_sums_match_bincount(seed):
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-20, 20, (400, 2))
    line = rng.integers(0, 30, 400)
    pairs = cKDTree(xy).query_pairs(2.0, output_type="ndarray")
    p = xy.shape[0]
    i = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(p)])      # the NumPy version's neighbour list
    j = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(p)])
    x, y = xy[j, 0], xy[j, 1]
    want = [np.bincount(i, minlength=p).astype(np.float64), np.bincount(i, line[j] != line[i], minlength=p)]
    want += [np.bincount(i, v, minlength=p) for v in (x, y, x * x, x * y, y * y)]
    got = K.neighbour_sums(pairs, xy, line)
    assert pairs.shape[0] > 500
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert np.array_equal(K.neighbour_sums(np.zeros((0, 2), np.int64), xy, line)[0], np.ones(p))


def test_side_fits_match_side_fit():
    # The peaks' road lines (height_step.line_candidates) from the entry-major sums, as road_line.side_fit.
    p, line, col = _rings(13)
    same, _, s = line_arc(p, line, col, 1856, True, CFG)
    sums = _ref_line_sums(s, same, p[:, 2])
    _, c = K.line_sums_kernel(s, same, p[:, 2].copy(), np.abs(p[:, 1]), np.zeros(0, bool))
    rng = np.random.default_rng(13)
    peak = np.sort(rng.choice(p.shape[0], 300, replace=False))
    after = rng.random(300) < 0.5
    e = WindowEdges(s)
    i0 = np.where(after, e.at(CFG.side_near, peak), e.at(-CFG.side_far, peak))
    i1 = np.where(after, e.at(CFG.side_far, peak), e.at(-CFG.side_near, peak))
    i1[:5] = i0[:5]                                                 # empty and one-point windows
    i1[5:10] = i0[5:10] + 1
    want = side_fit(sums, i0, i1, 0.02)
    for g, w in zip(K.side_fits(c, i0, i1, 0.02), (want.mean_u, want.mean_z, want.beta)):
        assert np.array_equal(g, w)
    assert (np.abs(want.beta) == 0.02).any()


def test_spread_candidates_match_unique():
    # The cells around the feet, flagged and read back in order, are np.unique's (edges, wrap, overlaps).
    from curbnet.stages.features.curb_foot import SPREAD_COLS, SPREAD_ROWS, spread_candidates_numpy
    rng = np.random.default_rng(14)
    on_road, marked = rng.random((20, 120)) < 0.7, rng.random((20, 120)) < 0.2
    for fr, fc in ((rng.integers(0, 20, 30), rng.integers(0, 120, 30)), (np.array([0, 19, 19]), np.array([0, 119, 3])),
                   (np.zeros(0, np.int64), np.zeros(0, np.int64))):
        got = K.spread_candidates(fr, fc, on_road, marked, SPREAD_ROWS, SPREAD_COLS)
        assert np.array_equal(got, spread_candidates_numpy(fr, fc, on_road, marked)) and got.dtype == np.int64


@pytest.mark.parametrize("seed", [0, 1])
def test_spread_reach_matches_a_kd_tree(seed):
    # The feet within the ball, as scipy's cKDTree query (bounded) then d <= radius gave: random feet,
    # candidates placed on the sphere's surface (a few ulps either side), duplicates, no feet at all.
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(seed)
    radius = 0.25
    feet = rng.uniform(-3.0, 3.0, (300, 3)) * np.array([1.0, 1.0, 0.1])
    feet[:20] = feet[20:40]                                         # repeated feet
    way = rng.normal(size=(4000, 3))
    way /= np.linalg.norm(way, axis=1, keepdims=True)
    r = radius * (1.0 + rng.integers(-4, 5, 4000) * np.finfo(float).eps)
    cand = np.concatenate([feet[rng.integers(0, 300, 4000)] + way * r[:, None], rng.uniform(-3.5, 3.5, (4000, 3))])
    d = cKDTree(feet).query(cand, distance_upper_bound=radius * (1 + 1e-9))[0]
    got = K.spread_reach(feet, cand, radius)
    assert np.array_equal(got, d <= radius)
    assert 0.2 < got[:4000].mean() < 0.9                            # the surface cases fall on both sides
    assert not K.spread_reach(feet[:0], cand, radius).any()
    assert K.spread_reach(feet, cand[:0], radius).shape == (0,)
