"""The curb memory: the curb points of the last few frames, kept in the current frame's coordinates,
mark the on-road cells of this frame that lie on them.

One frame's height-step test finds a real curb only where a ring crosses it cleanly: a parked car's
bumper, a ring that grazes the curb or one whose side window falls short hides it in the next frame
though the curb is still there, a few centimetres from where the last frames found it. So this
frame's `curb` also holds the on-road cells within `memory_m` (XY) and `memory_dz` (height; an
ellipsoid, as `curb_foot.spread_cells`) of the curb points the detector itself found in the last
`memory_frames` frames (moved by the ego motion, as the candidate queue is). Only a frame's own
finds are remembered, never the cells the memory marked, so a false find lives at most
`memory_frames` frames; the fits and the queue do not see the memory (their inputs, the fits and
the tracks are as without it).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .features.kernels import within_ball
from .queue import CandidateQueue

GRID_MIN_M = 0.15             # m, the search grid's squares are at least this wide (and radius_m)...
GRID_MAX_SQUARES = 1_000_000  # ...and at most this many (wider squares over a wide extent)
REACH_SLACK = 1e-9            # 1 and m, the searched disc's widening against rounding (_any_near)


def near_points(xyz: np.ndarray, cells: np.ndarray, points: np.ndarray, radius_m: float, dz_m: float) -> np.ndarray:
    """(H, W) bool, the cells within radius_m (XY) and dz_m (height) of some point: inside the
    ellipsoid around it with those half-axes (dx^2 + dy^2 + (dz radius_m / dz_m)^2 <= radius_m^2,
    as curb_foot.spread_cells).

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
    # The points binned on an XY grid of squares at least radius_m wide: a point within reach of a
    # cell lies in one of the (at most 2 x 2) squares the cell's disc touches. Squares no finer than GRID_MIN_M, and no
    # more than GRID_MAX_SQUARES of them (bounded memory however wide the points spread).
    # Column by column: NumPy reduces an (N, 2) view along axis 0 two values at a time, 40x slower
    # (KITTI frame, 18k points: 1.8 ms against 0.04 ms; the same values).
    x, y = points[:, 0], points[:, 1]                              # (P,) m each
    lo = np.array([x.min(), y.min()])                              # (2,) m
    extent = np.array([x.max(), y.max()]) - lo                     # (2,) m
    g = max(radius_m, GRID_MIN_M, float(np.sqrt(np.prod(extent + 1.0) / GRID_MAX_SQUARES)))
    nx, ny = (np.floor(extent / g).astype(np.int64) + 1).tolist()
    # Height scaled so one ball holds both limits: within radius_m in XY and dz_m in height.
    kz = radius_m / dz_m
    _near_kernel(np.ascontiguousarray(xyz.reshape(-1, 3)), np.ascontiguousarray(cells.reshape(-1)),
                 np.ascontiguousarray(points, dtype=np.float64), float(lo[0]), float(lo[1]), float(g), int(nx), int(ny),
                 float(radius_m), float(kz), out.reshape(-1))
    return out


@njit(cache=True, nogil=True)
def _near_kernel(xyz, cells, pts, lox, loy, g, nx, ny, radius, kz, out):
    """out[i] = cells[i] and some point of pts (P, 3) within radius of xyz[i] (z scaled by kz): the
    points counting-sorted into the (nx, ny) squares of side g from (lox, loy), the squares each
    cell's disc touches searched (kernels.within_ball: a KD-tree's arithmetic)."""
    n_p = pts.shape[0]
    start = np.zeros(nx * ny + 1, dtype=np.int64)          # (nx ny + 1,) each square's first point
    square = np.empty(n_p, dtype=np.int64)
    for p in range(n_p):
        ix = min(int(math.floor((pts[p, 0] - lox) / g)), nx - 1)
        iy = min(int(math.floor((pts[p, 1] - loy) / g)), ny - 1)
        square[p] = ix * ny + iy
        start[square[p] + 1] += 1
    for k in range(nx * ny):
        start[k + 1] += start[k]
    fill = start[:-1].copy()
    sx, sy, sz = np.empty(n_p), np.empty(n_p), np.empty(n_p)   # (P,) each, by square, z scaled
    for p in range(n_p):
        j = fill[square[p]]
        fill[square[p]] += 1
        sx[j], sy[j], sz[j] = pts[p, 0], pts[p, 1], pts[p, 2] * kz
    for i in range(cells.shape[0]):
        if cells[i]:
            out[i] = _any_near(np.float64(xyz[i, 0]), np.float64(xyz[i, 1]), np.float64(xyz[i, 2]) * kz,
                               sx, sy, sz, start, lox, loy, g, nx, ny, radius)


@njit(inline="always")
def _any_near(x, y, z, sx, sy, sz, start, lox, loy, g, nx, ny, radius):
    """Some point in the squares that the disc of radius around (x, y) touches lies within radius of
    (x, y, z). The disc is widened by REACH_SLACK, so that a point within radius lies in those squares
    however x - radius rounds. As g >= radius it touches at most 2 x 2 squares: on the KITTI frame
    (75k cells, 18k points of 5 frames) 3.1-3.5 ms against 4.1-4.5 ms for the 3 x 3 around the
    cell's own square (a grid of radius-wide squares took 4.0 ms: more squares to walk)."""
    reach = radius * (1.0 + REACH_SLACK) + REACH_SLACK
    ax0, ax1 = max(int(math.floor((x - reach - lox) / g)), 0), min(int(math.floor((x + reach - lox) / g)), nx - 1)
    ay0, ay1 = max(int(math.floor((y - reach - loy) / g)), 0), min(int(math.floor((y + reach - loy) / g)), ny - 1)
    for ax in range(ax0, ax1 + 1):
        for ay in range(ay0, ay1 + 1):
            c = ax * ny + ay
            for j in range(start[c], start[c + 1]):
                if within_ball(x - sx[j], y - sy[j], z - sz[j], radius):
                    return True
    return False


class CurbMemory(CandidateQueue):
    """The curb points (M_i, 3) metres of the last `frames` frames, in the latest sensor frame: a
    `CandidateQueue` without weights and without the standstill hold (its clear and move as they are)."""

    def __init__(self, frames: int):
        super().__init__(frames)

    def points(self) -> np.ndarray:
        """(sum M_i, 3) float64 m, every remembered point."""
        return super().points()[0] if len(self) else np.zeros((0, 3))

    def add(self, xyz: np.ndarray) -> None:
        """Remember this frame's own curb points (M, 3) m; the oldest frame beyond `frames` falls out."""
        xyz = np.asarray(xyz, dtype=np.float64)
        super().add(xyz, np.zeros(0))    # no weights: the memory marks cells, it feeds no fit
