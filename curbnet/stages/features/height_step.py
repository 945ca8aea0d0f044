"""Stage 4b: the height-step test along lines (rings, or columns across the rings).

Every statistic uses *metric* windows of horizontal arc length (prefix sums and window entry
indices), so a road crown or cross-slope, which a fixed +-5-point window turns into a 2 cm step at
25 m, stays below the limits. Tests (paper / Wang 2021 / MATLAB segmentCurbPoints, adapted):
- height difference: the road-line step (`road_line`: the raised side window's mean above the
  road side window's own line, side windows [s - side_far, s - side_near] and
  [s + side_near, s + side_far]) reaches its lower limit (`road_line.step_limit`: a fixed floor,
  the line's measured noise, optionally range) and at most height_max, the surface beyond the
  raised side stops rising (`road_line.levels_off`), and the step is the largest passing one
  within +-side_far along the line (a peak);
- height deviation: the std of z over +-window_m is at least height_std_min, max-min at most height_max;
- smoothness: the LOAM curvature |sum(X_j - X_i)| / (n |X_i|) over +-window_m is at least smoothness_min;
- horizontal continuity at the peak (see ring_continuity);
- without classes, optionally (road_both > 0), the ground model's road (the split's drivable
  cells) must not fill both side windows: a crown or a cross-slope change within the ego's road
  is no curb (002 frames 00-44 without labels: 94 % of the false curb cells lay on Road). It needs
  a ground model whose road reaches the curbs (ground.road_under_harmonics). With road_both 0.5
  and road_under_harmonics 4, chosen on the tuning data (no labels, 002 00-44: P / R / F1 0.428 /
  0.412 / 0.420 -> 0.670 / 0.411 / 0.509, 45-49 F1 0.355 -> 0.385; the hybrid 0.392 -> 0.495;
  simulated tuning seeds F1 -0.008 to +0.003), the streets no tuning saw did not follow (no-label
  hybrid F1: unseen curve 0.714 -> 0.723, parked-driveways 0.607 -> 0.573, intersection 0.660 ->
  0.645, SemanticKITTI 0.223 -> 0.180, 002 test 0.011 -> 0.012): off by default. The road it
  reads since is `road_beyond` (a column's last drivable cell, a curb's foot, is left out), which on
  the tuning data keeps the simulated seeds within 0.004 of F1 and 002 00-44 at 0.503 (P 0.631,
  R 0.419). On the streets no tuning saw it went: unseen curve 0.714 -> 0.721, parked-driveways
  0.607 -> 0.612, intersection 0.660 -> 0.644, SemanticKITTI 0.223 -> 0.216 (no-label hybrid F1):
  still off.
Each kept peak is a *crossing* of the line over a curb: the cells within band_m of it, its foot
(the bottom of the face, `curb_foot.find_feet`) and lower face.

Speed: the step is needed at every entry, but a step below the lowest height limit (`floor`) can
neither pass nor beat a step that does, so the limits, the level test and the peak search only
run where a value reaches `floor`. The passes over every entry (arc, prefix sums, class edges,
side windows and step, feet) are compiled loops (`kernels`), one per line set.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Callable, NamedTuple

import numpy as np

from .curb_foot import RoadLines, find_feet, foot_points
from .kernels import (arc_tables, before_resid_rows, class_edge_rows, line_sums_kernel, road_line_rows, side_fits,
                      step_limit_rows)
from .line_windows import DENSE, SideWindows, WindowEdges, column_sum, thinned, window_rows
from .ring_continuity import line_arc
from .road_line import RoadLineStep, line_noise

if TYPE_CHECKING:
    from .config import FeatureConfig

NOISE_SPACING_M = 0.25  # m, with classes a line's noise is measured at entries this far apart (all of its road)



class LineCrossings(NamedTuple):
    """The curb crossings found along lines: P peaks and the K entries marked for them."""

    peak: np.ndarray        # (P,) int64 entries of the height-step peaks
    foot: np.ndarray        # (P,) int64 entries of their feet (the bottom of the face)
    step: np.ndarray        # (P,) m, the step heights
    rising: np.ndarray      # (P,) bool, the step rises away from the ego (|y| grows): an ego-road curb
    entries: np.ndarray     # (K,) int64 entries marked curb (band, foot, face; may repeat)
    of_peak: np.ndarray     # (K,) int64, the crossing (0..P-1) each entry belongs to
    fit: np.ndarray         # (K,) bool, the entry is a foot or lower-face point (what the fits use)
    noise: np.ndarray       # (L,) m, each line's measured noise (residual std of its road-line fits; 0 when given)
    beyond: np.ndarray | None = None   # (P,) bool, the step lies beyond another's raised side (features.back_edge_m)

    @classmethod
    def empty(cls, n_lines: int = 0) -> "LineCrossings":
        i, b = np.zeros(0, np.int64), np.zeros(0, bool)
        return cls(i, i, np.zeros(0), b, i, i, b, np.zeros(n_lines), b)

    def masks(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(M,) bool curb entries and (M,) bool fit entries."""
        curb, fit = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
        curb[self.entries] = True
        fit[self.entries[self.fit]] = True
        return curb, fit


def window_stats(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, cap: int):
    """z max-min (m), z std (m) and LOAM smoothness of p[lo:hi] per query; (Q,) each, hi > lo."""
    j = lo[:, None] + np.arange(min(cap, int((hi - lo).max(initial=1))))   # (Q, cap) entry indices
    inside = j < hi[:, None]
    q = p[np.minimum(j, p.shape[0] - 1)]                        # (Q, cap, 3) m
    n = inside.sum(axis=1)
    z = q[..., 2]
    zr = np.where(inside, z, -np.inf).max(axis=1) - np.where(inside, z, np.inf).min(axis=1)
    mean = np.where(inside, z, 0).sum(axis=1) / n
    std = np.sqrt(np.where(inside, (z - mean[:, None]) ** 2, 0).sum(axis=1) / n)
    centre = p[lo + (hi - lo) // 2]                             # (Q, 3) m, the window's middle point
    diff = np.where(inside[..., None], q - centre[:, None], 0).sum(axis=1)
    smooth = np.linalg.norm(diff, axis=1) / (n * np.maximum(np.linalg.norm(centre, axis=1), 1e-3))
    return zr, std, smooth


def road_line_windows(edges: WindowEdges, c: np.ndarray, bad: np.ndarray | None, cfg: FeatureConfig
                      ) -> tuple[SideWindows, RoadLineStep]:
    """The side windows and road-line step of the entries `edges` was made for, in one compiled pass
    (kernels.road_line_rows: what SideWindows.build and road_line.road_line_step compute, to the bit).

    c : (M+1, 8) prefix sums of kernels.line_sums_kernel; bad : optional (M,) int64 occlusion gaps
    before each entry (clean_windows: a window holding one is not filled).
    """
    win, enough, vals, road_after = road_line_rows(
        edges.ramp, edges.q, c, np.zeros(0, np.int64) if bad is None else bad, float(cfg.side_near),
        float(cfg.side_far), int(cfg.min_side_points), float(cfg.road_slope_max), float(cfg.road_flatter),
        float(cfg.inward_weight), bool(cfg.outward_rise))
    b0, b1, a0, a1 = win
    nb, na = np.maximum(b1 - b0, 1), np.maximum(a1 - a0, 1)
    # No z sums: only the peaks' windows are read after the step (KITTI frame without labels,
    # 99k rows: 0.8 ms a frame for four gathers nothing read).
    w = SideWindows(b0, b1, a0, a1, nb, na, None, None, None, None, enough)
    return w, RoadLineStep(vals[0], road_after, vals[1], vals[2], vals[3])


def sampled_resid(edges: WindowEdges, s: np.ndarray, c: np.ndarray, cfg: FeatureConfig,
                  rows: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The before windows' fit residual std (m) at the entries `rows` (the first of each
    NOISE_SPACING_M of arc, from kernels.arc_tables; None: all) with both windows filled, and
    those entries: (Q,) each."""
    rows = np.arange(s.shape[0]) if rows is None else rows
    resid, enough = before_resid_rows(edges.ramp, s[rows], c, float(cfg.side_near), float(cfg.side_far),
                                      int(cfg.min_side_points), float(cfg.road_slope_max))
    return resid[enough], rows[enough]


def class_edges(edges: WindowEdges, raised: np.ndarray, c: np.ndarray, far: float, rows: np.ndarray | None
                ) -> np.ndarray:
    """(R,) int64, the entries of rows (None: all) with both a raised-class and an other entry of
    their line within +-far (m); raised (M,) bool, c (M+1, 8) prefix sums (column 6: the raised classes)."""
    return class_edge_rows(edges.ramp, edges.s, np.zeros(0, np.int64) if rows is None else rows, raised, c, float(far))


def _peaks(delta: np.ndarray, limit, half: tuple, floor: float, cfg: FeatureConfig) -> np.ndarray:
    """(P,) entries whose step passes its lower limit and is the largest passing one within their half windows.

    limit : callable (C,) entries -> (C,) m, their lower limits (only the few entries at or above
        `floor` are asked)
    half : callables entries -> (E,) int64 window bounds b0, a1 (entry indices of s -+ the half window).
    """
    m = delta.shape[0]
    c = np.flatnonzero((delta >= floor) & (delta <= cfg.height_max))   # (C,) the few possible steps
    c = c[delta[c] >= limit(c)]
    if c.size == 0:
        return c
    # Only passing steps compete: a spurious step beside a gap (which fails its limit) must not
    # outrank a curb next to it. The passing entries are few, so each is compared with the
    # passing entries inside its half windows only.
    dc = delta[c]                                               # (C,) m
    lo = np.searchsorted(c, half[0](c), "left")                # (C,) first passing entry in the window
    hi = np.searchsorted(c, half[1](c), "left")                # (C,) one past the last
    width = int((hi - lo).max())
    j = lo[:, None] + np.arange(width)                          # (C, width) passing entries
    local_max = np.where(j < hi[:, None], dc[np.minimum(j, c.size - 1)], 0.0).max(axis=1)
    return c[dc >= local_max]


def beyond_raised(peak: np.ndarray, after: np.ndarray, line: np.ndarray, s: np.ndarray, reach: float,
                  apart: float) -> np.ndarray:
    """(P,) bool, peaks that lie on another peak's raised side: the next peak on their road side
    (same line, more than `apart` and at most `reach` m of arc away) has its road side away from
    them, so the surface between is that step's raised top.

    The ego road's curb is the first step up from the road along a line; a second one beyond it
    with no step between (a sidewalk's back edge up to a verge or a planter) is not. The curb
    beyond a median is: the median's far side steps down to the road again, and that step is the
    next peak on the curb's road side. Peaks within `apart` (side_far: one crossing's windows, as
    a face the HDL-64E's rows hit two or three times) are the same crossing.

    Without labels on the simulated tuning curve (Pandar64, seed 100), 4208 of the 7000 false curb
    cells lay on the Ground at the sidewalk's back edge (looked at). Dropped before the line
    agreement, such peaks let other crossings there agree (on an HDL-64E intersection, frame 0:
    1187 -> 1966 false cells), so `curb_features` drops them after it.

    peak (P,) entries in increasing order; after (P,) bool, the road lies after the peak; line (M,)
    line ids; s (M,) m, arc along the lines.
    """
    p = peak.size
    out = np.zeros(p, dtype=bool)
    if p < 2:
        return out
    same = line[peak[1:]] == line[peak[:-1]]                    # (P-1,) consecutive peaks share a line
    gap = s[peak[1:]] - s[peak[:-1]]                            # (P-1,) m of arc between them
    near = same & (gap > apart) & (gap <= reach)                # (P-1,) ...another crossing, within reach
    # road after peak i: its road-side neighbour is i+1, beyond whose raised side i lies if its road is after too
    out[:-1] |= after[:-1] & near & after[1:]
    # road before peak i: the neighbour is i-1, whose road must lie before it
    out[1:] |= ~after[1:] & near & ~after[:-1]
    return out


def line_candidates(p: np.ndarray, line: np.ndarray, col: np.ndarray, width: int, ring: bool,
                    cfg: FeatureConfig, scale: np.ndarray | None = None,
                    noise: np.ndarray | None = None, raised: np.ndarray | None = None,
                    road: np.ndarray | None = None,
                    noise_ready: Callable[[np.ndarray], None] | None = None) -> LineCrossings:
    """Curb crossings among points ordered along lines.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame; line (M,) line id; col (M,) column (rings only)
    width : columns per ring; ring : the lines are rings (else columns)
    scale : optional (M,) float > 0, per-entry factor on the lower limits (height step, height std,
        smoothness): below 1 relaxes them (a confident CNN), above 1 tightens them
    noise : optional (M,) m, each entry's noise for the lower limit and the foot (columns take
        their rings'), or a callable returning it, called once when the noise is first needed (so
        a column pass can start before its rings' noise is known); None: each line's own,
        measured here (`road_line.line_noise`)
    raised : optional (M,) bool, the entry's class may be a curb's raised side (sidewalk, ground);
        with raised_share > 0 the raised side window must hold at least that share of such entries
    road : optional (M,) bool, the ground model's road (without classes): with road_both > 0 a step
        whose both side windows hold that share of it is no curb; unused when `raised` is given
    noise_ready : optional, called with the lines' noise (L,) m as soon as it is measured (with
        `raised`, right after the prefix sums, so also when the lines hold no class edge; without,
        before the peaks; a column pass on another thread waits for it); not called when the search
        ends before (then the noise is `LineCrossings.noise`, zeros)

    Returns
    -------
    LineCrossings (entries index p; `masks(M)` gives the curb and fit masks)
    """
    m = p.shape[0]
    p = np.asfortranarray(p)         # (M, 3) m, each coordinate contiguous (the kernels take them apart)
    n_lines = int(line.max()) + 1 if m else 0
    none = LineCrossings.empty(n_lines)
    if m < 2:
        return none
    same, pair_ok, s = line_arc(p, line, col, width, ring, cfg)
    bounded = raised is not None and cfg.raised_share > 0
    # One pass over s: the window ramp, the rings' evaluation rows (one per eval_spacing_m of arc)
    # and, with classes, the noise sample's rows (one per NOISE_SPACING_M, sampled_resid).
    ramp, thin_eval, thin_noise = arc_tables(s, float(cfg.eval_spacing_m) if ring else 0.0,
                                             NOISE_SPACING_M if noise is None and bounded else 0.0)
    edges = WindowEdges(s, ramp=ramp)
    # Rings are dense (nearly every entry holds both windows); columns are not. Near rings hold a
    # point every 1-2 cm: the step is evaluated every eval_spacing_m (the windows still sum every point).
    if ring:
        rows = thinned(thin_eval, m) if cfg.eval_spacing_m > 0 else None   # (R,) entries; None: all
    else:
        rows = window_rows(s, edges.ramp, cfg)
    line_edges = edges                                          # every entry's (for the noise)
    z = np.ascontiguousarray(p[:, 2])                           # (M,) m
    # Prefix sums over all entries in one pass: u (arc from the line start), u^2, z, u z, z^2, |y|, raised.
    road_both = float(cfg.road_both) if (road is not None and raised is None) else 0.0
    # Columns without classes: nothing else tells a ramp from a curb there (road_line.raised_climbs).
    rise_ratio = float(cfg.column_rise_ratio) if not ring and raised is None else 0.0
    raised_free = raised is None                                # no classes: the geometry alone decides
    if raised is not None:
        raised = np.asarray(raised, bool)
    elif road_both > 0:
        raised = np.asarray(road, bool)     # the prefix sums' class column holds the road then
    else:
        raised = np.zeros(0, bool)
    u, csum = line_sums_kernel(s, same, z, np.abs(p[:, 1]), raised)
    # csum (M+1, 8): the prefix sums, entry-major (columns u, u^2, z, u z, z^2, |y|, raised).
    line_sigma = None                                           # (L,) m, once measured
    if noise is None and bounded:
        # The noise is the line's, not its class edges' (where windows span the face): sampled over
        # all of it, which needs only the prefix sums, so it is measured first and a column pass
        # waiting for it on the other thread goes on ~1.5 ms sooner (SemanticKITTI frame, labels).
        resid, at = sampled_resid(line_edges, s, csum, cfg, thinned(thin_noise, m))   # (Q,) m, entries
        line_sigma = line_noise(resid, line[at], n_lines)
        if noise_ready is not None:
            noise_ready(line_sigma)
    if bounded:
        # With classes, a step can only pass where both kinds lie within side_far: the work is
        # bounded by the class edges, not by the road's area (a wide road holds most cells).
        if rows is not None and rows.size == 0:
            return none
        rows = class_edges(edges, raised, csum, cfg.side_far, rows)
    if rows is not None:
        if rows.size == 0:
            return none
        edges = edges.restrict(rows)
    bad = np.concatenate([[0], np.cumsum(same & ~pair_ok)]) if cfg.clean_windows else None   # (M,) bad gaps before entry i
    r_all = np.arange(m) if rows is None else rows              # (R,) entries of the windows
    # The road-line step of every entry whose windows are filled (0 elsewhere).
    floor = cfg.height_min * (1.0 if scale is None else float(scale.min()))   # m
    w, rl = road_line_windows(edges, csum, bad, cfg)            # windows and steps of the R entries
    step, road_after, se, grade = rl.step, rl.road_after, rl.se, rl.grade   # (R,) each
    if w.enough.mean() <= DENSE:
        # As computed on the filled entries only: unfilled ones read no step and no road side.
        empty = ~w.enough
        road_after[empty], se[empty], grade[empty] = False, 1.0, 0.0
    if noise is None:
        if line_sigma is None:
            # The road-side fits' residual std of the entries with both windows filled, and those entries.
            line_sigma = line_noise(rl.resid[w.enough], line[r_all[w.enough]], n_lines)   # (L,) m
            if noise_ready is not None:
                noise_ready(line_sigma)
        noise = line_sigma[line]                               # (M,) m per entry
    else:
        line_sigma = np.zeros(n_lines)
        if callable(noise):
            noise = np.asarray(noise())                         # (M,) m, e.g. the rings' (may wait for them)
    # No step below the lowest height limit can pass or outrank one that does.
    if rows is None:
        delta, at = step, (lambda e: e)                         # (M,) m, step per entry
    else:
        delta = np.zeros(m)
        delta[rows] = step
        at = lambda e: np.searchsorted(rows, e)                 # noqa: E731, entries -> positions in rows

    win = np.stack([w.b0, w.b1, w.a0, w.a1])                    # (4, R) int64 side window edges
    share = float(cfg.raised_share) if bounded else 0.0

    def limit(c: np.ndarray) -> np.ndarray:                     # (C,) m, lower limits of entries c
        # road_line.step_limit (times scale) where sides_cover, levels_off and the class shares
        # pass (the raised side mostly sidewalk / ground, the road side mostly road), in one
        # compiled pass (kernels.step_limit_rows).
        out = np.full(c.size, np.inf)
        # Every limit is at least height_min * scale of its entry (max(height_min, .) plus a range
        # term >= 0, times scale > 0; rounding is monotone), so a step below that fails whatever the
        # rest: `floor` is the smallest scale's, and where one cell is sure (a 2.5 cm floor) twice
        # as many steps reached it (SemanticKITTI frame, hybrid: rings 9332 against 5043 at 5 cm).
        ask = slice(None) if scale is None else delta[c] >= cfg.height_min * scale[c]
        out[ask] = step_limit_rows(c[ask], at(c[ask]), p[:, 0], p[:, 1], u, noise,
                                   np.zeros(0) if scale is None else scale,
                                   win, se, road_after, grade, step, edges.ramp, edges.q, csum, float(cfg.height_min),
                                   float(cfg.step_t), float(cfg.height_min_per_m), float(cfg.height_min_from),
                                   float(cfg.side_cover), float(cfg.side_near), float(cfg.side_far),
                                   float(cfg.level_ratio), int(cfg.min_side_points), bool(cfg.level_needs_outer),
                                   share, road_both, rise_ratio, float(cfg.road_slope_max))
        return out
    # One peak per crossing: a step is the largest passing one within +-side_far (a gutter seen
    # from the crown side 1-2 m before the face is the same curb).
    peak = _peaks(delta, limit, (lambda e: w.b0[at(e)], lambda e: w.a1[at(e)]), floor, cfg)   # (P,) entries
    if peak.size and (cfg.height_std_min > 0 or cfg.smoothness_min > 0):
        # The paper's tests at the peaks (hi > lo always: the window holds the peak itself).
        lo = np.searchsorted(s, s[peak] - cfg.window_m, "left")
        hi = np.searchsorted(s, s[peak] + cfg.window_m, "right")
        zr, std, smooth = window_stats(p, lo, hi, cfg.max_window_points)
        k_lim = 1.0 if scale is None else scale[peak]          # (P,) or scalar, limit factor
        peak = peak[(zr <= cfg.height_max) & (std >= cfg.height_std_min * k_lim) & (smooth >= cfg.smoothness_min * k_lim)]
    # Horizontal continuity on both sides of the peak (or the line ends there).
    gap_b, gap_a = np.maximum(peak - 1, 0), np.minimum(peak, m - 2)   # (P,) gap entries before, after
    peak = peak[((peak == 0) | ~same[gap_b] | pair_ok[gap_b]) & ((peak == m - 1) | ~same[gap_a] | pair_ok[gap_a])]
    if peak.size == 0:
        return none
    k = at(peak)                                                # (P,) positions in rows
    after = road_after[k]                                       # (P,) the road lies after the peak
    # Without classes, a step beyond the raised side of another (a sidewalk's back edge) is marked,
    # and dropped after the line agreement (before it, its absence would change its neighbours').
    beyond = (beyond_raised(peak, after, line, s, float(cfg.back_edge_m), float(cfg.side_far))
              if cfg.back_edge_m > 0 and raised_free else np.zeros(peak.size, dtype=bool))
    wk = w.take(k)
    # The ego road's curbs rise away from it (|y| grows from the road side to the raised side):
    # a step down beyond a sidewalk (to lower ground) or up onto a median's far side is no foot
    # of the ego road's curb.
    y_b = column_sum(csum, 5, wk.b0, wk.b1) / wk.nb
    y_a = column_sum(csum, 5, wk.a0, wk.a1) / wk.na
    rising = (y_a > y_b) != after if cfg.outward_rise else np.ones(peak.size, dtype=bool)
    i0, i1 = np.where(after, wk.a0, wk.b0), np.where(after, wk.a1, wk.b1)   # (P,) road window entries
    tol = np.maximum(cfg.foot_tol, cfg.foot_noise_k * noise[peak])      # (P,) m
    far = cfg.side_far                                          # m, the road window's length
    for refit in range(cfg.foot_refits + 1):
        # road_line.side_fit's lines, compiled (kernels.side_fits)
        road = RoadLines(*side_fits(csum, i0, i1, float(cfg.road_slope_max)))
        foot, found = find_feet(p, u, line, peak, after, road, tol, cfg)
        if refit == cfg.foot_refits:
            break
        # A ring grazing a smeared face has its lower part inside the peak's road window, which
        # tilts the line up and stops the walk early: fit the road again beyond the foot found.
        sf = s[foot]
        j0 = np.where(after, np.searchsorted(s, sf + cfg.side_near, "left"), np.searchsorted(s, sf - far, "left"))
        j1 = np.where(after, np.searchsorted(s, sf + far, "left"), np.searchsorted(s, sf - cfg.side_near, "left"))
        enough = j1 - j0 >= cfg.min_side_points
        i0, i1 = np.where(enough, j0, i0), np.where(enough, j1, i1)
    foot, located, f_ent, f_of = foot_points(p, u, line, foot, found, after, road, delta[peak], tol, cfg, ring)
    keep = (rising & located)[f_of]                              # feet only where the step rises outward
                                                                 # and the bottom edge is located
    f_ent, f_of = f_ent[keep], f_of[keep]
    # Band: every point within band_m of each peak (of its foot with band_at_foot).
    centre = foot if cfg.band_at_foot else peak
    lo = np.searchsorted(s, s[centre] - cfg.band_m, "left")
    hi = np.searchsorted(s, s[centre] + cfg.band_m, "right")
    n = hi - lo                                                 # (P,) entries per band
    b_of = np.repeat(np.arange(peak.size), n)
    b_ent = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
    return LineCrossings(peak, foot, delta[peak], rising, np.concatenate([b_ent, f_ent]),
                         np.concatenate([b_of, f_of]),
                         np.concatenate([np.zeros(b_ent.size, bool), np.ones(f_ent.size, bool)]), line_sigma, beyond)
