"""Compiled inner loop of the per-column ground walk (curbnet.stages.ground, numba).

`walk_columns` is `ground._walk_numpy` cell by cell: the same float32 arithmetic in the same order
(no fastmath, so no fused multiply-adds or reassociation), hence bit-identical masks and heights;
tests/stages/test_ground_kernels.py cross-checks the two on simulated and PandaSet scans. The
NumPy version runs ~30 whole-row passes per row; this runs one branch-free pass over the cells
(selects, not jumps: measured faster than a column-at-a-time walk with the state in registers),
then resolves bursts and faces' feet in two more row-major passes.
The rules themselves (flat, step, burst, under) are documented in curbnet.stages.ground.
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")   # numpy: x / 0 is inf, not an exception
def walk_columns(z, r, usable, init_tol, init_slope, init_max, grade0, tol, spread, cap, steep, noise, back, obstacle,
                 min_dr, max_grade, reach, road_step, foot_m, foot_lift, ground, weak, road, height):
    """The walk of every column, nearest row first, then bursts and feet; fills the outputs.

    Parameters
    ----------
    z, r : (n + 1, W) float32 m, height (sensor frame) and horizontal range in *walk order*: row s
        is the scan's row n - 1 - s (nearest beam first, as `prepare_rows` writes them); row n is
        the virtual cell under the sensor (z = -sensor height, r = 0)
    usable : (n, W) bool, a return at or beyond min_range, walk order
    init_tol, init_slope, init_max : float32, the tolerance of a column's first ground cell against
        the virtual cell: min(init_tol + init_slope * r, init_max), m
    grade0 : (W,) float32 1, the road plane's grade along each column's azimuth
    tol .. foot_lift : float32 scalars, GroundConfig's flat_tol, slope_tol, max_dev, flat_max_grade,
        1 cm, -back_tol, obstacle_height, grade_min_dr, max_slope, burst_m, road_step, foot_m, foot_lift
    ground, weak, road : (n, W) bool outputs; height : (n, W) float32 m output (above the run's base);
        all in the scan's row order (row i is walk row n - 1 - i)
    """
    n, w = usable.shape
    z_prev = np.empty(w, np.float32)           # (W,) m, the last accepted cell
    r_prev = np.zeros(w, np.float32)
    grade = grade0.copy()                      # (W,) 1, dz / dr of the ground so far
    z_base = np.empty(w, np.float32)           # (W,) m, the last flat cell (the run's base)
    r_base = np.zeros(w, np.float32)
    b_row = np.full(w, n, np.int32)            # (W,) walk row of the base (n: virtual)
    first = np.ones(w, np.bool_)               # (W,) nothing accepted yet
    on_road = np.ones(w, np.bool_)             # (W,) no step up taken yet
    # per cell, walk order; the outputs are written in scan order by the last pass
    take_w = np.empty((n, w), np.bool_)        # (n, W) ground before bursts and feet
    step_w = np.empty((n, w), np.bool_)        # (n, W) weak (a step) before bursts and feet
    road_w = np.empty((n, w), np.bool_)        # (n, W) flat and still on the ego's road
    over = np.empty((n, w), np.bool_)          # (n, W) rose more than obstacle_height above the base, near
    base_row = np.empty((n, w), np.int32)      # (n, W) walk row of the base of each cell's run
    zero = np.float32(0)
    for j in range(w):
        z_prev[j] = z[n, j]
        z_base[j] = z[n, j]
    for s in range(n):
        # Branch-free over the row, the column state read once into locals and written back
        # unconditionally: LLVM then vectorizes across columns (8 lanes), which it does only if
        # every row this loop reads and writes ascends (a descending row index, as the scan's own
        # order would need, leaves it scalar) -- hence the walk-order inputs and scratch rows.
        for j in range(w):
            br = b_row[j]
            base_row[s, j] = br
            gr = grade[j]
            if s > 0:                          # the NumPy walk clips after every row, whatever the cell
                gr = max(min(gr, max_grade), -max_grade)
            zp = z_prev[j]
            rp = r_prev[j]
            zbs = z_base[j]
            rbs = r_base[j]
            fst = first[j]
            orr = on_road[j]
            zi = z[s, j]
            ri = r[s, j]
            d = ri - rp
            u = usable[s, j] & (d >= back)     # a return, not behind the last accepted cell
            dr = max(d, zero)
            dz = zi - zp
            rise_s = dz - gr * dr              # m, signed: above the ground's line
            slack = min(min(dr * spread + tol, cap), dr * steep + noise)
            slack = min(init_tol + init_slope * ri, init_max) if fst else slack
            db = max(ri - rbs, zero)
            zb = zi - zbs                      # m above the run's base
            flat = u & ((abs(rise_s) <= slack) | (abs(zb - gr * db) <= min(db * spread + tol, cap)))
            low = zb <= obstacle
            free = u & (not flat)
            step = free & low
            over[s, j] = free & (not low) & (dr <= reach)
            take = flat | step
            take_w[s, j] = take
            step_w[s, j] = step
            road_w[s, j] = flat & orr
            on_road[j] = orr & (not (take & (rise_s > road_step)))
            q = dz / dr
            gr = max(min(q, max_grade), -max_grade) if flat & (dr >= min_dr) & (not fst) else gr
            grade[j] = gr
            z_prev[j] = zi if take else zp
            r_prev[j] = ri if take else rp
            first[j] = fst & (not take)
            z_base[j] = zi if flat else zbs
            r_base[j] = ri if flat else rbs
            b_row[j] = s if flat else br
    # a run that burst was an obstacle's foot: its weak cells are not ground; a vertical face's
    # base is weak ground if near the ground before it, else not ground (row-major passes: the
    # arrays are larger than the cache, a column at a time would miss on every row)
    burst = np.zeros((n + 1, w), np.bool_)     # (n + 1, W) base cells whose run burst, walk order
    under = np.zeros((n + 1, w), np.bool_)     # (n + 1, W) base cells a face rises from, walk order
    for s in range(n):
        for j in range(w):
            if over[s, j]:
                b = base_row[s, j]
                burst[b, j] = True
                if r[s, j] - r[b, j] <= foot_m:
                    under[b, j] = True
    for s in range(n):
        i = n - 1 - s                          # the scan's row
        for j in range(w):
            b = base_row[s, j]
            lift = z[s, j] - z[b, j] if usable[s, j] else zero
            height[i, j] = lift
            g = take_w[s, j]
            wk = step_w[s, j]
            if wk and burst[b, j]:
                g = False
                wk = False
            if under[s, j] and g:
                if abs(lift) > foot_lift:
                    g = False
                else:
                    wk = True
            ground[i, j] = g
            weak[i, j] = wk
            road[i, j] = road_w[s, j] and g


@njit(cache=True, nogil=True)
def prepare_rows(xyz, valid, top, min_range, reach, z, r, usable):
    """The walk's inputs from rows top.. of a scan, in one pass: what `column_ground` computes with
    NumPy (`lowest_near` and the column azimuth sums included), bit for bit, but stored in walk
    order (nearest row first; `walk_columns` says why).

    Parameters
    ----------
    xyz : (H, W, 3) float32 m, sensor frame; valid : (H, W) bool; top : first row below the horizon
    min_range, reach : float32 m, GroundConfig's min_range and height_near_m
    z, r : (n + 1, W) float32 outputs, walk order: row s holds scan row top + n - 1 - s (rows 0..n-1
        filled; row n is the caller's); usable : (n, W) bool output, walk order

    Returns
    -------
    k : (W,) int64, row of each column's lowest usable return within reach, counted from top in the
        scan's order (the first such row on ties, as argmin); ok : (W,) bool, it has one;
    sx, sy : (W,) float32 m, sums of x and y over each column's usable cells (its azimuth)
    """
    h, w = valid.shape
    n = h - top
    k = np.zeros(w, np.int64)
    low = np.full(w, np.inf, np.float32)
    sx = np.zeros(w, np.float32)
    sy = np.zeros(w, np.float32)
    for i in range(n):
        for j in range(w):
            x = xyz[top + i, j, 0]
            y = xyz[top + i, j, 1]
            zz = xyz[top + i, j, 2]
            rr = np.sqrt(x * x + y * y)
            z[n - 1 - i, j] = zz
            r[n - 1 - i, j] = rr
            u = valid[top + i, j] and rr >= min_range
            usable[n - 1 - i, j] = u
            if u:
                sx[j] += x
                sy[j] += y
                if rr <= reach and zz < low[j]:
                    low[j] = zz
                    k[j] = i
    ok = np.isfinite(low)
    return k, ok, sx, sy
