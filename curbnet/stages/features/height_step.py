"""Stage 4b: the height-step test along lines (rings, or columns across the rings).

Every statistic uses *metric* windows of horizontal arc length (prefix sums and window entry
indices), so a road crown or cross-slope, which a fixed +-5-point window turns into a 2 cm step at
25 m, stays below the limits. Tests (paper / Wang 2021 / MATLAB segmentCurbPoints, adapted):
- height difference, over side windows [s - side_far, s - side_near] and [s + side_near, s + side_far]:
  the detrended step (a common slope removed) or a ramp-like step (see `ramp_step`) lies in
  [height_min + height_min_per_m * (range - height_min_from)+, height_max]; its local maximum
  along the line is a peak, and cells within band_m of a peak are the curb;
- height deviation: the std of z over +-window_m is at least height_std_min, max-min at most height_max;
- smoothness: the LOAM curvature |sum(X_j - X_i)| / (n |X_i|) over +-window_m is at least smoothness_min;
- horizontal continuity at the peak (see ring_continuity).

Speed: the detrended step is needed at every entry, but a step value below the lowest height
limit (`floor`) can neither pass nor beat a step that does, so the ramp test's outer windows, the
range-adaptive limit and the peak search only run where a value reaches `floor`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .curb_foot import feet
from .line_windows import SideWindows, WindowEdges, mark_ranges, prefix_sums, subset, window_rows, window_sum
from .ring_continuity import line_arc

if TYPE_CHECKING:
    from .config import FeatureConfig


def detrended_step(s: np.ndarray, same: np.ndarray, z: np.ndarray, w: SideWindows) -> np.ndarray:
    """(Q,) m, |gamma| of z = alpha + beta u + gamma [after] fitted over both side windows.

    u is the arc along the line; gamma is the step with the common slope removed, so a sloped
    road is no curb. By the analysis-of-covariance identity gamma = (mean z_a - mean z_b) -
    beta (mean u_a - mean u_b) with beta the pooled within-window slope, from window sums only.
    s, z (M,) m and same (M-1,) describe the lines; w holds the side windows of Q entries.
    """
    m = s.shape[0]
    starts = np.flatnonzero(np.concatenate([[True], ~same]))   # (L,) first entry of each line
    u = s - np.repeat(s[starts], np.diff(np.append(starts, m)))   # (M,) m, arc from the line start
    cu, cuu, cuz = prefix_sums(u), prefix_sums(u * u), prefix_sums(u * z)   # (M+1,) prefix sums of u, u^2, u z
    usb, usa = window_sum(cu, w.b0, w.b1), window_sum(cu, w.a0, w.a1)  # (Q,) m, u summed per window
    ub, ua = usb / w.nb, usa / w.na                             # (Q,) m, mean u
    suu = window_sum(cuu, w.b0, w.b1) - ub * usb + window_sum(cuu, w.a0, w.a1) - ua * usa   # (Q,) m^2, pooled centred sums
    suz = window_sum(cuz, w.b0, w.b1) - ub * w.zb + window_sum(cuz, w.a0, w.a1) - ua * w.za
    ok = w.enough & (suu > 1e-9)
    beta = suz / np.where(ok, suu, 1.0)
    return np.where(ok, np.abs(w.ma - w.mb - beta * (ua - ub)), 0.0)


def ramp_step(cz: np.ndarray, edges: WindowEdges, w: SideWindows, cfg: FeatureConfig, floor: float) -> np.ndarray:
    """(R,) m, |mean height after - before| where the change is local: a curb seen as a ramp.

    A ring meeting a curb at a shallow angle runs down its face over a metre or more; the common
    slope of the detrended model absorbs that ramp, so the plain difference of the side windows'
    means counts too, but only where the outer windows (one window length farther out) continue
    each side's height to within ramp_flat_ratio of the step: a sloped road or driveway changes
    height steadily, a curb once. Each of ramp_scales stretches the windows (longer ramps).

    cz : (M+1,) prefix sums of z; edges, w : window entries and side windows of the R entries;
    floor : m, steps below it are left at 0, so each further test only reads the entries that
    passed the ones before (the step, then the after side's outer window, then the before side's).
    """
    best = np.zeros(w.mb.shape)                                 # (R,) m
    for k in cfg.ramp_scales:   # a couple of scales, each whole-array
        sub, step = _ramp_scale(cz, edges, w, k, cfg, floor)
        best[sub] = np.maximum(best[sub], step)
    return best


def _ramp_scale(cz: np.ndarray, edges: WindowEdges, w: SideWindows, k: float, cfg: FeatureConfig,
                floor: float) -> tuple[np.ndarray, np.ndarray]:
    """(S,) positions and (S,) m steps of the ramp test at scale k that pass it (see ramp_step)."""
    def mean(i0, i1):
        n = i1 - i0
        return window_sum(cz, i0, i1) / np.maximum(n, 1), n >= cfg.min_side_points
    far, ratio = cfg.side_far * k, cfg.ramp_flat_ratio
    if k == 1:
        b, a, ok = w.mb, w.ma, w.enough
    else:
        (b, okb), (a, oka) = mean(edges.at(-far), w.b1), mean(w.a0, edges.at(far))   # (R,) m, side windows
        ok = okb & oka
    sub = np.flatnonzero(ok & (np.abs(a - b) >= floor))         # (S,) positions
    b, a = b[sub], a[sub]
    step = np.abs(a - b)                                         # (S,) m
    oa, oka = mean(edges.at(far, sub), edges.at(2 * far, sub))               # outer window after
    keep = oka & (np.abs(oa - a) <= ratio * step)
    sub, b, step = sub[keep], b[keep], step[keep]
    ob, okb = mean(edges.at(-2 * far, sub), edges.at(-far, sub))             # outer window before
    keep = okb & (np.abs(ob - b) <= ratio * step)
    return sub[keep], step[keep]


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


def _peaks(delta: np.ndarray, p: np.ndarray, half: tuple, floor: float, cfg: FeatureConfig,
           scale: np.ndarray | None = None) -> np.ndarray:
    """(P,) entries whose step passes the range-adaptive limits and is the largest within +-side_far.

    half : callables entries -> (E,) int64 window bounds b0, a1 (entry index of s -+ side_far).
    scale : optional (M,) per-entry factor on the lower height limit (see `line_candidates`)
    """
    m = delta.shape[0]
    c = np.flatnonzero((delta >= floor) & (delta <= cfg.height_max))   # (C,) the few possible steps
    # Range-adaptive lower limit: far rings are sparse and noisy, so their road crown,
    # cross-slope and range noise pass a fixed 5 cm test.
    h_min = cfg.height_min + cfg.height_min_per_m * np.maximum(np.hypot(p[c, 0], p[c, 1]) - cfg.height_min_from, 0)
    if scale is not None:
        h_min = h_min * scale[c]
    # At least both line neighbours (cheap), then the largest within +-side_far.
    prev_d = np.where(c > 0, delta[np.maximum(c - 1, 0)], 0.0)
    next_d = np.where(c < m - 1, delta[np.minimum(c + 1, m - 1)], 0.0)
    dc = delta[c]
    sel = c[(dc >= h_min) & (dc >= prev_d) & (dc >= next_d)]
    if sel.size == 0:
        return sel
    w0, w1 = half[0](sel), half[1](sel)
    j = w0[:, None] + np.arange(min(cfg.max_window_points, int((w1 - w0).max())))
    local_max = np.where(j < w1[:, None], delta[np.minimum(j, m - 1)], 0).max(axis=1)
    return sel[delta[sel] >= local_max]


def line_candidates(p: np.ndarray, line: np.ndarray, col: np.ndarray, width: int, ring: bool,
                    cfg: FeatureConfig, scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Curb candidates among points ordered along lines, and the points the fits use.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame; line (M,) line id; col (M,) column (rings only)
    width : columns per ring; ring : the lines are rings (else columns)
    scale : optional (M,) float > 0, per-entry factor on the lower limits (height step, height std,
        smoothness): below 1 relaxes them (a confident CNN), above 1 tightens them

    Returns
    -------
    curb : (M,) bool, the band around each peak, its foot and lower face
    fit : (M,) bool, the foot and lower face (the curb's bottom edge in XY)
    """
    m = p.shape[0]
    none = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    if m < 2:
        return none
    same, pair_ok, s = line_arc(p, line, col, width, ring, cfg)
    edges = WindowEdges(s)
    # Rings are dense (nearly every entry holds both windows); columns are not.
    rows = None if ring else window_rows(s, edges.ramp, cfg)    # (R,) entries that may step; None: all
    if rows is not None:
        if rows.size == 0:
            return none
        edges = edges.restrict(rows)
    z = np.ascontiguousarray(p[:, 2])                           # (M,) m
    cz = prefix_sums(z)                                             # (M+1,) m, prefix sums of z
    w = SideWindows.build(edges, cz, cfg)                       # windows of the R entries
    if cfg.clean_windows:
        # No occlusion gap inside the windows: a step into a skipped car or pole is no curb.
        bad = np.concatenate([[0], np.cumsum(same & ~pair_ok)])    # (M,) bad gaps before entry i
        w = w._replace(enough=w.enough & (bad[np.maximum(w.a1 - 1, 0)] - bad[w.b0] == 0))
    # No step below the lowest height limit can pass or outrank one that does.
    floor = cfg.height_min if cfg.height_min_per_m >= 0 else -np.inf   # m
    if scale is not None:
        floor *= float(scale.min())
    step = np.zeros(w.b0.shape[0])                              # (R,) m
    if cfg.detrended_step:
        e = subset(w.enough)                                    # entries with both windows filled
        d = detrended_step(s, same, z, w.take(e))
        if e is None:
            step = d
        else:
            step[e] = d
    if cfg.ramp_flat_ratio > 0:
        step = np.maximum(step, ramp_step(cz, edges, w, cfg, floor))
    if rows is None:
        delta, at = step, (lambda e: e)                         # (M,) m, step per entry
    else:
        delta = np.zeros(m)
        delta[rows] = step
        at = lambda e: np.searchsorted(rows, e)                 # noqa: E731, entries -> positions in rows
    peak = _peaks(delta, p, (lambda e: w.b0[at(e)], lambda e: w.a1[at(e)]), floor, cfg, scale)   # (P,) entries
    if peak.size == 0:
        return none
    # The paper's tests at the peaks (hi > lo always: the window holds the peak itself).
    lo = np.searchsorted(s, s[peak] - cfg.window_m, "left")
    hi = np.searchsorted(s, s[peak] + cfg.window_m, "right")
    zr, std, smooth = window_stats(p, lo, hi, cfg.max_window_points)
    # Horizontal continuity on both sides of the peak (or the line ends there).
    gap_b, gap_a = np.maximum(peak - 1, 0), np.minimum(peak, m - 2)   # (P,) gap entries before, after
    h_ok = ((peak == 0) | ~same[gap_b] | pair_ok[gap_b]) & ((peak == m - 1) | ~same[gap_a] | pair_ok[gap_a])
    k_lim = 1.0 if scale is None else scale[peak]              # (P,) or scalar, limit factor
    good = (zr <= cfg.height_max) & (std >= cfg.height_std_min * k_lim) & (smooth >= cfg.smoothness_min * k_lim) & h_ok
    peak = peak[good]
    # Band: every point within band_m of a kept peak.
    band = mark_ranges(m, np.searchsorted(s, s[peak] - cfg.band_m, "left"),
                       np.searchsorted(s, s[peak] + cfg.band_m, "right"))
    # Which side window lies farther from the ego (mean |y|), at the peaks only.
    k = at(peak)                                                # (P,) positions in rows
    ay = prefix_sums(np.abs(p[:, 1]))                               # (M+1,) m, prefix sums of |y|
    wk = w.take(k)
    y_b = window_sum(ay, wk.b0, wk.b1) / wk.nb
    y_a = window_sum(ay, wk.a0, wk.a1) / wk.na
    after = wk.ma < wk.mb                                       # (P,) the road lies after the peak
    foot, face = feet(p, line, peak, after, (y_a > y_b) != after, cfg)
    return band | foot | face, foot | face
