"""Stage 6b: curbs that are not the ego road's left or right, as polylines (cross streets, medians, corners).

The two quadratics y = f(x) hold the ego road's curbs; a cross street's curb runs across x, a
corner turns through 90 degrees and a median's far edge lies beyond the ego road's left curb.
Every crossing of this frame that agreed on a line (features.agreement) and lies off both side
fits is linked to the others within link_m; each linked group of at least min_crossings that
spans at least min_length is one segment. Its points are chained from one end (nearest
neighbour first, so an L-shaped corner stays one polyline) and averaged in runs of step_m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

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
    nearest not yet visited (O(n^2), compiled: `_chain_numpy` is its reference)."""
    return _chain_walk(np.ascontiguousarray(pts, dtype=np.float64),
                       int(np.argmax(np.linalg.norm(pts - pts.mean(0), axis=1))))


def _chain_numpy(pts: np.ndarray) -> np.ndarray:
    """`_chain` in NumPy (the reference the tests compare it with)."""
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2)         # (n, n) m
    order = [int(np.argmax(np.linalg.norm(pts - pts.mean(0), axis=1)))]
    seen = np.zeros(len(pts), dtype=bool)
    seen[order[0]] = True
    for _ in range(len(pts) - 1):
        row = np.where(seen, np.inf, d[order[-1]])
        order.append(int(np.argmin(row)))
        seen[order[-1]] = True
    return np.array(order)


@njit(cache=True)
def _chain_walk(pts: np.ndarray, start: int) -> np.ndarray:
    """The nearest-neighbour walk of `_chain` from point start: the same distances as np.linalg.norm
    (sqrt(dx^2 + dy^2)) and the first of equal ones, as np.argmin."""
    n = pts.shape[0]
    order = np.empty(n, np.int64)
    seen = np.zeros(n, np.bool_)
    order[0] = start
    seen[start] = True
    for k in range(1, n):
        last = order[k - 1]
        best, arg = np.inf, -1
        for j in range(n):
            if seen[j]:
                continue
            dx = pts[last, 0] - pts[j, 0]
            dy = pts[last, 1] - pts[j, 1]
            d = math.sqrt(dx * dx + dy * dy)
            if d < best or arg < 0:
                best, arg = d, j
        order[k] = arg
        seen[arg] = True
    return order


@njit(cache=True)
def _components(pairs: np.ndarray, p: int) -> tuple[int, np.ndarray]:
    """Connected components of p nodes linked by pairs (E, 2), numbered as scipy's
    connected_components numbers an undirected graph's: in the order of each one's lowest node."""
    parent = np.arange(p)
    for e in range(pairs.shape[0]):
        a, b = pairs[e, 0], pairs[e, 1]
        while parent[a] != a:                                   # roots, halving the paths
            parent[a] = parent[parent[a]]
            a = parent[a]
        while parent[b] != b:
            parent[b] = parent[parent[b]]
            b = parent[b]
        if a != b:
            parent[max(a, b)] = min(a, b)
    label = np.full(p, -1, np.int64)
    comp = np.empty(p, np.int64)
    n = 0
    for i in range(p):
        r = i
        while parent[r] != r:
            r = parent[r]
        if label[r] < 0:
            label[r] = n
            n += 1
        comp[i] = label[r]
    return n, comp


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
    from scipy.spatial import cKDTree
    p = xy.shape[0]
    pairs = cKDTree(xy).query_pairs(cfg.link_m, output_type="ndarray")     # (E, 2)
    n, comp = _components(np.ascontiguousarray(pairs, dtype=np.int64), p)   # (P,) component of each crossing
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
