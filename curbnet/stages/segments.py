"""Stage 6b: curbs that are not the ego road's left or right, as polylines (cross streets, medians, corners).

The two quadratics y = f(x) hold the ego road's curbs; a cross street's curb runs across x, a
corner turns through 90 degrees and a median's far edge lies beyond the ego road's left curb.
Every crossing of this frame that agreed on a line (features.agreement) and lies off both side
fits is linked to the others within link_m; each linked group of at least min_crossings that
spans at least min_length is one segment. Its points are chained from one end (nearest
neighbour first, so an L-shaped corner stays one polyline) and averaged in runs of step_m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import require


@dataclass
class SegmentConfig:
    enabled: bool = True
    link_m: float = 2.5          # m, crossings this close (XY) belong to one segment
    min_crossings: int = 4       # crossings, fewer: no segment
    min_length: float = 2.0      # m, a shorter segment (end to end along the chain) is dropped
    step_m: float = 1.0          # m, the chained points are averaged into vertices this far apart
    off_fit_m: float = 0.3       # m, crossings within this of a side fit (inside its support) are that fit's

    def check(self) -> None:
        require(self.link_m > 0 and self.min_crossings >= 2 and self.step_m > 0 and self.off_fit_m >= 0,
                "segments", "link_m > 0 m, min_crossings >= 2, step_m > 0 m, off_fit_m >= 0 m")


def on_fit(xy: np.ndarray, coef: np.ndarray, support: np.ndarray, tol: float) -> np.ndarray:
    """(P,) bool: points within tol (in y) of y = a x^2 + b x + c inside its support x range (2,).

    xy : (P, 2) m, sensor frame; a NaN fit or support claims no point.
    """
    if not (np.isfinite(coef).all() and np.isfinite(support).all()):
        return np.zeros(xy.shape[0], dtype=bool)
    inside = (xy[:, 0] >= support[0] - tol) & (xy[:, 0] <= support[1] + tol)
    return inside & (np.abs(xy[:, 1] - np.polyval(coef, xy[:, 0])) <= tol)


def _chain(pts: np.ndarray) -> np.ndarray:
    """(n,) an order of the (n, 2) points: from the one farthest from their centre, always to the
    nearest not yet visited (a few dozen points: the O(n^2) walk is cheap)."""
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)         # (n, n) m
    order = [int(np.argmax(np.linalg.norm(pts - pts.mean(0), axis=1)))]
    seen = np.zeros(len(pts), dtype=bool)
    seen[order[0]] = True
    for _ in range(len(pts) - 1):
        row = np.where(seen, np.inf, d[order[-1]])
        order.append(int(np.argmin(row)))
        seen[order[-1]] = True
    return np.array(order)


def curb_segments(xy: np.ndarray, cfg: SegmentConfig) -> list[np.ndarray]:
    """Polylines through linked groups of crossings.

    Parameters
    ----------
    xy : (P, 2) float64 metres, sensor frame, the crossings' feet not claimed by a side fit

    Returns
    -------
    list of (K, 2) float64 metres, sensor frame, vertices in order along each curb (K >= 2)
    """
    if not cfg.enabled or xy.shape[0] < cfg.min_crossings:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree
    p = xy.shape[0]
    pairs = cKDTree(xy).query_pairs(cfg.link_m, output_type="ndarray")     # (E, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(p, p))
    n, comp = connected_components(graph, directed=False)
    out = []
    for k in np.flatnonzero(np.bincount(comp, minlength=n) >= cfg.min_crossings):
        pts = xy[comp == k]
        pts = pts[_chain(pts)]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])   # (n,) m
        if arc[-1] < cfg.min_length:
            continue
        run = np.minimum((arc / cfg.step_m).astype(np.int64), int(arc[-1] / cfg.step_m))   # (n,) vertex of each point
        cnt = np.bincount(run)
        keep = cnt > 0
        verts = np.stack([np.bincount(run, pts[:, j])[keep] / cnt[keep] for j in range(2)], axis=1)
        if len(verts) < 2:                      # all in one run: its two ends
            verts = pts[[0, -1]]
        out.append(verts)
    return out
