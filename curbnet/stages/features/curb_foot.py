"""Stage 4c: the curb's foot (bottom edge) at each height-step peak: the points the fits use.

A ring that meets a curb at a shallow angle runs down the face over a metre or more, so a
height-step peak sits anywhere on it; the truth line (and what a planner needs) is the bottom
edge. From each peak the foot is the first point towards the low side that is back within
foot_tol of the lowest height there; road-level points within foot_band_m of it join it, and so
does the face's lower part (below face_fraction of the step), which lies within a few cm of the
bottom edge in XY even on a sloped face. Distances are horizontal, not arc: a swept face has
collapsed to zero arc length (see ring_continuity.line_arc).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import FeatureConfig

FOOT_NEIGHBOURS = 8  # line entries either side of a foot searched for its road-level neighbours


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


def feet(p: np.ndarray, line: np.ndarray, peak: np.ndarray, after: np.ndarray,
         outer_high: np.ndarray | None, cfg: FeatureConfig) -> tuple[np.ndarray, np.ndarray]:
    """The feet (and lower faces) of the peaks along lines.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame, points ordered along lines; line (M,) line id
    peak : (P,) entries of the height-step peaks
    after : (P,) bool, the low (road) side lies after the peak along the line
    outer_high : optional (P,) bool, the high side lies farther from the ego (|y|) than the low one

    Returns
    -------
    foot, face : (M,) bool each
    """
    m = p.shape[0]
    z = p[:, 2]
    foot, face = np.zeros(m, dtype=bool), np.zeros(m, dtype=bool)
    if cfg.outward_rise and outer_high is not None:
        # The ego road's curbs rise away from it: a step down beyond a sidewalk (to lower
        # ground) or up onto a median's far side is no foot of the ego road's curb.
        peak, after = peak[outer_high], after[outer_high]
    if peak.size == 0:
        return foot, face
    k = np.arange(cfg.max_window_points)
    down = np.where(after, 1, -1)                                 # (P,) entry step towards the road
    reach = cfg.side_far * max(cfg.ramp_scales, default=1.0)      # m, the longest ramp searched
    jc, ok = _walk(p, line, peak, down, k, reach)                 # (P, K) towards the low side
    # The road level is the lowest point reached (a window mean would include part of a long ramp).
    level = np.where(ok, z[jc], np.inf).min(axis=1) + cfg.foot_tol   # (P,) m, highest foot z
    hit = ok & (z[jc] <= level[:, None])
    found = hit.any(axis=1)
    f = jc[found, np.argmax(hit[found], axis=1)]                  # (F,) foot entries
    level, down, pk = level[found], down[found], peak[found]
    if cfg.face_fraction > 0:
        bc, b_ok = _walk(p, line, pk, -down, k, reach)            # (F, K) towards the high side
        base = level - cfg.foot_tol                               # (F,) m, road level
        top = base + cfg.face_fraction * (np.where(b_ok, z[bc], -np.inf).max(axis=1) - base)   # (F,) m
        # From the foot back towards the peak and on up the face, while below `top`.
        wc, w_ok = _walk(p, line, f, -down, k, 2 * reach)
        w_ok &= z[wc] < top[:, None]
        face[wc[np.cumprod(w_ok, axis=1).astype(bool)]] = True
    # Road-level neighbours within foot_band_m of each foot.
    j = f[:, None] + np.arange(-FOOT_NEIGHBOURS, FOOT_NEIGHBOURS + 1)[None, :]   # (F, 2n+1) entries
    jc2 = np.clip(j, 0, m - 1)
    near = (j >= 0) & (j < m) & (line[jc2] == line[f][:, None]) & (z[jc2] <= level[:, None])
    near &= np.hypot(p[jc2, 0] - p[f, 0][:, None], p[jc2, 1] - p[f, 1][:, None]) <= cfg.foot_band_m
    foot[jc2[near]] = True
    foot[f] = True
    return foot, face
