"""The road centreline: an arc-length parametrised polyline, and the fast world -> (s, d) map.

The ray caster asks "where along the road (s) and how far left of it (d) is this world point?"
for millions of points per scan. A KD-tree query each time would be too slow, so the map is
tabulated once per scene on a 0.5 m world grid and read back by bilinear interpolation: (s, d)
is smooth wherever the road's radius exceeds the distance from it (radius >= 30 m here), so the
interpolation error stays near a millimetre.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

STEP_M = 0.25   # centreline sample spacing
CELL_M = 0.5    # (s, d) lookup grid cell


@dataclass
class Centreline:
    s: np.ndarray        # (N,) metres, arc length of each sample, uniform STEP_M spacing from 0
    xy: np.ndarray       # (N, 2) metres, world frame
    heading: np.ndarray  # (N,) radians, CCW from world +x
    grid_origin: np.ndarray | None = None  # (2,) metres, world xy of grid cell (0, 0) centre
    grid_sd: np.ndarray | None = None      # (GY, GX, 2) float32 metres, (s, d) at each cell centre

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World xy (..., 2) and heading (...) radians at arc lengths `s` (clamped to the road)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        th = np.interp(s, self.s, self.heading)
        return np.stack([x, y], axis=-1), th

    def to_world(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(..., 2) world xy of the point `d` metres left of the centreline at arc length `s`."""
        xy, th = self.frame(s)
        d = np.asarray(d, dtype=np.float64)
        return xy + d[..., None] * np.stack([-np.sin(th), np.cos(th)], axis=-1)

    def build_grid(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """Tabulate (s, d) over the world box [lo, hi] (xy metres) for `lookup`."""
        nx = int(np.ceil((hi[0] - lo[0]) / CELL_M)) + 1
        ny = int(np.ceil((hi[1] - lo[1]) / CELL_M)) + 1
        gx, gy = np.meshgrid(lo[0] + CELL_M * np.arange(nx), lo[1] + CELL_M * np.arange(ny))
        pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)  # (GY*GX, 2) metres, world
        idx = nearest_vertex(pts, np.ascontiguousarray(self.xy, dtype=np.float64))   # (GY*GX,) int64
        rel = pts - self.xy[idx]
        th = self.heading[idx]
        s = self.s[idx] + rel[:, 0] * np.cos(th) + rel[:, 1] * np.sin(th)
        d = -rel[:, 0] * np.sin(th) + rel[:, 1] * np.cos(th)
        self.grid_origin = np.asarray(lo, dtype=np.float64)
        self.grid_sd = np.stack([s, d], axis=-1).reshape(ny, nx, 2).astype(np.float32)
        self._grid_s = np.ascontiguousarray(self.grid_sd[..., 0]).ravel()  # (GY*GX,) for fast take
        self._grid_d = np.ascontiguousarray(self.grid_sd[..., 1]).ravel()

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(s, d) metres (same shape as x) of world points, bilinear in the grid (clamped at its edge)."""
        gy_n, gx_n = self.grid_sd.shape[:2]
        dt = np.result_type(x, np.float32)
        fx = np.clip((x - dt.type(self.grid_origin[0])) * dt.type(1.0 / CELL_M), 0.0, gx_n - 1.001)
        fy = np.clip((y - dt.type(self.grid_origin[1])) * dt.type(1.0 / CELL_M), 0.0, gy_n - 1.001)
        ix = fx.astype(np.int32)
        iy = fy.astype(np.int32)
        ax = (fx - ix).astype(np.float32)
        ay = (fy - iy).astype(np.float32)
        k = iy * gx_n + ix
        out = []
        for ch in (self._grid_s, self._grid_d):
            top = ch.take(k) * (1 - ax) + ch.take(k + 1) * ax
            bot = ch.take(k + gx_n) * (1 - ax) + ch.take(k + gx_n + 1) * ax
            out.append(top + (bot - top) * ay)
        return out[0], out[1]


@njit(cache=True)
def nearest_vertex(pts: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(P,) int64 index of the vertex of xy (N, 2) nearest to each of pts (P, 2), metres.

    Exact (squared Euclidean distances, as scipy's cKDTree, which it replaced: the same indices on
    the grids of 8 scenarios x 3 seeds, and in tests/sim/test_road.py), and ~3x faster on these
    grids: most cells lie far from the road, where a KD-tree visits many near-equidistant
    vertices. Consecutive vertices lie at
    most `gap` apart, so a vertex k steps from one at distance d is at least d - k gap away: the
    search walks both ways from the previous point's answer (neighbouring cells share it) and skips
    the vertices that cannot be nearer.
    """
    n = xy.shape[0]
    gap = 0.0
    for i in range(1, n):
        gap = max(gap, np.hypot(xy[i, 0] - xy[i - 1, 0], xy[i, 1] - xy[i - 1, 1]))
    gap = gap * (1.0 + 1e-9) + 1e-12          # rounding: skip a vertex only when surely farther
    out = np.empty(pts.shape[0], dtype=np.int64)
    best = 0
    for q in range(pts.shape[0]):
        qx, qy = pts[q, 0], pts[q, 1]
        b2 = (qx - xy[best, 0]) ** 2 + (qy - xy[best, 1]) ** 2
        b = np.sqrt(b2)
        start = best
        for way in (1, -1):
            i = start + way
            while 0 <= i < n:
                d2 = (qx - xy[i, 0]) ** 2 + (qy - xy[i, 1]) ** 2
                if d2 < b2:
                    b2, best, b = d2, i, np.sqrt(d2)
                    i += way
                else:
                    i += way * (int((np.sqrt(d2) - b) / gap) + 1)
        out[q] = best
    return out


def build_centreline(pieces: list[tuple[float, float]], heading0: float = 0.0) -> Centreline:
    """A centreline from (length m, curvature 1/m) pieces, starting at the world origin.

    Curvature changes are blended over 10 m so curves start like real (clothoid-ish) roads.
    """
    lengths = np.array([p[0] for p in pieces], dtype=np.float64)
    n = int(np.round(lengths.sum() / STEP_M)) + 1
    s = STEP_M * np.arange(n)  # (N,) metres
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    kappa = np.array([p[1] for p in pieces], dtype=np.float64)[np.clip(np.searchsorted(edges, s, "right") - 1, 0, len(pieces) - 1)]
    blend = int(10.0 / STEP_M)
    kappa = np.convolve(np.pad(kappa, blend, mode="edge"), np.ones(blend) / blend, mode="same")[blend:-blend]
    heading = heading0 + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * STEP_M)])
    mid = 0.5 * (heading[1:] + heading[:-1])
    xy = np.zeros((n, 2))
    xy[1:, 0] = np.cumsum(STEP_M * np.cos(mid))
    xy[1:, 1] = np.cumsum(STEP_M * np.sin(mid))
    return Centreline(s, xy, heading)
