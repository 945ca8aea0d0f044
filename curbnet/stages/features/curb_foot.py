"""Stage 4c: the curb's foot (bottom edge) at each height-step peak: the points the fits use.

A ring that meets a curb at a shallow angle runs down the face over a metre or more, so a
height-step peak sits anywhere on it; the truth line (and what a planner needs) is the bottom
edge. Real roads fall towards the gutter, so the lowest point near a step lies inside the road,
not at the curb: the foot is where the profile leaves the road side's own line (see
`feet_above_line`). Road-level points within foot_band_m of it join it, and so does the face's
lower part (below face_fraction of the step), which lies within a few cm of the bottom edge in
XY even on a sloped face. Distances are horizontal, not arc: a swept face has collapsed to zero
arc length (see ring_continuity.line_arc).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import FeatureConfig

FOOT_NEIGHBOURS = 8  # line entries either side of a foot searched for its road-level neighbours
FACE_TOP = 0.8       # 1, a point below this share of the step above the road line is on the face, not the top


def _walk(p: np.ndarray, line: np.ndarray, start: np.ndarray, step: np.ndarray, k: np.ndarray,
          reach: float) -> tuple[np.ndarray, np.ndarray]:
    """(Q, K) entries start + step * k along each start's line, and (Q, K) bool those on the same
    line within `reach` metres (XY) of the start."""
    m = p.shape[0]
    j = start[:, None] + step[:, None] * k[None, :]
    jc = np.clip(j, 0, m - 1)
    ok = (j >= 0) & (j < m) & (line[jc] == line[start][:, None])
    ok &= np.hypot(p[jc, 0] - p[start, 0][:, None], p[jc, 1] - p[start, 1][:, None]) <= reach
    return jc, ok


def feet_above_line(p: np.ndarray, u: np.ndarray, line: np.ndarray, peak: np.ndarray, road_after: np.ndarray,
                    road: tuple[np.ndarray, np.ndarray, np.ndarray], step: np.ndarray, tol: np.ndarray,
                    cfg: FeatureConfig, dense: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The feet (and lower faces) of the peaks: the bottom of the face, on the road's own line.

    Heights are read above the road side's line (`road_line.side_fit` of the peak's road window),
    so on a road that falls towards the gutter the foot is where the profile leaves that line,
    not the lowest point near the step (which lies inside the road). From each peak the foot is
    the first point towards the road side that is back within `tol` of the line (the peak itself
    when it is); road-level points within foot_band_m of it join it, and so does the face up to
    face_fraction of the step.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame, points ordered along lines; u (M,) m arc from the
        line start; line (M,) line id
    peak : (P,) entries; road_after (P,) bool, the road side lies after the peak
    road : (mean_u, mean_z, beta), each (P,): the road side's line z = mean_z + beta (u - mean_u)
    step : (P,) m, the step; tol : (P,) m, how far above the line a foot may lie
    dense : the lines are rings (a point every few cm): a face point beyond a gap locates the foot
        too; along columns only a near point does (their next point is a ring gap away, often on
        the sidewalk top, which a road line falling to the gutter makes look low)

    Returns
    -------
    foot : (P,) int64, each peak's foot entry
    located : (P,) bool, the next point towards the raised side lies within foot_gap_m (or low on the
        face): the foot is the bottom edge, not just the last road point before a ring gap
    entries, of_peak : (K,) int64 each, the foot and face entries and the peak (0..P-1) they belong to
    """
    m = p.shape[0]
    mu, mz, beta = road
    z = p[:, 2]

    def above(jc, rows):                # (Q, K) m, heights above the road lines of peaks `rows`
        return z[jc] - (mz[rows, None] + beta[rows, None] * (u[jc] - mu[rows, None]))
    pid = np.arange(peak.size)
    k = np.arange(cfg.max_window_points)
    down = np.where(road_after, 1, -1)                            # (P,) entry step towards the road
    reach = cfg.side_far * max(cfg.step_scales)                   # m, the longest windows
    jc, ok = _walk(p, line, peak, down, k, reach)                 # (P, K) from the peak towards the road
    hit = ok & (above(jc, pid) <= tol[:, None])
    found = hit.any(axis=1)
    first = np.argmax(hit, axis=1)                                # (P,) walk step of the first road-level point
    f = np.where(found, jc[pid, first], peak)                     # (P,) foot entries
    # A peak can sit on the road just before the face (the step is largest once the far window
    # holds all of the raised side): then walk towards the raised side while still on the road line.
    up, up_ok = _walk(p, line, f, -down, k, reach)                # (P, K) from the foot towards the raised side
    on_line = np.cumprod(up_ok & (above(up, pid) <= tol[:, None]), axis=1).astype(bool)
    last = on_line.sum(axis=1) - 1                                # (P,) walk step of the last road-level point
    f = np.where(found & (last > 0), up[pid, np.maximum(last, 0)], f)
    first = np.where(found & (last > 0), 1, first)                # the point before it lies on the face
    if cfg.foot_gap_m > 0:
        # A sparse line (a column, a far ring) jumps from the road to the face: the curb's bottom
        # edge lies between the two points, nearer the low face point than a road point far before it.
        prev = np.clip(f - down, 0, m - 1)                        # (P,) the point after the foot, towards the peak
        low = above(prev[:, None], pid)[:, 0] < cfg.face_fraction * step
        gap = np.hypot(p[prev, 0] - p[f, 0], p[prev, 1] - p[f, 1]) > cfg.foot_gap_m
        f = np.where(found & (first > 0) & low & gap, prev, f)
    # The bottom edge is located only where the next point towards the raised side is near (or low
    # on the face): across a ring gap of a metre the curb lies anywhere in it, and such a foot,
    # a metre inside the road, would pull the fits off the curb.
    nxt = np.clip(f - down, 0, m - 1)                             # (P,) next entry towards the raised side
    near_next = (line[nxt] == line[f]) & (np.hypot(p[nxt, 0] - p[f, 0], p[nxt, 1] - p[f, 1]) <= cfg.foot_gap_m)
    # A point on the face (below FACE_TOP of the step) locates the edge too: a vertical face's points
    # stand on the bottom edge in XY, however far along the curb the ring reaches them.
    on_face = dense & (line[nxt] == line[f]) & (above(nxt[:, None], pid)[:, 0] < FACE_TOP * step)
    located = near_next | on_face if cfg.foot_gap_m > 0 else np.ones(peak.size, dtype=bool)
    parts, owners = [f], [pid]
    if cfg.face_fraction > 0:
        # From the foot back towards the peak and on up the face, while below face_fraction of the step.
        wc, w_ok = _walk(p, line, f, -down, k, reach)
        w_ok &= above(wc, pid) < (cfg.face_fraction * step)[:, None]
        run = np.cumprod(w_ok, axis=1).astype(bool)
        parts.append(wc[run])
        owners.append(np.broadcast_to(pid[:, None], run.shape)[run])
    # Road-level neighbours within foot_band_m of each foot.
    j = f[:, None] + np.arange(-FOOT_NEIGHBOURS, FOOT_NEIGHBOURS + 1)[None, :]   # (P, 2n+1) entries
    jc2 = np.clip(j, 0, m - 1)
    near = (j >= 0) & (j < m) & (line[jc2] == line[f][:, None]) & (above(jc2, pid) <= tol[:, None])
    near &= np.hypot(p[jc2, 0] - p[f, 0][:, None], p[jc2, 1] - p[f, 1][:, None]) <= cfg.foot_band_m
    parts.append(jc2[near])
    owners.append(np.broadcast_to(pid[:, None], near.shape)[near])
    return f, located, np.concatenate(parts), np.concatenate(owners)
