"""The curb memory: the curb points of the last few frames, kept in the current frame's coordinates,
mark the on-road cells of this frame that lie on them.

One frame's height-step test finds a real curb only where a ring crosses it cleanly: a parked car's
bumper, a ring that grazes the curb or one whose side window falls short hides it in the next frame
though the curb is still there, a few centimetres from where the last frames found it. So this
frame's `curb` also holds the on-road cells within `memory_m` (XY) and `memory_dz` (height) of the
curb points the detector itself found in the last `memory_frames` frames (moved by the ego motion,
as the candidate queue is). Only a frame's own finds are remembered, never the cells the memory
marked, so a false find lives at most `memory_frames` frames; the fits and the queue do not see the
memory (their inputs, the fits and the tracks are as without it).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .registration import transform_points

GRID_M = 1.0   # m, the coarse XY grid that bounds the exact search (its squares are at least radius_m)


def near_points(xyz: np.ndarray, cells: np.ndarray, points: np.ndarray, radius_m: float, dz_m: float) -> np.ndarray:
    """(H, W) bool, the cells within radius_m (XY) and dz_m (height) of some point.

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    cells : (H, W) bool, the cells that may be marked (on-road)
    points : (P, 3) float64 metres, same frame
    radius_m, dz_m : m, the XY and height limits (> 0)

    Returns
    -------
    (H, W) bool, a subset of `cells`
    """
    out = np.zeros(cells.shape, dtype=bool)
    if points.shape[0] == 0 or not cells.any():
        return out
    # A coarse occupancy grid over the points' extent (each point and its 8 neighbouring squares)
    # leaves only the cells near some point for the exact test.
    g = max(GRID_M, radius_m)                                      # m, a square: a point's ball lies in its 3 x 3
    lo = points[:, :2].min(axis=0) - g                             # (2,) m
    ij = np.floor((points[:, :2] - lo) / g).astype(np.int64)       # (P, 2) squares, >= 1
    occupied = np.zeros(ij.max(axis=0) + 2, dtype=bool)            # (gx, gy)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            occupied[ij[:, 0] + di, ij[:, 1] + dj] = True
    # Height scaled so one ball holds both limits: within radius_m in XY and dz_m in height.
    kz = radius_m / dz_m
    order = np.argsort(points[:, 0], kind="mergesort")
    sorted_pts = np.ascontiguousarray(points[order] * [1.0, 1.0, kz])   # (P, 3), by x
    _near_kernel(np.ascontiguousarray(xyz.reshape(-1, 3)), np.ascontiguousarray(cells.reshape(-1)), sorted_pts,
                 occupied, float(lo[0]), float(lo[1]), float(g), float(radius_m), float(kz), out.reshape(-1))
    return out


@njit(cache=True)
def _near_kernel(xyz, cells, pts, occupied, lox, loy, g, radius, kz, out):
    """out[i] = cells[i] and some pts (sorted by x; z scaled by kz) within radius of xyz[i] (z scaled):
    one pass over the cells, the occupancy grid first, then the points within radius in x
    (d^2 = (0 + dx^2) + dy^2 + dz^2, then sqrt: a KD-tree's arithmetic)."""
    n_p = pts.shape[0]
    gx, gy = occupied.shape
    reach = radius * (1.0 + 1e-6) + 1e-12                      # m, a generous cut: |dx| <= d
    for i in range(cells.shape[0]):
        if not cells[i]:
            continue
        x, y = np.float64(xyz[i, 0]), np.float64(xyz[i, 1])
        ix, iy = int(math.floor((x - lox) / g)), int(math.floor((y - loy) / g))
        if ix < 0 or iy < 0 or ix >= gx or iy >= gy or not occupied[ix, iy]:
            continue
        z = np.float64(xyz[i, 2]) * kz
        j = np.searchsorted(pts[:, 0], x - reach)
        while j < n_p and pts[j, 0] <= x + reach:
            dx, dy, dz = x - pts[j, 0], y - pts[j, 1], z - pts[j, 2]
            d2 = 0.0
            d2 += dx * dx
            d2 += dy * dy
            d2 += dz * dz
            if math.sqrt(d2) <= radius:
                out[i] = True
                break
            j += 1


class CurbMemory:
    """The curb points (M_i, 3) metres of the last `frames` frames, in the latest sensor frame."""

    def __init__(self, frames: int):
        self.frames = frames
        self._items: list[np.ndarray] = []     # oldest first, (M_i, 3) float64 m

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        self._items.clear()

    def move(self, back: np.ndarray) -> None:
        """Carry the remembered points into the new frame: `back` (4, 4) previous -> current frame."""
        self._items = [transform_points(back, p) for p in self._items]

    def points(self) -> np.ndarray:
        """(sum M_i, 3) float64 m, every remembered point."""
        return np.concatenate(self._items) if self._items else np.zeros((0, 3))

    def add(self, xyz: np.ndarray) -> None:
        """Remember this frame's own curb points (M, 3) m; the oldest frame beyond `frames` falls out."""
        if self.frames <= 0:
            return
        self._items.append(np.asarray(xyz, dtype=np.float64))
        del self._items[:-self.frames]
