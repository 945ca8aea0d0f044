"""Compiled inner loops of the feature stage (numba), one pass per line instead of many NumPy passes.

Each kernel gives, to the bit, what the NumPy code it replaces gave (tests/stages/test_feature_kernels.py
cross-checks every kernel against that NumPy reference, kept there): the same float operations
in the same order, so `curbnet detect` outputs do not change. Sums run in entry order like
np.cumsum / np.bincount; window edges repeat np.interp's own arithmetic (see `window_edges`).

Entries are points ordered line by line (rings, or columns across the rings) with their
horizontal arc length s, sorted (see ring_continuity.line_arc, line_windows).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

SUMS_COLS = 8   # columns of line_sums_kernel's prefix sums: seven sums and a pad to 64 bytes an entry

@njit(inline="always")
def _edge(ramp: np.ndarray, x: float, j: int) -> tuple[int, int]:
    """Entry index of x in the strictly increasing ramp, as ceil(np.interp(x, ramp, arange(M), 0, M)),
    and the interval j (ramp[j] <= x < ramp[j+1]) to start the next search from.

    np.interp's interval, walked on from the previous query's (queries come sorted), 16 entries
    then one at a time: on the 1-3 entries between sorted queries a galloping binary search's
    branches cost more (KITTI class edges 3.4 -> 2.3 ms walking; a walk with a galloping fallback
    3.3 ms). Any order is exact, but a query below the previous one walks from the start.
    Inlined into each kernel: as a called helper the four searches of road_line_rows measured
    slower (see there).

    np.interp: slope = (fp[j+1] - fp[j]) / (xp[j+1] - xp[j]) with fp[j] = j, then
    f = slope (x - xp[j]) + fp[j]; the entry is ceil(f). Where x lies at least 1e-4 of the
    interval from both of its ends that is j + 1 exactly (the sum rounds to within 2^-30 of a
    value strictly between j and j + 1 for any j below 2^22), so the division is skipped.
    """
    m = ramp.shape[0]
    if x > ramp[m - 1]:
        return m, j
    if x < ramp[0]:
        return 0, j
    if x == ramp[m - 1]:
        return m - 1, j
    if j < 0 or j > m - 2 or ramp[j] > x:
        j = 0
    while j + 16 < m and ramp[j + 16] <= x:
        j += 16
    while ramp[j + 1] <= x:                                     # ends: x < ramp[m - 1]
        j += 1
    d = ramp[j + 1] - ramp[j]
    e = x - ramp[j]
    if e == 0.0:
        return j, j
    if j < 4194304 and e >= 1e-4 * d and e <= (1.0 - 1e-4) * d:
        return j + 1, j
    return int(math.ceil(1.0 / d * e + float(j))), j


@njit(cache=True, nogil=True)
def window_edges(ramp: np.ndarray, q: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(D, Q) int64 entry index of q + d for each offset d (m) and query q (m, any order; sorted is fastest).

        E(q + d) = ceil(np.interp(q + d, ramp, arange(M), left=0, right=M))

    which, ramp being s plus a 1e-9 m ramp (strictly increasing), is the left insertion index
    of q + d into s (line_windows.WindowEdges).
    """
    out = np.empty((offsets.shape[0], q.shape[0]), dtype=np.int64)
    for k in range(offsets.shape[0]):
        d = offsets[k]
        j = 0
        for i in range(q.shape[0]):
            out[k, i], j = _edge(ramp, q[i] + d, j)
    return out


@njit(cache=True, nogil=True)
def line_arc_kernel(x: np.ndarray, y: np.ndarray, z: np.ndarray, line: np.ndarray, col: np.ndarray,
                    width: int, ring: bool, k: float, slack: float, gap_max: float, step_min: float,
                    step_max: float, jump_max: float, line_break: float):
    """Continuity and arc length of M points ordered along lines (ring_continuity.line_arc).

    Returns same (M-1,) bool, pair_ok (M-1,) bool, s (M,) m.
    """
    m = x.shape[0]
    g = max(m - 1, 0)
    same = np.empty(g, dtype=np.bool_)
    cont = np.empty(g, dtype=np.bool_)
    dxy = np.empty(g)
    dtheta = 2 * np.pi / width
    r_prev = math.sqrt(x[0] * x[0] + y[0] * y[0]) if m else 0.0
    for i in range(g):
        same[i] = line[i + 1] == line[i]
        dx, dy = x[i + 1] - x[i], y[i + 1] - y[i]
        dxy[i] = math.sqrt(dx * dx + dy * dy)
        if ring:
            r = math.sqrt(x[i + 1] * x[i + 1] + y[i + 1] * y[i + 1])
            # limit = k max(r_i, r_i+1) dtheta max(col_i+1 - col_i, 1) + slack
            limit = k * max(r, r_prev) * dtheta * float(max(col[i + 1] - col[i], 1))
            limit += slack
            r_prev = r
        else:
            limit = gap_max
        cont[i] = same[i] and dxy[i] <= limit
    # Runs of consecutive broken gaps whose net |dz| is curb-like are a step (step_jumps).
    step = np.zeros(g, dtype=np.bool_)
    i = 0
    while i < g:
        if not same[i] or cont[i]:
            i += 1
            continue
        j, net_dz, length = i, 0.0, 0.0
        while j < g and same[j] and not cont[j]:
            net_dz += z[j + 1] - z[j]
            length += dxy[j]
            j += 1
        if abs(net_dz) >= step_min and abs(net_dz) <= step_max and length <= jump_max:
            step[i:j] = True
        i = j
    # s_i+1 = s_i + (0 on a step, LINE_BREAK between lines, else the gap's length)
    s = np.empty(m)
    if m:
        s[0] = 0.0
    acc = 0.0
    for i in range(g):
        inc = 0.0 if step[i] else dxy[i]
        if not same[i]:
            inc = line_break
        acc += inc
        s[i + 1] = acc
    return same, cont | step, s


@njit(cache=True, nogil=True)
def line_sums_kernel(s: np.ndarray, same: np.ndarray, z: np.ndarray, ay: np.ndarray, raised: np.ndarray):
    """One pass of prefix sums over M entries (road_line.LineSums, |y| and raised-class counts).

        u_i = s_i - s_(start of i's line);  C_v[i+1] = C_v[i] + v_i  for v in u, u^2, z, u z, z^2, |y|, raised

    raised may be empty (no classes). Returns u (M,) and the prefix sums (M+1, 8), entry-major
    (column k holds C_v of the k-th v above; column 7 is padding): a window's sums at one entry
    share one 64-byte cache line, where the rows of a (7, M+1) array took seven (on the KITTI
    frame's 78k entries, 4.4 MB, the window lookups missed the cache on each).
    """
    m = s.shape[0]
    u = np.empty(m)
    c = np.empty((m + 1, SUMS_COLS))
    have_raised = raised.shape[0] == m
    s0 = s[0] if m else 0.0
    # Running sums in registers (the same additions in the same order as np.cumsum).
    t_u = t_uu = t_z = t_uz = t_zz = t_y = t_r = 0.0
    c[0, :] = 0.0
    for i in range(m):
        if i > 0 and not same[i - 1]:
            s0 = s[i]
        ui = s[i] - s0
        u[i] = ui
        zi = z[i]
        t_u += ui
        t_uu += ui * ui
        t_z += zi
        t_uz += ui * zi
        t_zz += zi * zi
        t_y += ay[i]
        t_r += 1.0 if have_raised and raised[i] else 0.0
        c[i + 1, 0] = t_u
        c[i + 1, 1] = t_uu
        c[i + 1, 2] = t_z
        c[i + 1, 3] = t_uz
        c[i + 1, 4] = t_zz
        c[i + 1, 5] = t_y
        c[i + 1, 6] = t_r
        c[i + 1, 7] = 0.0
    return u, c


@njit(cache=True, nogil=True)
def thin_kernel(s: np.ndarray, spacing: float) -> np.ndarray:
    """(R,) entries, the first of each spacing-metre bin floor(s / spacing) of sorted s (arc_tables' reference)."""
    m = s.shape[0]
    out = np.empty(m, dtype=np.int64)
    n = 0
    prev = 0.0
    for i in range(m):
        b = math.floor(s[i] / spacing)
        if i == 0 or b != prev:
            out[n] = i
            n += 1
        prev = b
    return out[:n]


@njit(cache=True, nogil=True)
def arc_tables(s: np.ndarray, spacing_a: float, spacing_b: float):
    """From sorted arc s (M,) m, in one pass: the ramp s + i 1e-9 (M,) m (line_windows.WindowEdges)
    and thin_kernel(s, spacing) for two spacings (m; 0 or less: empty), (R_a,) and (R_b,) entries.

    Branch-free (_thin_step): a new bin every few entries is a branch no predictor learns. On 78k
    sorted entries (as many as the KITTI frame's rings) the pass took 4.3 ms with an `if`, 1.3 ms
    without (median of 20).
    """
    m = s.shape[0]
    ramp = np.empty(m)
    do_a, do_b = spacing_a > 0, spacing_b > 0
    out_a = np.empty(m if do_a else 0, dtype=np.int64)
    out_b = np.empty(m if do_b else 0, dtype=np.int64)
    na = nb = 0
    prev_a = prev_b = -math.inf                                 # no bin yet: the first entry starts one
    for i in range(m):
        ramp[i] = s[i] + float(i) * 1e-9                        # as s + np.arange(m) * 1e-9
        if do_a:
            na, prev_a = _thin_step(s[i], spacing_a, i, prev_a, out_a, na)
        if do_b:
            nb, prev_b = _thin_step(s[i], spacing_b, i, prev_b, out_b, nb)
    return ramp, out_a[:na], out_b[:nb]


@njit(inline="always")
def _thin_step(si: float, spacing: float, i: int, prev: float, out: np.ndarray, n: int) -> tuple[int, float]:
    """thin_kernel's step at entry i: i is written at the next free slot out[n], which is taken
    (n advances) only when its bin floor(s_i / spacing) is new. n <= i, so the slot exists."""
    b = math.floor(si / spacing)
    out[n] = i
    return n + (b != prev), b


@njit(cache=True, nogil=True)
def line_noise_kernel(resid: np.ndarray, line: np.ndarray, n_lines: int, bin_m: float, n_bins: int) -> np.ndarray:
    """road_line.line_noise: per line the histogram median of its finite residuals resid (Q,) m
    (bins of bin_m, the last open), the first bin where the running count reaches (n + 1) // 2,
    at its centre; lines without any take the median of the others' (the mean of the middle two
    for an even count, as np.median), 0 if none has any. Returns (n_lines,) m."""
    hist = np.zeros((n_lines, n_bins), dtype=np.int64)
    for k in range(resid.shape[0]):
        if np.isfinite(resid[k]):
            hist[line[k], min(np.int64(resid[k] / bin_m), n_bins - 1)] += 1
    med = np.empty(n_lines)
    have = np.zeros(n_lines, dtype=np.bool_)
    n_have = 0
    for i in range(n_lines):
        total = 0
        for b in range(n_bins):
            total += hist[i, b]
        have[i] = total > 0
        n_have += have[i]
        need, run, b = (total + 1) // 2, 0, 0
        for b in range(n_bins):                                 # np.argmax: 0 when no bin reaches it
            run += hist[i, b]
            if run >= need:
                break
        med[i] = (b + 0.5) * bin_m
    if n_have < n_lines:
        fallback = 0.0
        if n_have > 0:
            v = np.sort(med[have])
            fallback = v[n_have // 2] if n_have % 2 else (v[n_have // 2 - 1] + v[n_have // 2]) / 2
        for i in range(n_lines):
            if not have[i]:
                med[i] = fallback
    return med


@njit(cache=True, nogil=True)
def class_edge_rows(ramp: np.ndarray, s: np.ndarray, rows: np.ndarray, raised: np.ndarray, c: np.ndarray,
                    far: float) -> np.ndarray:
    """The entries of rows (all when empty) with both a raised-class and an other entry within +-far (m)
    of them on their line (height_step.class_edges): with n_up = C_raised[E(s+far)] - C_raised[E(s-far)],

        0 < n_up < E(s + far) - E(s - far)

    raised (M,) bool and c (M+1, 8) its prefix sums in column 6 (line_sums_kernel's).

    Most entries lie deep inside a run of one class, where the window holds one class only: when
    ramp[r0] < s - far and s + far < ramp[r1 - 1] for the run [r0, r1) holding the entry, both
    edges fall in [r0, r1 - 1] (E(x) is j or j + 1 for ramp[j] <= x < ramp[j + 1]), so n_up is 0
    or the window's count and the entry fails without its two searches (KITTI rings: 35k rows,
    ~9k near a class change).
    """
    m = s.shape[0]
    all_rows = rows.shape[0] == 0
    r = m if all_rows else rows.shape[0]
    out = np.empty(r, dtype=np.int64)
    n = 0
    j0 = 0
    j1 = 0
    r0 = r1 = 0                                                 # the run [r0, r1) of one class holding i
    for k in range(r):
        i = k if all_rows else rows[k]
        lo, hi = s[i] + -far, s[i] + far
        if i < r0 or i >= r1:
            r0, r1 = i, i + 1
            while r0 > 0 and raised[r0 - 1] == raised[i]:
                r0 -= 1
            while r1 < m and raised[r1] == raised[i]:
                r1 += 1
        if ramp[r0] < lo and hi < ramp[r1 - 1]:
            # Hints for the next searches: any entry at or below their (larger) queries.
            j0, j1 = r0, i
            continue
        i0, j0 = _edge(ramp, lo, j0)
        i1, j1 = _edge(ramp, hi, j1)
        n_up = c[i1, 6] - c[i0, 6]
        if n_up > 0 and n_up < i1 - i0:
            out[n] = i
            n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def _side_fit(c: np.ndarray, i0: int, i1: int, max_slope: float):
    """Least-squares line over entries [i0, i1) from the prefix sums c (line_sums_kernel's),
    as road_line.side_fit: n, mean u, mean z, clipped slope, centred S_uu (inf: degenerate), residual std.

        beta = S_uz / S_uu,  resid = sqrt((S_zz - beta S_uz) / (n - 2))
    """
    n = max(i1 - i0, 1)
    su = c[i1, 0] - c[i0, 0]
    sz = c[i1, 2] - c[i0, 2]
    mu, mz = su / n, sz / n
    suu = (c[i1, 1] - c[i0, 1]) - mu * su
    suz = (c[i1, 3] - c[i0, 3]) - mu * sz
    szz = (c[i1, 4] - c[i0, 4]) - mz * sz
    ok = suu > 1e-9
    beta = suz / suu if ok else 0.0
    ss = szz - beta * suz
    if ss < 0.0:
        ss = 0.0
    resid = math.sqrt(ss / max(n - 2, 1)) if (n >= 3 and ok) else np.nan
    beta = min(max(beta, -max_slope), max_slope)
    return n, mu, mz, beta, (suu if ok else np.inf), resid


@njit(cache=True, nogil=True)
def side_fits(c: np.ndarray, i0: np.ndarray, i1: np.ndarray, max_slope: float):
    """The road lines (mean u, mean z, clipped slope) of P windows [i0, i1) from the prefix sums
    c (M+1, 8): road_line.side_fit's mean_u, mean_z and beta (_side_fit), (P,) each."""
    n_p = i0.shape[0]
    mu, mz, beta = np.empty(n_p), np.empty(n_p), np.empty(n_p)
    for q in range(n_p):
        _, mu[q], mz[q], beta[q], _, _ = _side_fit(c, i0[q], i1[q], max_slope)
    return mu, mz, beta


@njit(cache=True, nogil=True)
def road_line_rows(ramp: np.ndarray, q: np.ndarray, c: np.ndarray, bad: np.ndarray, near: float, far: float,
                   min_pts: int, max_slope: float, flatter: float, inward_weight: float, outward_rise: bool):
    """Side windows and road-line step of Q entries at arc q, in one pass (line_windows.SideWindows.build
    and road_line.road_line_step, see road_line's docstring):

        gamma_after  = mean z_A - (mean z_B + beta_B (mean u_A - mean u_B))
        gamma_before = mean z_B - (mean z_A - beta_A (mean u_A - mean u_B))
        se = sqrt(1/n_A + 1/n_B + (mean u_A - mean u_B)^2 / S_uu,road)

    c : (M+1, 8) prefix sums (line_sums_kernel); bad : (M,) int64 bad gaps before each entry,
    or empty (windows may hold occlusion gaps).

    Returns win (4, Q) int64 edges b0, b1, a0, a1; enough (Q,) bool; vals (4, Q): step (m, 0 where
    the windows are not filled), se, resid (m, of the before window's fit), grade; road_after (Q,) bool.
    """
    r = q.shape[0]
    win = np.empty((4, r), dtype=np.int64)
    enough = np.empty(r, dtype=np.bool_)
    vals = np.empty((4, r))
    road_after = np.empty(r, dtype=np.bool_)
    check_bad = bad.shape[0] > 0
    j0 = j1 = j2 = j3 = 0
    for i in range(r):
        # The four edges are written out here and in before_resid_rows: a shared @njit helper for
        # the four (tuple return, j passed in) measured 2 ms a frame slower on 002 (features
        # 10.9 -> 13.2 ms); _edge, inlined, walks on from each edge's previous interval.
        b0, j0 = _edge(ramp, q[i] + -far, j0)
        b1, j1 = _edge(ramp, q[i] + -near, j1)
        a0, j2 = _edge(ramp, q[i] + near, j2)
        a1, j3 = _edge(ramp, q[i] + far, j3)
        win[0, i], win[1, i], win[2, i], win[3, i] = b0, b1, a0, a1
        ok = (b1 - b0 >= min_pts) and (a1 - a0 >= min_pts)
        if check_bad:
            ok = ok and bad[max(a1 - 1, 0)] - bad[b0] == 0
        enough[i] = ok
        nb_, mub, mzb, betab, suub, residb = _side_fit(c, b0, b1, max_slope)
        na_, mua, mza, betaa, suua, _ = _side_fit(c, a0, a1, max_slope)
        du = mua - mub
        up_after = mza - (mzb + betab * du)          # road before, raised after
        up_before = mzb - (mza - betaa * du)         # road after, raised before
        sa, sb = abs(betaa), abs(betab)
        if not sb <= sa + flatter:
            up_after = -np.inf
        if not sa <= sb + flatter:
            up_before = -np.inf
        if outward_rise and inward_weight != 1:
            # The after side lies outward: mean |y| after > mean |y| before.
            outward = (c[a1, 5] - c[a0, 5]) / max(a1 - a0, 1) > (c[b1, 5] - c[b0, 5]) / max(b1 - b0, 1)
            if not (outward or up_after < 0):
                up_after = inward_weight * up_after
            if not (not outward or up_before < 0):
                up_before = inward_weight * up_before
        after = up_before > up_after
        road_after[i] = after
        vals[0, i] = max(up_after, up_before) if ok else 0.0
        inv_n = 1.0 / na_ + 1.0 / nb_
        vals[1, i] = math.sqrt(inv_n + du * du / (suua if after else suub))
        vals[2, i] = residb
        vals[3, i] = -betaa if after else betab
    return win, enough, vals, road_after


@njit(cache=True, nogil=True)
def find_feet_kernel(x: np.ndarray, y: np.ndarray, z: np.ndarray, u: np.ndarray, line: np.ndarray,
                     peak: np.ndarray, road_after: np.ndarray, mean_u: np.ndarray, mean_z: np.ndarray,
                     beta: np.ndarray, tol: np.ndarray, k_max: int, reach: float):
    """The bottom of each peak's face on its road line (curb_foot.find_feet): from the peak towards
    the road (at most k_max entries, within reach m in XY, on its line) to the first point with

        z_j - (mean_z + beta (u_j - mean_u)) <= tol,

    then back towards the raised side while the points stay on the line; the last is the foot.
    Returns foot (P,) int64 (the peak where none is found) and found (P,) bool.
    """
    m = x.shape[0]
    n_p = peak.shape[0]
    foot = np.empty(n_p, dtype=np.int64)
    found = np.zeros(n_p, dtype=np.bool_)
    for q in range(n_p):
        pk = peak[q]
        down = 1 if road_after[q] else -1
        f = pk
        for k in range(k_max):
            jj = pk + down * k
            if jj < 0 or jj >= m or line[jj] != line[pk]:
                continue
            if math.hypot(x[jj] - x[pk], y[jj] - y[pk]) > reach:
                continue
            if z[jj] - (mean_z[q] + beta[q] * (u[jj] - mean_u[q])) <= tol[q]:
                f = jj
                found[q] = True
                break
        if not found[q]:
            foot[q] = f
            continue
        last = f
        for k in range(k_max):
            jj = f - down * k
            if jj < 0 or jj >= m or line[jj] != line[f]:
                break
            if math.hypot(x[jj] - x[f], y[jj] - y[f]) > reach:
                break
            if not z[jj] - (mean_z[q] + beta[q] * (u[jj] - mean_u[q])) <= tol[q]:
                break
            last = jj
        foot[q] = last
    return foot, found


@njit(cache=True, nogil=True)
def line_entries(sub: np.ndarray, xyz: np.ndarray, by_rows: bool):
    """The on-road cells of the (h, W) road rows as entries along lines, in one pass.

    by_rows: ring by ring, each in column order (as np.flatnonzero(sub)); else column by column,
    each in row order (as np.flatnonzero(sub.T)). xyz (h, W, 3) float32 m, sensor frame.
    Returns cell (M,) int64 flat (h*W) cells, line (M,) int64 (the row, or the column),
    other (M,) int64 (the column, or the row), p (3, M) float64 m, their points (x, y, z rows: its
    transpose is an (M, 3) array whose coordinates are contiguous, as the kernels take them).
    """
    h, w = sub.shape
    m = 0
    for r in range(h):
        for c in range(w):
            m += sub[r, c]
    cell = np.empty(m, dtype=np.int64)
    line = np.empty(m, dtype=np.int64)
    other = np.empty(m, dtype=np.int64)
    p = np.empty((3, m))
    n = 0
    outer, inner = (h, w) if by_rows else (w, h)
    for a in range(outer):
        for b in range(inner):
            r, c = (a, b) if by_rows else (b, a)
            if sub[r, c]:
                cell[n], line[n], other[n] = r * w + c, a, b
                p[0, n], p[1, n], p[2, n] = xyz[r, c, 0], xyz[r, c, 1], xyz[r, c, 2]
                n += 1
    return cell, line, other, p


@njit(cache=True, nogil=True)
def spread_candidates(fr: np.ndarray, fc: np.ndarray, on_road: np.ndarray, marked: np.ndarray, rows: int,
                      cols: int) -> np.ndarray:
    """(C,) int64 flat cells, ascending, within +-rows rings and +-cols columns (azimuth wrapping) of
    the feet (fr, fc) (F,) int64, on-road and not marked (on_road, marked (h, W) bool): what
    np.unique over every foot's (2 rows + 1) (2 cols + 1) cells, filtered, gave
    (curb_foot.spread_cells_reference), without the sort: the cells are flagged in the image and read
    back in order.
    """
    h, w = on_road.shape
    near = np.zeros((h, w), dtype=np.bool_)
    lo, hi = h, -1
    for k in range(fr.shape[0]):
        for r in range(max(fr[k] - rows, 0), min(fr[k] + rows + 1, h)):
            lo, hi = min(lo, r), max(hi, r)
            for dc in range(-cols, cols + 1):
                near[r, (fc[k] + dc) % w] = True
    n = 0
    for r in range(lo, hi + 1):
        for c in range(w):
            n += near[r, c] and on_road[r, c] and not marked[r, c]
    out = np.empty(n, dtype=np.int64)
    n = 0
    for r in range(lo, hi + 1):
        for c in range(w):
            if near[r, c] and on_road[r, c] and not marked[r, c]:
                out[n] = r * w + c
                n += 1
    return out


@njit(cache=True, nogil=True)
def spread_rows(fr: np.ndarray, fc: np.ndarray, fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, xyz: np.ndarray,
                on_road: np.ndarray, marked: np.ndarray, kz: float, radius: float, rows: int, cols: int,
                out: np.ndarray, r0: int, r1: int) -> None:
    """Rows r0..r1-1 of out (h, W) bool: True at the on-road, unmarked cells within +-rows rings and
    +-cols columns (azimuth wrapping) of a foot (fr, fc) (F,) int64 and within radius of one foot's
    point (fx, fy, fz) (F,) float64, sorted by fx, z scaled by kz; other cells are left as they are.

    What spread_candidates followed by spread_reach gave (curb_foot.spread_cells_reference), to the
    bit, row range by row range: with a free worker the two halves of the rows run side by side.
    xyz (h, W, 3) float32 m, sensor frame.
    """
    w = on_road.shape[1]
    near = np.zeros((max(r1 - r0, 0), w), dtype=np.bool_)
    for k in range(fr.shape[0]):
        for r in range(max(fr[k] - rows, r0), min(fr[k] + rows + 1, r1)):
            for dc in range(-cols, cols + 1):
                near[r - r0, (fc[k] + dc) % w] = True
    for r in range(r0, r1):
        for c in range(w):
            if near[r - r0, c] and on_road[r, c] and not marked[r, c]:
                cx, cy = np.float64(xyz[r, c, 0]) * 1.0, np.float64(xyz[r, c, 1]) * 1.0
                if _foot_within(fx, fy, fz, cx, cy, np.float64(xyz[r, c, 2]) * kz, radius):
                    out[r, c] = True


@njit(inline="always")
def within_ball(dx: float, dy: float, dz: float, radius: float) -> bool:
    """|(dx, dy, dz)| <= radius with scipy cKDTree's arithmetic: d^2 = (0 + dx^2) + dy^2 + dz^2, then sqrt
    (spread_reach and stages.memory give a KD-tree's answer to the bit)."""
    d2 = 0.0
    d2 += dx * dx
    d2 += dy * dy
    d2 += dz * dz
    return math.sqrt(d2) <= radius


@njit(cache=True, nogil=True)
def spread_reach(feet: np.ndarray, cand: np.ndarray, radius: float) -> np.ndarray:
    """(C,) bool: some point of feet (F, 3) float64 lies within radius (m) of each point of cand (C, 3)
    float64, both in curb_foot.spread_cells_reference's scaled metres. What scipy's cKDTree
    nearest-neighbour query followed by `d <= radius` gave, with its arithmetic (d^2 = (0 + dx^2) + dy^2 + dz^2, then
    sqrt): the feet sorted by x, each candidate's search is cut to the feet within radius in x.

    On the KITTI frame's 351 feet and 4369 candidates, cKDTree's query took 3.8-4.0 ms (about 0.9 us
    a query), this 0.65 ms (both measured while another job shared the machine).
    """
    n_c = cand.shape[0]
    out = np.zeros(n_c, dtype=np.bool_)
    n_f = feet.shape[0]
    if n_f == 0:
        return out
    order = np.argsort(feet[:, 0], kind="mergesort")
    fx = feet[order, 0].copy()
    fy = feet[order, 1].copy()
    fz = feet[order, 2].copy()
    for k in range(n_c):
        out[k] = _foot_within(fx, fy, fz, cand[k, 0], cand[k, 1], cand[k, 2], radius)
    return out


@njit(inline="always")
def _foot_within(fx: np.ndarray, fy: np.ndarray, fz: np.ndarray, cx: float, cy: float, cz: float,
                 radius: float) -> bool:
    """Some foot (fx, fy, fz) (F,) float64, sorted by fx, lies within radius (within_ball) of
    (cx, cy, cz): the search is cut to the feet within a generous radius in x (|dx| <= d)."""
    reach = radius * (1.0 + 1e-6) + 1e-12                      # m
    j = np.searchsorted(fx, cx - reach)
    while j < fx.shape[0] and fx[j] <= cx + reach:
        if within_ball(cx - fx[j], cy - fy[j], cz - fz[j], radius):
            return True
        j += 1
    return False


@njit(cache=True, nogil=True)
def foot_points_kernel(x: np.ndarray, y: np.ndarray, z: np.ndarray, u: np.ndarray, line: np.ndarray,
                       foot: np.ndarray, found: np.ndarray, road_after: np.ndarray, mean_u: np.ndarray,
                       mean_z: np.ndarray, beta: np.ndarray, step: np.ndarray, tol: np.ndarray, k_max: int,
                       foot_gap_m: float, face_fraction: float, face_top: float, face_reach: float,
                       band_m: float, neighbours: int, dense: bool):
    """Each foot's points for the fits and whether it locates the bottom edge (curb_foot.foot_points,
    whose docstring gives the rules), heights read above the peak's road line:

        above_j = z_j - (mean_z + beta (u_j - mean_u))

    Returns foot (P,) int64, located (P,) bool, entries (K,) int64 and of_peak (K,) int64: first
    every foot, then each foot's lower face run, then each foot's road-level neighbours (the
    order of the NumPy version's concatenation).
    """
    m = x.shape[0]
    n_p = foot.shape[0]
    f = foot.copy()
    located = np.ones(n_p, dtype=np.bool_)
    cap = n_p * (1 + k_max + 2 * neighbours + 1)
    ent = np.empty(cap, dtype=np.int64)
    own = np.empty(cap, dtype=np.int64)
    for q in range(n_p):
        down = 1 if road_after[q] else -1
        if foot_gap_m > 0:
            nxt = min(max(f[q] - down, 0), m - 1)             # the point after the foot, towards the raised side
            low = z[nxt] - (mean_z[q] + beta[q] * (u[nxt] - mean_u[q])) < face_fraction * step[q]
            gap = math.hypot(x[nxt] - x[f[q]], y[nxt] - y[f[q]]) > foot_gap_m
            if found[q] and line[nxt] == line[f[q]] and low and gap:
                f[q] = nxt
            nxt = min(max(f[q] - down, 0), m - 1)
            same = line[nxt] == line[f[q]]
            near_next = same and math.hypot(x[nxt] - x[f[q]], y[nxt] - y[f[q]]) <= foot_gap_m
            on_face = dense and same and (z[nxt] - (mean_z[q] + beta[q] * (u[nxt] - mean_u[q])) < face_top * step[q])
            located[q] = near_next or on_face
        ent[q], own[q] = f[q], q
    n = n_p
    if face_fraction > 0:
        # From the foot up the face while below face_fraction of the step, within face_reach (XY).
        for q in range(n_p):
            fq = f[q]
            up = -1 if road_after[q] else 1
            lim = face_fraction * step[q]
            for k in range(k_max):
                jj = fq + up * k
                if jj < 0 or jj >= m or line[jj] != line[fq]:
                    break
                if math.hypot(x[jj] - x[fq], y[jj] - y[fq]) > face_reach:
                    break
                if not z[jj] - (mean_z[q] + beta[q] * (u[jj] - mean_u[q])) < lim:
                    break
                ent[n], own[n] = jj, q
                n += 1
    # Road-level neighbours within band_m (XY) of each foot.
    for q in range(n_p):
        fq = f[q]
        for k in range(-neighbours, neighbours + 1):
            jj = fq + k
            if jj < 0 or jj >= m or line[jj] != line[fq]:
                continue
            if not z[jj] - (mean_z[q] + beta[q] * (u[jj] - mean_u[q])) <= tol[q]:
                continue
            if not math.hypot(x[jj] - x[fq], y[jj] - y[fq]) <= band_m:
                continue
            ent[n], own[n] = jj, q
            n += 1
    return f, located, ent[:n].copy(), own[:n].copy()


@njit(cache=True, nogil=True)
def before_resid_rows(ramp: np.ndarray, q: np.ndarray, c: np.ndarray, near: float, far: float, min_pts: int,
                      max_slope: float):
    """The before window's fit residual std (m) of Q entries at arc q whose side windows both hold
    min_side_points (the noise sample of height_step.sampled_resid; road_line_rows' resid and enough,
    without the rest). Returns resid (Q,) m and enough (Q,) bool."""
    r = q.shape[0]
    resid = np.empty(r)
    enough = np.empty(r, dtype=np.bool_)
    j0 = j1 = j2 = j3 = 0
    for i in range(r):
        b0, j0 = _edge(ramp, q[i] + -far, j0)
        b1, j1 = _edge(ramp, q[i] + -near, j1)
        a0, j2 = _edge(ramp, q[i] + near, j2)
        a1, j3 = _edge(ramp, q[i] + far, j3)
        enough[i] = (b1 - b0 >= min_pts) and (a1 - a0 >= min_pts)
        resid[i] = _side_fit(c, b0, b1, max_slope)[5] if enough[i] else np.nan
    return resid, enough


@njit(cache=True, nogil=True)
def step_limit_rows(c: np.ndarray, q: np.ndarray, x: np.ndarray, y: np.ndarray, u: np.ndarray, noise: np.ndarray,
                    scale: np.ndarray, win: np.ndarray, se: np.ndarray, road_after: np.ndarray, grade: np.ndarray,
                    step: np.ndarray, ramp: np.ndarray, sq: np.ndarray, cs: np.ndarray, height_min: float,
                    step_t: float, per_m: float, from_m: float, side_cover: float, near: float, far: float,
                    level_ratio: float, min_pts: int, needs_outer: bool, raised_share: float,
                    road_both: float = 0.0, rise_ratio: float = 0.0, max_slope: float = 0.15) -> np.ndarray:
    """The lower limits of C candidate entries c, at positions q among the R rows of the side windows
    win (4, R) (road_line_rows'), inf where a test fails, in one pass (height_step.line_candidates'
    limit: road_line.step_limit, times scale, where road_line.sides_cover, road_line.levels_off and
    the class shares pass; see their docstrings):

        limit = max(height_min, step_t sigma se) + per_m (range - from_m)+

    x, y, u, noise, scale (M,) per entry (scale empty: none); se, road_after, grade, step (R,) per
    row; sq (R,) m the rows' arc (ramp's entries of sq -+ 2 side_far bound the outer windows);
    cs (M+1, 8) prefix sums (line_sums_kernel; column 6 the raised classes, used with raised_share > 0,
    or without classes the ground model's road, used with road_both > 0: a step whose both side
    windows hold that share of it fails); rise_ratio > 0: road_line.raised_climbs (slopes clipped
    to +-max_slope, as the road lines').
    Queries come sorted (c sorted): the outer windows' edges walk (_edge).
    """
    n_c = c.shape[0]
    m = u.shape[0]
    out = np.empty(n_c)
    have_scale = scale.shape[0] > 0
    need = side_cover * (far - near)                            # m, sides_cover
    j0 = j1 = 0
    for k in range(n_c):
        e, r = c[k], q[k]
        b0, b1, a0, a1 = win[0, r], win[1, r], win[2, r], win[3, r]
        after = road_after[r]
        r0, r1 = (b0, b1) if after else (a0, a1)                # raised side window
        d0, d1 = (a0, a1) if after else (b0, b1)                # road side window
        # step_limit: np.maximum(height_min, v) (NaN propagates as there)
        v = step_t * noise[e] * se[r]
        lim = v if (v > height_min or v != v) else height_min
        if per_m > 0:
            rng_m = math.hypot(x[e], y[e])
            lim = lim + per_m * max(rng_m - from_m, 0.0)
        if have_scale:
            lim = lim * scale[e]
        ok = True
        if side_cover > 0:
            span_b = u[min(max(b1 - 1, 0), m - 1)] - u[min(max(b0, 0), m - 1)]
            span_a = u[min(max(a1 - 1, 0), m - 1)] - u[min(max(a0, 0), m - 1)]
            ok = span_b >= need and span_a >= need
        if level_ratio > 0:
            # levels_off: the raised side's window and the one beyond it.
            if after:
                o0, j0 = _edge(ramp, sq[r] + -2 * far, j0)
                o1 = b0
            else:
                o0 = a1
                o1, j1 = _edge(ramp, sq[r] + 2 * far, j1)
            n_in, n_out = max(r1 - r0, 1), max(o1 - o0, 1)
            z_in, z_out = (cs[r1, 2] - cs[r0, 2]) / n_in, (cs[o1, 2] - cs[o0, 2]) / n_out
            u_in, u_out = (cs[r1, 0] - cs[r0, 0]) / n_in, (cs[o1, 0] - cs[o0, 0]) / n_out
            excess = (z_out - z_in) - max(grade[r], 0.0) * abs(u_out - u_in)
            flat = excess <= level_ratio * step[r]
            ok = ok and ((not needs_outer) if o1 - o0 < min_pts else flat)
        if raised_share > 0:
            n_r, n_d = max(r1 - r0, 1), max(d1 - d0, 1)
            ok = ok and (cs[r1, 6] - cs[r0, 6]) >= raised_share * n_r
            ok = ok and n_d - (cs[d1, 6] - cs[d0, 6]) >= raised_share * n_d
        if road_both > 0:
            # without classes, column 6 holds the ground model's road: a step with the ego's road on
            # both sides (a crown, a cross-slope change) is no curb
            n_b, n_a = max(b1 - b0, 1), max(a1 - a0, 1)
            ok = ok and not ((cs[b1, 6] - cs[b0, 6]) >= road_both * n_b and (cs[a1, 6] - cs[a0, 6]) >= road_both * n_a)
        if rise_ratio > 0 and ok:
            # raised_climbs: the raised side window's own slope, away from the road, beyond the road's grade
            beta = _side_fit(cs, r0, r1, max_slope)[3]
            rise = -beta if after else beta
            ok = (rise - max(grade[r], 0.0)) * (far - near) <= rise_ratio * step[r]
        out[k] = lim if ok else np.inf
    return out


@njit(cache=True, nogil=True)
def neighbour_sums(pairs: np.ndarray, xy: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(7, P) sums over each of P points' neighbours, itself included (agreement.line_agreement):
    count, count on other lines, x, y, x^2, x y, y^2.

    pairs (E, 2) the neighbour pairs i < j (cKDTree.query_pairs); xy (P, 2) m; line (P,) int64.
    The sums run in np.bincount's order over the neighbour list [pairs i -> j, pairs j -> i, each
    point itself], so they are its, to the bit.
    """
    p = xy.shape[0]
    e = pairs.shape[0]
    out = np.zeros((7, p))
    for block in range(3):
        for k in range(p if block == 2 else e):
            if block == 0:
                i, j = pairs[k, 0], pairs[k, 1]
            elif block == 1:
                i, j = pairs[k, 1], pairs[k, 0]
            else:
                i, j = k, k
            x, y = xy[j, 0], xy[j, 1]
            out[0, i] += 1.0
            out[1, i] += 1.0 if line[j] != line[i] else 0.0
            out[2, i] += x
            out[3, i] += y
            out[4, i] += x * x
            out[5, i] += x * y
            out[6, i] += y * y
    return out
