"""Curb faces a ring runs along: the lowest ring beside a near curb climbs onto its face.

A ring meets the road at a ground range R (about mount / tan(elevation)). Where a curb stands at
a lateral distance D just inside R (within the curb height / tan(elevation)), the ring never
crosses it: near broadside each ray stops on the vertical face before it reaches the road,
so the ring leaves its circle, runs along the face as a straight XY line and climbs it (up
to the curb height at D), then drops back to the road. No height step lies along such a ring (it
climbs centimetres per metre), and the rings above land beyond the curb, so neither the ring nor the
column search sees it; behind parked cars it is often the only view of the curb at all (002
frames 50-79: 89 % of their sequence truth lies in the lowest two rows).

A face run is found from the road: where a ring passes from a drivable cell to a non-drivable one
(across at most `face_gap_m`: the ring's own occluders, the ego's body or a pole, hide some of it), its
height above the road is

    h = (R - rho) * tan(el)          (R: the road's ground range just before, el: the ray's depression)

and the run is the stretch that stays at least `face_on_m` above it. It is a curb face when it is
at least `face_min_m` long, its XY points lie on a line (residual RMS at most `face_tol_m`: a ramp
or a rising sidewalk bends with the ring), it climbs along the run to a curb's height (by at least
features.height_min, to at most height_max: a flat raised top stays level, the ring leaves its
circle only on a face), and most of it is a raised class (features.raised_share of Sidewalk / Ground).

Face runs need those classes: on the label-free split the geometry alone marked false faces
(002 frames 00-44 without labels, against the sequence truth: precision 0.428 -> 0.277, recall
unchanged), so without classes there are none.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .agreement import principal_stds
from .config import FeatureConfig

# agreement's formula for the spread of a point set about its line, compiled for the kernel.
_principal_stds = njit(cache=True, nogil=True)(principal_stds)


@njit(cache=True, inline="always")
def _step(p: np.ndarray, line: np.ndarray, i: int) -> float:
    """XY distance (m) between entries i-1 and i; inf where i starts a ring."""
    if i <= 0 or line[i] != line[i - 1]:
        return np.inf
    return np.hypot(p[0, i] - p[0, i - 1], p[1, i] - p[1, i - 1])


@njit(cache=True, inline="always")
def _height(p: np.ndarray, j: int, r_ref: float) -> float:
    """Height (m) of entry j above a road of ground range r_ref on its ray: (R - rho) tan(el)."""
    rho = np.hypot(p[0, j], p[1, j])
    return (r_ref - rho) * (-p[2, j] / rho)


@njit(cache=True, nogil=True)
def _road_range(p: np.ndarray, line: np.ndarray, road: np.ndarray, k: int, d: int, smax: float,
                ref_m: float, buf: np.ndarray) -> float:
    """Median ground range (m) of the contiguous drivable entries k, k-d, k-2d, ... within ref_m of
    arc (NaN: fewer than 3); buf (64,) float64 scratch."""
    m = road.size
    n = 0
    arc = 0.0
    j = k
    while 0 <= j < m and road[j] and n < 64:
        buf[n] = np.hypot(p[0, j], p[1, j])
        n += 1
        nxt = j - d
        if not (0 <= nxt < m):
            break
        s = _step(p, line, max(j, nxt))
        if s > smax:
            break
        arc += s
        if arc > ref_m:
            break
        j = nxt
    if n < 3:
        return np.nan
    return np.median(buf[:n])


@njit(cache=True, nogil=True)
def face_run_kernel(p: np.ndarray, line: np.ndarray, road: np.ndarray, raised: np.ndarray, smax: float, gap: float,
                    ref_m: float, lead_m: float, h_on: float, h_min: float, h_max: float, tol: float, len_min: float,
                    max_len: float, share_min: float, seed_shift: bool = False):
    """Face runs along rings (see the module docstring).

    p (3, M) float64 m, x / y / z rows of the on-road entries ring by ring in azimuth order, sensor
    frame; line (M,) int64 the ring of each; road, raised (M,) bool; seed_shift: a face whose first
    entry is drivable still starts a run (features.face_seed_shift). Returns (R, 2) int64
    [start, stop) entry ranges of the runs, each once, in the order found. Past one scan of the
    road flags, the work is done at the road's class edges only (no geometry for the other entries).
    """
    m = road.size
    out = np.empty((16, 2), dtype=np.int64)
    n_out = 0
    buf = np.empty(64)
    for k in range(1, m):
        if road[k - 1] == road[k] or _step(p, line, k) > gap:   # not a road edge, or a gap (or a new ring)
            continue
        # The seed: road on one side of the k-1 | k boundary; walk away from it (d = +1 or -1).
        d = 1 if road[k - 1] else -1
        first = k if d == 1 else k - 1                                  # first entry off the road
        r_ref = _road_range(p, line, road, first - d, d, smax, ref_m, buf)
        if not np.isfinite(r_ref) and seed_shift:
            # The face's first entry called drivable itself (a network unsure at the face's foot, or
            # the ground model's road reaching onto it): one drivable entry on the face's side of
            # the ring's jump inward (more than face_step_m, at most face_gap_m), road behind it.
            # The run then starts at that entry (002 frame 48, validation, a retrained network).
            j_face, j_road = first - d, first - 2 * d
            if 0 <= j_road < m and road[j_road] and smax < _step(p, line, max(j_face, j_road)) <= gap:
                first = j_face
                r_ref = _road_range(p, line, road, j_road, d, smax, ref_m, buf)
        if not np.isfinite(r_ref):
            continue
        a = -1
        b = -1
        hmax = 0.0
        h_first = 0.0
        arc = 0.0
        j = first
        while 0 <= j < m:
            if j != first:
                s = _step(p, line, max(j, j - d))
                if s > smax:
                    break
                arc += s
                if arc > max_len:
                    break
            if p[2, j] >= 0.0:
                break
            h = _height(p, j, r_ref)
            if h >= h_on:
                if a < 0:
                    if arc > lead_m:   # the climb must start at the road
                        break
                    a = j
                    h_first = h
                b = j
                hmax = max(hmax, h)
            elif a >= 0:
                break
            j += d
        if a < 0:
            continue
        # A run that ends at its highest has climbed onto the raised top, which follows the ring's
        # circle again: the face ends where the height stops changing (002 frame 48, validation).
        h_end = _height(p, b, r_ref)
        while b != a and h_end >= hmax - h_on:
            if abs(_height(p, b - d, r_ref) - h_end) > h_on:
                break
            b -= d
        lo, hi = min(a, b), max(a, b) + 1
        if n_out and lo < out[n_out - 1, 1] and hi > out[n_out - 1, 0]:
            continue   # found from its other end already (runs come in entry order)
        # It reaches a curb's height, and climbs to it along the run: a flat raised top reached across
        # a small step stays level.
        if not (h_min <= hmax <= h_max) or hmax - h_first < h_min:
            continue
        # Straight in XY: the smaller principal std of the run's points (centred: their sums are 0).
        n = hi - lo
        mx, my = p[0, lo:hi].mean(), p[1, lo:hi].mean()
        sxx = sxy = syy = length = 0.0
        for i in range(lo, hi):
            ex, ey = p[0, i] - mx, p[1, i] - my
            sxx += ex * ex
            sxy += ex * ey
            syy += ey * ey
            if i > lo:
                length += _step(p, line, i)
        _, small = _principal_stds(float(n), 0.0, 0.0, sxx, sxy, syy)
        if small > tol or length < len_min:
            continue
        if raised[lo:hi].mean() < share_min:
            continue
        if n_out == out.shape[0]:
            grown = np.empty((2 * n_out, 2), dtype=np.int64)
            grown[:n_out] = out
            out = grown
        out[n_out, 0], out[n_out, 1] = lo, hi
        n_out += 1
    return out[:n_out]


def face_runs(p: np.ndarray, line: np.ndarray, road: np.ndarray, raised: np.ndarray | None,
              cfg: FeatureConfig) -> np.ndarray:
    """(R, 2) int64 [start, stop) ranges of the ring entries that lie on curb faces.

    Parameters
    ----------
    p : (3, M) float64 m, sensor frame, x / y / z rows of the on-road entries ring by ring in
        azimuth order (`kernels.line_entries(..., by_rows=True)`)
    line : (M,) int64, the ring (row) of each entry
    road : (M,) bool, the entries the split calls drivable (the curb's low side)
    raised : optional (M,) bool, entries whose class may be a curb's raised side; a run must hold
        at least features.raised_share of them. None (no classes): no runs (see the module docstring)
    """
    if not cfg.face_runs or raised is None or p.shape[1] < 3:
        return np.zeros((0, 2), dtype=np.int64)
    return face_run_kernel(np.ascontiguousarray(p, dtype=np.float64), np.ascontiguousarray(line, dtype=np.int64),
                           np.ascontiguousarray(road, dtype=bool), np.ascontiguousarray(raised, dtype=bool),
                           cfg.face_step_m, cfg.face_gap_m, cfg.face_ref_m, cfg.face_lead_m, cfg.face_on_m, cfg.height_min,
                           cfg.height_max, cfg.face_tol_m, cfg.face_min_m, cfg.face_max_m, cfg.raised_share,
                           bool(cfg.face_seed_shift))
