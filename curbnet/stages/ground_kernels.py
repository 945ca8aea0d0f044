"""Compiled inner loop of the per-column ground walk (curbnet.stages.ground, numba).

`walk_columns` is `ground._walk_numpy` cell by cell: the same float32 arithmetic in the same order
(no fastmath, so no fused multiply-adds or reassociation), hence bit-identical masks and heights;
tests/stages/test_ground_kernels.py cross-checks the two on simulated and PandaSet scans. The
NumPy version runs ~30 whole-row passes per row; this runs one branch-free pass over the cells
in walk order, vectorized across columns (selects, not jumps: measured faster than a
column-at-a-time walk with the state in registers), then resolves bursts and faces' feet in one
more, backward, vectorized too.
The rules themselves (flat, step, burst, under) are documented in curbnet.stages.ground.
"""
from __future__ import annotations

import numpy as np
from numba import njit


# bits of a cell's record in the walk (uint8: one array instead of six keeps the loop under LLVM's
# limit of runtime alias checks, past which it leaves the loop scalar)
TAKE, STEP, ROAD, FLAT = 1, 2, 4, 8     # ground, weak (a step), on the ego's road, flat (a run's new base)
RUN_OVER, RUN_WALL = 16, 32             # its run so far rose over obstacle_height near / within foot_m of the base
# bits of a column's state: nothing accepted yet, no step up yet, RUN_OVER and RUN_WALL of the open run
FIRST, ON_ROAD, OPEN_OVER, OPEN_WALL = 1, 2, 4, 8


@njit(cache=True, nogil=True, error_model="numpy")   # numpy: x / 0 is inf, not an exception
def walk_columns(z, r, usable, init_tol, init_slope, init_max, grade0, tol, spread, cap, steep, noise, back, obstacle,
                 min_dr, max_grade, reach, road_step, first_step, foot_m, foot_lift, face_grade, ground, weak, road,
                 height):
    """The walk of every column, nearest row first, then bursts and feet; fills the outputs.

    Two passes over the cells, each one loop across the columns of a row, branch-free so that LLVM
    vectorizes it. Forward (walk order): the walk itself; every cell records its flags and whether
    its run (the cells after one flat cell up to the next, sharing that base) has so far risen too
    high or had a face at its foot. Backward (scan order): the last cell of each run holds the
    whole run's answer, carried back over the run: its weak cells are not ground if it burst, and
    its base (the flat cell before it, reached next) is a face's foot if it had a face.

    Parameters
    ----------
    z, r : (n + 1, W) float32 m, height (sensor frame) and horizontal range in *walk order*: row s
        is the scan's row n - 1 - s (nearest beam first, as `prepare_rows` writes them); row n is
        the virtual cell under the sensor (z = -sensor height, r = 0)
    usable : (n, W) bool, a return at or beyond min_range, walk order
    init_tol, init_slope, init_max : float32, the tolerance of a column's first ground cell against
        the virtual cell: min(init_tol + init_slope * r, init_max), m
    grade0 : (W,) float32 1, the road plane's grade along each column's azimuth
    tol .. face_grade : float32 scalars, GroundConfig's flat_tol, slope_tol, max_dev, flat_max_grade,
        1 cm, -back_tol, obstacle_height, grade_min_dr, max_slope, burst_m, road_step, first_road_step,
        foot_m, foot_lift, face_grade
    ground, weak, road : (n, W) bool outputs; height : (n, W) float32 m output (above the run's base);
        all in the scan's row order (row i is walk row n - 1 - i)
    """
    n, w = usable.shape
    z_prev = np.empty(w, np.float32)           # (W,) m, the last accepted cell
    r_prev = np.zeros(w, np.float32)
    grade = grade0.copy()                      # (W,) 1, dz / dr of the ground so far
    z_base = np.empty(w, np.float32)           # (W,) m, the last flat cell (the run's base)
    r_base = np.zeros(w, np.float32)
    state = np.full(w, FIRST | ON_ROAD, np.uint8)   # (W,) FIRST | ON_ROAD | OPEN_OVER | OPEN_WALL
    cell = np.empty((n, w), np.uint8)          # (n, W) TAKE .. RUN_WALL bits, walk order
    lift = np.empty((n, w), np.float32)        # (n, W) m above the run's base (0 without a return), walk order
    zero = np.float32(0)
    for j in range(w):
        z_prev[j] = z[n, j]
        z_base[j] = z[n, j]
    for s in range(n):
        # Every row index ascends and the column state is read once into locals and written back
        # unconditionally: LLVM vectorizes the loop only so (with a descending row, as the scan's
        # own order would need, or a state array reloaded under a condition, it stays scalar).
        for j in range(w):
            gr = grade[j]
            if s > 0:                          # the NumPy walk clips after every row, whatever the cell
                gr = max(min(gr, max_grade), -max_grade)
            zp = z_prev[j]
            rp = r_prev[j]
            zbs = z_base[j]
            rbs = r_base[j]
            st = state[j]
            fst = (st & FIRST) != 0
            orr = (st & ON_ROAD) != 0
            zi = z[s, j]
            ri = r[s, j]
            d = ri - rp
            ret = usable[s, j]
            u = ret & (d >= back)              # a return, not behind the last accepted cell
            dr = max(d, zero)
            dz = zi - zp
            rise_s = dz - gr * dr              # m, signed: above the ground's line
            slack = min(min(dr * spread + tol, cap), dr * steep + noise)
            slack = min(init_tol + init_slope * ri, init_max) if fst else slack
            db = max(ri - rbs, zero)
            zb = zi - zbs                      # m above the run's base (z_base is z of the base row)
            above = zb - gr * db               # m above the base's ground line
            # a link flat from the last cell, but far up from the base for its distance, climbs a face
            onward = (face_grade <= zero) | (above <= db * face_grade + tol)
            flat = u & (((abs(rise_s) <= slack) & onward) | (abs(above) <= min(db * spread + tol, cap)))
            low = zb <= obstacle
            free = u & (not flat)
            step = free & low
            over = free & (not low) & (dr <= reach)
            face = over & (ri - rbs <= foot_m)   # rising within foot_m of the base: the base is its foot
            run_over = ((st & OPEN_OVER) != 0) | over
            run_wall = ((st & OPEN_WALL) != 0) | face
            take = flat | step
            cell[s, j] = (np.uint8(take) * TAKE | np.uint8(step) * STEP | np.uint8(flat & orr) * ROAD
                          | np.uint8(flat) * FLAT | np.uint8(run_over) * RUN_OVER | np.uint8(run_wall) * RUN_WALL)
            lift[s, j] = zb if ret else zero
            orr = orr & (not (take & (rise_s > (first_step if fst else road_step))))   # the first link: from the virtual cell
            q = dz / dr
            gr = max(min(q, max_grade), -max_grade) if flat & (dr >= min_dr) & (not fst) else gr
            grade[j] = gr
            z_prev[j] = zi if take else zp
            r_prev[j] = ri if take else rp
            fst = fst & (not take)
            run_over = run_over & (not flat)   # a flat cell closes its run and opens the next
            run_wall = run_wall & (not flat)
            state[j] = (np.uint8(fst) * FIRST | np.uint8(orr) * ON_ROAD | np.uint8(run_over) * OPEN_OVER
                        | np.uint8(run_wall) * OPEN_WALL)
            z_base[j] = zi if flat else zbs
            r_base[j] = ri if flat else rbs
    # back to scan order, row by row (contiguous copies), so the backward pass ascends too
    back_cell = np.empty((n, w), np.uint8)     # (n, W) cell, scan order
    for i in range(n):
        back_cell[i, :] = cell[n - 1 - i, :]
        height[i, :] = lift[n - 1 - i, :]
    carry = np.zeros(w, np.uint8)              # (W,) RUN_OVER | RUN_WALL of the whole run being swept, >> 4
    for i in range(n):
        for j in range(w):
            c = back_cell[i, j]
            ca = carry[j]
            flat = (c & FLAT) != 0
            # a flat cell is the base of the run just swept (the cells after it): a face's foot if that run had a face
            under = flat & ((ca & (RUN_WALL >> 4)) != 0)
            # the last cell of a run (flat, or the column's farthest) holds the whole run's bits
            ca = ((c >> 4) & 3) if flat | (i == 0) else ca
            carry[j] = ca
            g = (c & TAKE) != 0
            wk = (c & STEP) != 0
            # a run that burst was an obstacle's foot: its weak cells are not ground
            foot = wk & ((ca & (RUN_OVER >> 4)) != 0)
            g = g & (not foot)
            wk = wk & (not foot)
            # a face's base is weak ground if near the ground before it, else not ground
            un = under & g
            high = un & (abs(height[i, j]) > foot_lift)
            g = g & (not high)
            ground[i, j] = g
            weak[i, j] = wk | (un & (not high))
            road[i, j] = ((c & ROAD) != 0) & g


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


@njit(cache=True, nogil=True)
def first_row_below(xyz, valid, tan_el, col_step):
    """`ground.first_row_below` compiled, stopping at the first row that qualifies (rows above the
    horizon are a third of a Pandar64 scan; NumPy tests every row): the same float32 test,
    z > tan_el * hypot(x, y) (hypotf, as NumPy's), on every col_step-th column.

    xyz : (H, W, 3) float32 m, sensor frame; valid : (H, W) bool; tan_el : float32, tan of the elevation
    Returns the row index, H when no row qualifies.
    """
    h, w = valid.shape
    for i in range(h):
        n = 0                                  # returns in the row
        up = 0                                 # ...looking above the elevation
        for j in range(0, w, col_step):
            if valid[i, j]:
                n += 1
                up += xyz[i, j, 2] > tan_el * np.hypot(xyz[i, j, 0], xyz[i, j, 1])
        if n > 0 and 2 * up <= n:
            return i
    return h


@njit(cache=True, nogil=True)
def clear_stacks(z, r, usable, ground, weak, road, foot_m, obstacle):
    """Per column, nearest row first: a run of consecutive ground cells whose horizontal ranges all
    lie within foot_m (m) of each other but whose heights span more than obstacle (m) stands on one
    spot (a wall or a car's side the walk climbed link by link): every cell of it but the lowest
    is cleared from ground, weak and road, in place. z, r (n + 1, W) walk order (nearest first,
    the last row the virtual cell); usable (n, W) walk order; ground, weak, road (n, W) scan order."""
    n, w = usable.shape
    for c in range(w):
        start = -1                       # walk index of the run's first cell; -1: no run
        lowest = -1                      # walk index of its lowest cell (the first of equal lows)
        r_lo = r_hi = z_lo = z_hi = np.float32(0.0)
        for i in range(n + 1):           # i == n: the column's end closes the last run
            take = i < n and usable[i, c] and ground[n - 1 - i, c]
            if take and start >= 0 and max(r_hi, r[i, c]) - min(r_lo, r[i, c]) <= foot_m:
                r_lo, r_hi = min(r_lo, r[i, c]), max(r_hi, r[i, c])
                if z[i, c] < z_lo:
                    z_lo, lowest = z[i, c], i
                z_hi = max(z_hi, z[i, c])
                continue
            if i < n and not usable[i, c]:
                continue                 # no return: the run goes on past it
            # the open run ends here (a non-ground cell, the column's end, or a cell too far)
            if start >= 0 and z_hi - z_lo > obstacle:
                for j in range(start, i):
                    if j != lowest and usable[j, c]:
                        ground[n - 1 - j, c] = False
                        weak[n - 1 - j, c] = False
                        road[n - 1 - j, c] = False
            start = -1
            if take:
                start = lowest = i
                r_lo = r_hi = r[i, c]
                z_lo = z_hi = z[i, c]
