"""Unorganized points -> one organized scan: a row per ring, a column per point along the ring.

Rows. With a ring (laser) index per point (given, or recovered from KITTI's scan order by
`recover_rings`), the rings become rows, highest mean elevation first. Without one, each point
takes the row of the nearest elevation in the sensor profile's table.

Columns, by order within the ring. Binning a point's azimuth into fixed columns loses points
wherever the sensor fires faster than the columns are wide: KITTI's HDL-64E gives a point every
~0.18 deg with a half step (~0.09 deg) every ~6.6 points, so plain binning into 0.176 deg columns
left only 80-84 % of points a cell of their own. Here the points of a ring, in sweep order, get
strictly increasing columns as close as possible to their azimuth bins: with c_i the column of
the i-th point and v_i its fractional azimuth bin, c_i - i must not decrease, so the least-squares
fit of c_i - i to v_i - i is an isotonic regression (scipy), rounded. A dense stretch pushes its
points a column or two aside into the gaps next to it; a point that would move more than
`max_shift` columns keeps its own bin instead (and may share it), so columns stay true to azimuth.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..sensors import azimuth_to_column

if TYPE_CHECKING:
    from ..organize import Organized

MAX_SHIFT_COLS = 5      # columns a point may be moved from its own azimuth bin (0.8 deg at 2240)


def recover_rings(xyz: np.ndarray) -> np.ndarray:
    """(N,) int64 ring index of each point in scan order: +1 wherever the azimuth wraps past forward.

    The spin direction is read from the data (the sign of the typical azimuth step), so a crossing
    of forward (x > 0) in that direction starts a ring, and the +-180 deg jump behind does not.
    """
    azimuth = np.degrees(np.arctan2(xyz[:, 1], xyz[:, 0]))  # (N,) CCW from forward
    step = np.diff(azimuth)
    small = step[np.abs(step) < 5.0]
    spin = np.sign(np.median(small)) if small.size else -1.0  # -1: clockwise
    ahead = (xyz[1:, 0] > 0) & (xyz[:-1, 0] > 0)
    if spin < 0:
        cross = (azimuth[:-1] >= 0) & (azimuth[1:] < 0)
    else:
        cross = (azimuth[:-1] < 0) & (azimuth[1:] >= 0)
    wrap = np.zeros(xyz.shape[0], dtype=bool)
    wrap[1:] = cross & ahead
    return np.cumsum(wrap)


def rows_from_rings(ring: np.ndarray, elevation_deg: np.ndarray, ok: np.ndarray, beams: int) -> np.ndarray:
    """(N,) int64 row of each point: its ring's rank by mean elevation, highest first.

    ring : (N,) int ring index (0..; rings beyond `beams` - 1 are clipped into the last one);
    elevation_deg : (N,) degrees; ok : (N,) bool, points that count.
    """
    ring = np.minimum(ring, beams - 1)
    sums = np.bincount(ring[ok], elevation_deg[ok], minlength=beams)
    cnt = np.bincount(ring[ok], minlength=beams)
    mean = np.where(cnt > 0, sums / np.maximum(cnt, 1), -np.inf)           # (beams,) deg; empty rings last
    order = np.argsort(-mean, kind="stable")
    row_of_ring = np.empty(beams, dtype=np.int64)
    row_of_ring[order] = np.arange(beams)
    return row_of_ring[ring]


def sweep_columns(azimuth_deg: np.ndarray, row: np.ndarray, ok: np.ndarray, width: int,
                  scan_order: bool = True, max_shift: int = MAX_SHIFT_COLS) -> np.ndarray:
    """(N,) int64 column of each point, by order within its row (module docstring).

    azimuth_deg : (N,) degrees CCW from forward; row : (N,) int64; ok : (N,) bool, points to place
    width : columns; scan_order : the points of a row come in sweep order (KITTI); else they are
        ordered by azimuth here (a point cloud in no particular order)
    """
    col = np.zeros(row.shape[0], dtype=np.int64)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return col
    from ..organize_kernels import columns_from_fit, unwrap_rows
    u = np.mod(180.0 - azimuth_deg[idx].astype(np.float64), 360.0) * (width / 360.0)   # (M,) fractional column
    r = row[idx]
    order = np.argsort(r, kind="stable") if scan_order else np.lexsort((u, r))   # by row, then sweep order / azimuth
    idx, u, r = idx[order], u[order], r[order]
    same = r[1:] == r[:-1]                                                  # (M-1,) next point on the same row
    if scan_order:  # continuous along the sweep: undo the wrap at column 0 / W
        u, i = unwrap_rows(u, r, width)                                     # (M,) columns, (M,) index within the row
        steps = np.diff(u)[same]
        spin = -1.0 if steps.size and np.median(steps) < 0 else 1.0         # columns fall as KITTI turns
    else:
        start = np.flatnonzero(np.r_[True, ~same])                          # (R,) first entry of each row
        i = np.arange(u.size) - np.repeat(start, np.diff(np.r_[start, u.size]))   # (M,) index within the row
        spin = 1.0
    v = spin * (u - 0.5)                        # (M,) increasing along each row; integers at cell centres
    big = 4.0 * (width + u.size)                # rows far apart: the fit never pools across them
    from scipy.optimize import isotonic_regression   # here: scipy.optimize costs ~1 s to import (KITTI / plain clouds only)
    fit = isotonic_regression(v - i + r * big).x - r * big
    col[idx] = columns_from_fit(fit, u, i, spin, width, float(max_shift))   # rounded, or the own bin if moved too far
    return col


def place_points(*args):
    """curbnet.organize.place_points, imported on first use: curbnet.organize imports scipy.spatial
    (~0.5 s), and telling a KITTI folder apart (io.sequence_kind, before a pool's fork server starts)
    imports this module."""
    from ..organize import place_points as place
    return place(*args)


def organize_points(xyz: np.ndarray, intensity: np.ndarray, row: np.ndarray, col: np.ndarray, ok: np.ndarray,
                    shape: tuple[int, int], pose: np.ndarray | None = None) -> Organized:
    """Place points into (H, W) cells, the nearest return winning a shared cell (`organize.place_points`).

    xyz : (N, 3) metres, sensor frame; intensity : (N,) canonical 0..1; row, col : (N,) int64;
    ok : (N,) bool, points to place (finite); pose : (4, 4) sensor -> world (identity if None).
    """
    cell = row * shape[1] + col                                             # (N,) flat index
    return place_points(xyz, np.asarray(intensity, np.float32), cell, ok.copy(), shape,
                        np.eye(4) if pose is None else np.asarray(pose, np.float64))


def unique_share(scan) -> float:
    """Share of a scan's placed input points alone in their cell (1.0 for organized input)."""
    if scan.point_cell is None:
        return 1.0
    cells = scan.point_cell[scan.point_has_cell]
    _, inv, counts = np.unique(cells, return_inverse=True, return_counts=True)
    return float((counts[inv] == 1).sum() / max(cells.size, 1))


__all__ = ["MAX_SHIFT_COLS", "azimuth_to_column", "organize_points", "recover_rings", "rows_from_rings",
           "sweep_columns", "unique_share"]
