"""Compiled loops of `curbnet.organize` (numba), imported on first use: importing curbnet does not
import numba. tests/io/test_organize_kernels.py cross-checks each against a plain NumPy version."""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def nearest_in_cells(cell: np.ndarray, rng: np.ndarray, ok: np.ndarray, n_cells: int):
    """Per cell, the nearest of its points (ties: the first in input order) and how many fell in it.

    cell : (N,) int64 flat cell of each point, 0..n_cells-1 where ok; rng : (N,) metres;
    ok : (N,) bool, the points to place. Returns win (n_cells,) int64 point index (meaningful
    where count > 0) and count (n_cells,) int64 points per cell. One pass, O(N + n_cells).
    """
    win = np.zeros(n_cells, np.int64)
    count = np.zeros(n_cells, np.int64)
    for i in range(cell.shape[0]):
        if ok[i]:
            c = cell[i]
            if count[c] == 0 or rng[i] < rng[win[c]]:   # strictly nearer: an equal range keeps the first
                win[c] = i
            count[c] += 1
    return win, count


@njit(cache=True)
def unwrap_rows(u: np.ndarray, row: np.ndarray, width: int):
    """Fractional columns made continuous along each row, and each point's index within its row.

    u : (M,) fractional columns 0..width, sorted by row, in sweep order within a row; row : (M,)
    int64. Where consecutive points of a row jump by more than half a turn the sweep crossed
    column 0 / width: that and every later point of the row moves by -+width. Returns (M,)
    float64 unwrapped columns (each row starting where it was) and (M,) int64 index within the row.
    """
    m = u.shape[0]
    out = np.empty(m, np.float64)
    within = np.empty(m, np.int64)
    cum = 0.0           # the wraps so far, columns
    cum_start = 0.0     # ... at the first point of the current row
    first = 0           # index of the first point of the current row
    half = width / 2
    for k in range(m):
        if k > 0:
            if row[k] == row[k - 1]:
                d = u[k] - u[k - 1]
                if d > half:
                    cum += -float(width)
                elif d < -half:
                    cum += float(width)
            else:
                cum_start = cum
                first = k
        out[k] = u[k] + cum - cum_start
        within[k] = k - first
    return out, within


@njit(cache=True)
def gather_winners(win: np.ndarray, count: np.ndarray, xyz: np.ndarray, intensity: np.ndarray):
    """(n_cells, 3) float32 xyz and (n_cells,) float32 intensity of each cell's winner (0 where empty).

    win, count : (n_cells,) from nearest_in_cells; xyz : (N, 3); intensity : (N,).
    """
    n = win.shape[0]
    img = np.zeros((n, 3), np.float32)
    inten = np.zeros(n, np.float32)
    for c in range(n):
        if count[c] > 0:
            w = win[c]
            img[c, 0] = xyz[w, 0]
            img[c, 1] = xyz[w, 1]
            img[c, 2] = xyz[w, 2]
            inten[c] = intensity[w]
    return img, inten


@njit(cache=True)
def columns_from_fit(fit: np.ndarray, u: np.ndarray, within: np.ndarray, spin: float, width: int, max_shift: float):
    """(M,) int64 column of each point from the isotonic fit (curbnet.io.points.sweep_columns).

    fit : (M,) fitted c_i - i, in columns x spin; u : (M,) fractional columns (unwrapped);
    within : (M,) int64 index within the row. A point moved more than max_shift columns from its
    own bin keeps the bin; columns wrap into 0..width-1.
    """
    m = fit.shape[0]
    col = np.empty(m, np.int64)
    for k in range(m):
        c = spin * (np.rint(fit[k]) + within[k])      # strictly monotone along each row
        if not np.abs(c - (u[k] - 0.5)) <= max_shift:
            c = np.floor(u[k])
        col[k] = np.int64(c) % width                  # c is integral: the floor modulo of np.mod
    return col


@njit(cache=True, nogil=True)
def cells_to_points(flat: np.ndarray, cell: np.ndarray, has_cell: np.ndarray, fill: np.ndarray, out: np.ndarray) -> None:
    """out[i] = flat[cell[i]] where has_cell[i], else fill (a 0-d array of out's dtype): Scan.to_points
    of a per-cell (H, W) array, as out[has_cell] = flat[cell[has_cell]] after np.full.

    flat (H*W,); cell (N,) int64 flat cells; has_cell (N,) bool; out (N,)."""
    f = fill[()]
    for i in range(cell.shape[0]):
        out[i] = flat[cell[i]] if has_cell[i] else f
