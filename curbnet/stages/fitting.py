"""Stages 5-6: split candidates into left / right by the road directions; RANSAC y = a x^2 + b x + c.

Fits live in the sensor's XY plane (x forward, y left, metres). RANSAC is vectorised over all
hypotheses and seeded, so a frame always gives the same fit. Optional per-point weights (e.g. a
CNN curb score) weight the inlier count and the final least-squares refit.
"""
from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import require, require_non_negative, require_positive
from ..worker import in_halves

NO_FIT = np.full(3, np.nan)


@dataclass
class FitConfig:
    max_lateral: float = 15.0     # m, |y| of points a side's curb may use (the ego road's curbs)
    min_x: float = -30.0          # m, points farther behind the ego are not fitted
    iterations: int = 100         # RANSAC hypotheses per side
    max_distance: float = 0.1     # m, |y - f(x)| of an inlier
    min_inliers: int = 10         # points, fewer inliers: no fit
    min_weight: float = 2.0       # the inliers' weights sum to at least this (with weights per crossing: crossings)
    min_extent: float = 1.5       # m, inliers must span at least this much in x (2.0 / 1.5 chosen on 002 00-49
                                  # and the tuning streets from 3.0 / 2.0: a curb seen 2 m long behind the
                                  # ego at a standstill fits; docs/results.md, issue 12)
    max_reach_gap: float = 30.0   # m, some inlier lies within this |x| of the ego (a quadratic from
                                  # points far behind or ahead only extrapolates badly to the ego)
    max_behind: float = 30.0       # m, the inliers reach at least to x = -max_behind: a curb seen only
                                  # behind (often a corner's) says little about the road ahead
    curvature_std: float = 0.001   # 1/m, prior std of a in the final refit (0: off)
    slope_std: float = 0.1         # 1, prior std of b (the curb's angle to the heading) in the final refit (0: off)
    max_curvature: float = 0.03   # 1/m, |a| above this (radius < ~17 m) is implausible
    max_slope: float = 0.35       # 1, |b| above this (19 deg to the heading) is not the ego road
    max_points: int = 1000        # points scored per hypothesis; more are subsampled (seeded)
    seed: int = 0                 # RANSAC random seed
    track_window: float = 0.0     # m, while a side is tracked only points this close to the track fit (0: off)
    track_hypothesis: bool = True   # while a side is tracked, its curve is one more RANSAC hypothesis (docs/results.md)
    inner_bin: float = 2.0        # m, x bins in which only the innermost curb points are kept...
    inner_keep: float = 1.0       # m, ...those within this of the bin's smallest |y| (0: off)

    def check(self) -> None:
        require_positive(self, "fitting", "max_lateral", "max_curvature", "max_slope", "max_points", "inner_bin")
        require_non_negative(self, "fitting", "min_extent", "max_reach_gap", "curvature_std", "seed",
                             "track_window", "inner_keep")
        require(self.iterations > 0 and self.max_distance > 0 and self.min_inliers >= 3, "fitting",
                "iterations > 0, max_distance > 0 m, min_inliers >= 3")


def left_of(xy: np.ndarray, forward_deg: float, rear_deg: float) -> np.ndarray:
    """(N,) bool: the point lies counter-clockwise between the forward and the rear road direction."""
    az = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))                 # (N,) deg CCW from forward
    span = (rear_deg - forward_deg) % 360.0
    return ((az - forward_deg) % 360.0) < span


def innermost(xy: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """(N,) bool: points of one side within inner_keep of the smallest |y| in their x bin.

    The ego road's curb is the line nearest the ego; sidewalk back edges, side streets and
    planters lie beyond it, and with more points than an occluded curb they would win RANSAC.
    """
    if cfg.inner_keep <= 0 or xy.shape[0] == 0:
        return np.ones(xy.shape[0], dtype=bool)
    # One compiled pass over the bins (np.minimum.at took 0.2 ms a side on the SemanticKITTI
    # frame's 3k queued points); `innermost_numpy` is its reference, to the bit.
    x, y = xy[:, 0], xy[:, 1]
    return _innermost_kernel(x, y, x.dtype.type(x.min()), x.dtype.type(cfg.inner_bin), float(cfg.inner_keep))


def innermost_numpy(xy: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """`innermost` in NumPy (the tests' reference)."""
    if cfg.inner_keep <= 0 or xy.shape[0] == 0:
        return np.ones(xy.shape[0], dtype=bool)
    b = np.floor((xy[:, 0] - xy[:, 0].min()) / cfg.inner_bin).astype(np.int64)   # (N,) bin
    ay = np.abs(xy[:, 1])
    low = np.full(int(b.max()) + 1, np.inf)
    np.minimum.at(low, b, ay)
    return ay <= low[b] + cfg.inner_keep


@njit(cache=True)
def _innermost_kernel(x: np.ndarray, y: np.ndarray, x0, bin_m, keep_m) -> np.ndarray:
    """innermost_numpy's test: bin k = floor((x - x0) / bin_m), kept where |y| <= min |y| of the bin + keep_m.
    x, y (N,) m; x0 and bin_m in x's dtype, keep_m float64, so each operation rounds as NumPy's there."""
    n = x.shape[0]
    b = np.empty(n, dtype=np.int64)
    top = 0
    for i in range(n):
        b[i] = np.int64(math.floor((x[i] - x0) / bin_m))
        top = max(top, b[i])
    low = np.full(top + 1, np.inf)
    for i in range(n):
        low[b[i]] = min(low[b[i]], abs(y[i]))
    out = np.empty(n, dtype=np.bool_)
    for i in range(n):
        out[i] = abs(y[i]) <= low[b[i]] + keep_m
    return out


@njit(cache=True, nogil=True)
def crossing_shares(cells: np.ndarray, of: np.ndarray, foot_cells: np.ndarray, foot_ring: np.ndarray,
                    cross_xy: np.ndarray, column_weight: float, cell_m: float) -> tuple[np.ndarray, int]:
    """Each foot cell's share of its crossing's weight (detector.foot_weights; foot_weights_numpy
    in NumPy, to the bit).

    A crossing's n foot cells weigh 1 / n each; a column crossing (no foot on a ring) is further
    shared by the c column crossings whose feet lie in one cell_m square: column_weight / c. A cell
    that two crossings hold takes the later one's share.

    Parameters
    ----------
    cells, of : (K,) int64, the kept crossings' flat cells and the crossing (0..P-1) of each
    foot_cells : (F,) int64, the foot image's flat cells, ascending
    foot_ring : (H*W,) bool, feet on a ring
    cross_xy : (P, 2) float64 m, each crossing's foot

    Returns
    -------
    (F,) float64 shares, and how many foot cells got one (F, unless some foot cell has no crossing)
    """
    k_n, p_n, f_n = cells.shape[0], cross_xy.shape[0], foot_cells.shape[0]
    pos = np.searchsorted(foot_cells, cells)                   # (K,) the foot cell at each entry...
    n = np.zeros(p_n, dtype=np.int64)                          # (P,) foot cells per crossing
    on_ring = np.zeros(p_n, dtype=np.bool_)                    # (P,) some foot of it on a ring
    for k in range(k_n):
        if pos[k] < f_n and foot_cells[pos[k]] == cells[k]:
            n[of[k]] += 1
            on_ring[of[k]] = on_ring[of[k]] or foot_ring[cells[k]]
        else:
            pos[k] = -1                                        # ...or none: not a foot cell
    share = np.empty(p_n)
    for q in range(p_n):
        share[q] = 1.0 / max(n[q], 1)
    # Column crossings: one int64 key per square, from the smallest square of them.
    c_n = 0
    kx, ky = np.empty(p_n, dtype=np.int64), np.empty(p_n, dtype=np.int64)
    for q in range(p_n):
        if not on_ring[q]:
            kx[c_n] = np.int64(math.floor(cross_xy[q, 0] / cell_m))
            ky[c_n] = np.int64(math.floor(cross_xy[q, 1] / cell_m))
            c_n += 1
    if c_n:
        x0, y0 = kx[:c_n].min(), ky[:c_n].min()
        span = ky[:c_n].max() - y0 + 1
        key = (kx[:c_n] - x0) * span + (ky[:c_n] - y0)         # (C,) int64
        ordered = np.sort(key)
        c = 0
        for q in range(p_n):
            if not on_ring[q]:
                cnt = np.searchsorted(ordered, key[c], side="right") - np.searchsorted(ordered, key[c])
                share[q] *= column_weight / cnt
                c += 1
    out = np.empty(f_n)
    got = np.zeros(f_n, dtype=np.bool_)
    for k in range(k_n):                                       # in order: the last entry wins
        if pos[k] >= 0:
            out[pos[k]] = share[of[k]]
            got[pos[k]] = True
    return out, int(got.sum())


def ransac_quadratic(xy: np.ndarray, cfg: FitConfig, weights: np.ndarray | None = None,
                     extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Robust fit of y = a x^2 + b x + c.

    Parameters
    ----------
    xy : (N, 2) float metres, sensor frame
    weights : optional (N,) float >= 0, per-point weights
    extra : optional (E, 3) hypotheses (a, b, c) scored beside the random ones (the track's curve):
        one wins only where it scores strictly higher than every random one

    Returns
    -------
    coef : (3,) float (a, b, c); NaN when rejected
    inliers : (N,) bool; all False when rejected
    """
    n = xy.shape[0]
    none = (NO_FIT.copy(), np.zeros(n, dtype=bool))
    if n < max(cfg.min_inliers, 3):
        return none
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    rng = np.random.default_rng(cfg.seed)
    x, y = xy[:, 0].astype(np.float64), xy[:, 1].astype(np.float64)
    score_idx = rng.choice(n, cfg.max_points, replace=False) if n > cfg.max_points else np.arange(n)
    picks = rng.integers(0, n, size=(cfg.iterations, 3))  # (K, 3); repeated picks fail the det test
    v = np.stack([x[picks] ** 2, x[picks], np.ones_like(x[picks])], axis=-1)           # (K, 3, 3)
    good = np.abs(np.linalg.det(v)) > 1e-6
    if not good.any():
        return none
    coef = np.linalg.solve(v[good], y[picks[good]][..., None])[..., 0]                   # (K', 3)
    if extra is not None and len(extra):
        coef = np.concatenate([coef, np.asarray(extra, np.float64).reshape(-1, 3)])
    plausible = (np.abs(coef[:, 0]) <= cfg.max_curvature) & (np.abs(coef[:, 1]) <= cfg.max_slope)
    if not plausible.any():
        return none
    coef = coef[plausible]
    # (K',) weighted inliers of each hypothesis among the scored points (hypothesis_scores).
    score = hypothesis_scores(coef, x[score_idx], y[score_idx], w[score_idx], float(cfg.max_distance))
    best = coef[int(np.argmax(score))]
    inl = near_curve(best, x, y, float(cfg.max_distance))
    for _ in range(2):  # refit on the inliers, re-select (weighted least squares)
        if inl.sum() < 3:
            return none
        best = _refit(x[inl], y[inl], w[inl], cfg)
        inl = near_curve(best, x, y, float(cfg.max_distance))
    ok = inl.sum() >= cfg.min_inliers and np.ptp(x[inl]) >= cfg.min_extent and w[inl].sum() >= cfg.min_weight
    ok = ok and np.abs(x[inl]).min() <= cfg.max_reach_gap and x[inl].max() >= -cfg.max_behind
    ok = ok and abs(best[0]) <= cfg.max_curvature and abs(best[1]) <= cfg.max_slope
    return (best, inl) if ok else none


@njit(cache=True, nogil=True)
def near_curve(coef: np.ndarray, x: np.ndarray, y: np.ndarray, max_distance: float) -> np.ndarray:
    """(N,) bool, |f(x) - y| <= max_distance for f(x) = a x^2 + b x + c, coef (3,) (a, b, c) float64 and
    x, y (N,) float64 m: np.polyval's Horner steps from zero, ((0 x + a) x + b) x + c, so the same
    bits as np.abs(np.polyval(coef, x) - y) <= max_distance in one pass (3 temporaries fewer)."""
    a, b, c = coef[0], coef[1], coef[2]
    out = np.empty(x.shape[0], dtype=np.bool_)
    for i in range(x.shape[0]):
        f = ((0.0 * x[i] + a) * x[i] + b) * x[i] + c
        out[i] = abs(f - y[i]) <= max_distance
    return out


@njit(cache=True)
def _block_sum(a: np.ndarray, lo: int, n: int) -> float:
    """a[lo:lo+n], n <= 128, summed as NumPy sums such a block: in 8 running sums (n >= 8)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise_sum(a: np.ndarray) -> float:
    """a summed as NumPy's add.reduce sums a contiguous row: blocks of up to 128 (_block_sum), a
    longer run as the sum of its halves split at a multiple of 8. The halving walks an explicit
    stack (a recursive @njit function crashed when loaded from numba's cache)."""
    lo_st = np.empty(64, dtype=np.int64)                        # pending runs: start, length,
    n_st = np.empty(64, dtype=np.int64)                         # children pushed (0, 1, 2)
    st = np.zeros(64, dtype=np.int64)
    vals = np.empty(64)                                         # finished sums, left to right
    sp, vp = 1, 0
    lo_st[0], n_st[0], st[0] = 0, a.shape[0], 0
    while sp > 0:
        t = sp - 1
        lo, n = lo_st[t], n_st[t]
        if n <= 128:
            vals[vp] = _block_sum(a, lo, n)
            vp += 1
            sp -= 1
            continue
        n2 = n // 2
        n2 -= n2 % 8
        if st[t] < 2:                                           # push the left half, then the right
            lo_st[sp], n_st[sp], st[sp] = (lo, n2, 0) if st[t] == 0 else (lo + n2, n - n2, 0)
            st[t] += 1
            sp += 1
        else:                                                   # both halves done: left + right
            vals[vp - 2] = vals[vp - 2] + vals[vp - 1]
            vp -= 1
            sp -= 1
    return vals[0]


@njit(cache=True)
def hypothesis_scores(coef: np.ndarray, xs: np.ndarray, ys: np.ndarray, ws: np.ndarray, max_distance: float
                      ) -> np.ndarray:
    """(K,) weighted inlier count of K hypotheses (K, 3) (a, b, c) over S points xs, ys, ws (S,):

        score_k = sum_j [|a_k x_j^2 + b_k x_j + c_k - y_j| <= max_distance] w_j

    in one pass without the (K, S) arrays, to the bit what NumPy's
    ((np.abs(pred - ys) <= d) * ws).sum(axis=1) gives (the same products, NumPy's pairwise sum;
    tests/stages/test_fitting.py cross-checks them).
    """
    k, s = coef.shape[0], xs.shape[0]
    xs2 = xs * xs                                               # m^2, as xs ** 2
    row = np.empty(s)
    out = np.empty(k)
    for i in range(k):
        a, b, c = coef[i, 0], coef[i, 1], coef[i, 2]
        for j in range(s):
            pred = (a * xs2[j] + b * xs[j]) + c
            row[j] = (1.0 if abs(pred - ys[j]) <= max_distance else 0.0) * ws[j]
        out[i] = 0.0 + _pairwise_sum(row)
    return out


def _design(x: np.ndarray, w: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """(n + k, 3) weighted design rows of y = a x^2 + b x + c, then one row per active prior."""
    sw = np.sqrt(w) / (0.5 * cfg.max_distance)                  # (n,) 1/m, inlier residual scale
    priors = [(k, std) for k, std in ((0, cfg.curvature_std), (1, cfg.slope_std)) if std > 0]
    n = x.shape[0]
    A = np.zeros((n + len(priors), 3))                          # filled in place: stack and vstack cost more
    A[:n, 0] = (x * x) * sw                                     # the products np.stack([x^2, x, 1]) * sw takes
    A[:n, 1] = x * sw
    A[:n, 2] = 1.0 * sw
    for i, (k, std) in enumerate(priors):
        A[n + i, k] = 1.0 / std
    return A


# Scale of x in the normal equations: with x / X_SCALE_M the columns x^2, x, 1 of the design are of
# one size (x runs to 30 m, x^2 to 900 m^2), so A'^T A' keeps ~11 digits (A^T A itself ~7).
X_SCALE_M = 30.0


@njit(cache=True)
def _normal_equations(x: np.ndarray, y: np.ndarray, w: np.ndarray, row_scale: float, prior_a: float,
                      prior_b: float, scale: float):
    """(3, 3) A'^T A' and (3,) A'^T b' of `_design`'s weighted rows in x' = x / scale, priors included.

    A row of the design is sw (x^2, x, 1) with sw = sqrt(w) row_scale; in x' it is sw (x'^2, x', 1)
    = row diag(1/s^2, 1/s, 1), so the coefficients come out as (a s^2, b s, c). A prior row a / std_a
    becomes a' / (s^2 std_a): prior_a, prior_b are 1 / (s^2 std_a) and 1 / (s std_b) (0: off).
    """
    m = np.zeros((3, 3))
    v = np.zeros(3)
    for i in range(x.shape[0]):
        sw2 = w[i] * row_scale * row_scale          # sw^2
        u = x[i] / scale                            # the row's columns: u^2, u, 1
        u2 = u * u
        m[0, 0] += sw2 * u2 * u2
        m[0, 1] += sw2 * u2 * u
        m[0, 2] += sw2 * u2
        m[1, 1] += sw2 * u * u
        m[1, 2] += sw2 * u
        m[2, 2] += sw2
        v[0] += sw2 * u2 * y[i]
        v[1] += sw2 * u * y[i]
        v[2] += sw2 * y[i]
    m[0, 0] += prior_a * prior_a
    m[1, 1] += prior_b * prior_b
    m[1, 0], m[2, 0], m[2, 1] = m[0, 1], m[0, 2], m[1, 2]
    return m, v


def _scaled_system(x: np.ndarray, y: np.ndarray, w: np.ndarray, cfg: FitConfig):
    """`_normal_equations` of the refit's design (`_design`), and diag(1/s^2, 1/s, 1) (3,)."""
    s = X_SCALE_M
    pa = 1.0 / (s * s * cfg.curvature_std) if cfg.curvature_std > 0 else 0.0
    pb = 1.0 / (s * cfg.slope_std) if cfg.slope_std > 0 else 0.0
    m, v = _normal_equations(np.ascontiguousarray(x, np.float64), np.ascontiguousarray(y, np.float64),
                             np.ascontiguousarray(w, np.float64), 1.0 / (0.5 * cfg.max_distance), pa, pb, s)
    return m, v, np.array([1.0 / (s * s), 1.0 / s, 1.0])


def fit_covariance(xy: np.ndarray, inliers: np.ndarray, cfg: FitConfig, weights: np.ndarray | None = None) -> np.ndarray:
    """(3, 3) covariance of a fit's (a, b, c) from its inliers (the refit's normal equations).

    Each inlier's residual std is taken as 0.5 max_distance / sqrt(weight), the scale the refit
    uses; the priors enter as in `_refit`. A fit from a short stretch, or one only behind the
    ego, comes out with a large b (and a) variance, so its lateral std grows fast away from its
    support: what the tracker should trust ahead. NaN (3, 3) without inliers.
    """
    if not inliers.any():
        return np.full((3, 3), np.nan)
    w = np.ones(xy.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    x = xy[inliers, 0].astype(np.float64)
    # (A^T A)^-1 = E (A'^T A')^-1 E with A = A' E^-1, E = diag(1/s^2, 1/s, 1) (`_normal_equations`);
    # `fit_covariance_reference` forms A itself.
    m, _, e = _scaled_system(x, np.zeros_like(x), w[inliers], cfg)
    return e[:, None] * np.linalg.pinv(m) * e[None, :]


def fit_covariance_reference(xy: np.ndarray, inliers: np.ndarray, cfg: FitConfig,
                             weights: np.ndarray | None = None) -> np.ndarray:
    """`fit_covariance` from the design matrix itself: pinv(A^T A) (the tests' reference)."""
    if not inliers.any():
        return np.full((3, 3), np.nan)
    w = np.ones(xy.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    A = _design(xy[inliers, 0].astype(np.float64), w[inliers], cfg)
    return np.linalg.pinv(A.T @ A)


def _refit(x: np.ndarray, y: np.ndarray, w: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """Weighted least squares y = a x^2 + b x + c with zero-mean priors on a and b.

    Inliers that cover only a short stretch far behind or ahead pin a (and b) poorly; the priors
    (std curvature_std, slope_std) keep such a fit from bending away when it is extrapolated to
    the ego (the data outweigh them when they span the ego's surroundings).
    """
    # Zero-mean Gaussian priors: rows a / std_a = 0 and b / std_b = 0 (a short stretch, or one
    # only behind the ego, pins a and b poorly; the data outweigh the priors when they span more).
    # With both priors the normal equations are positive definite: solved in x / X_SCALE_M (one
    # pass, `_normal_equations`), then (a, b, c) = E (a', b', c'). Without a prior they may be
    # singular (one x): the least squares of `_refit_reference`.
    if not (cfg.curvature_std > 0 and cfg.slope_std > 0 and x.size):
        return _refit_reference(x, y, w, cfg)
    m, v, e = _scaled_system(x, y, w, cfg)
    return np.linalg.solve(m, v) * e


def _refit_reference(x: np.ndarray, y: np.ndarray, w: np.ndarray, cfg: FitConfig) -> np.ndarray:
    """`_refit` as least squares over the design matrix (np.linalg.lstsq; the tests' reference)."""
    A = _design(x, w, cfg)
    rhs = np.zeros(A.shape[0])
    rhs[:x.size] = y * np.sqrt(w) / (0.5 * cfg.max_distance)
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


def height_line(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(2,) float64 (z0, z1): the least-squares line z = z0 + z1 x of a fit's inliers (x, z (n,) m,
    sensor frame; the curb's foot along the road). One inlier, or all at one x: level at their mean z."""
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    xm, zm = x.mean(), z.mean()
    dx = x - xm
    sxx = float(dx @ dx)                                        # m^2
    if x.size < 2 or sxx <= 0:
        return np.array([zm, 0.0])
    # z1 = sum (x - xm)(z - zm) / sum (x - xm)^2, z0 = zm - z1 xm: np.polyfit's line in closed form
    # (its SVD took 0.17 ms a side).
    z1 = float(dx @ (z - zm)) / sxx
    return np.array([zm - z1 * xm, z1])


def open_beyond(xyz: np.ndarray, band: np.ndarray, drivable: np.ndarray, coefs: list, beyond_m: float,
                square_m: float = 0.3) -> np.ndarray:
    """(H, W) bool, the band cells where the road goes on beyond the curb line.

    xyz (H, W, 3) float32 m, sensor frame; band, drivable (H, W) bool; coefs: (3,) (a, b, c) of the
    fits (each band cell belongs to the one nearest it in y). A cell is open when the point beyond_m
    past its fit's curve, away from the ego (the side of y the curve lies on), falls in a square_m
    square of the XY plane that holds a drivable cell: a cross street's mouth, a driveway, a lot.
    Beside a curb that square is its raised side, which no split calls drivable.
    """
    out = np.zeros(band.shape, dtype=bool)
    cells = np.flatnonzero(band)                                         # (n,) flat cells
    if cells.size == 0 or not coefs:
        return out
    flat = xyz.reshape(-1, 3)
    x = flat[cells, 0].astype(np.float64)                                # (n,) m
    y = flat[cells, 1].astype(np.float64)
    curves = np.stack([np.polyval(c, x) for c in coefs])                 # (k, n) m, each fit's y at the cells' x
    line = curves[np.argmin(np.abs(curves - y), axis=0), np.arange(cells.size)]   # (n,) m, the nearest fit's y
    far_y = line + np.where(line >= 0, beyond_m, -beyond_m)              # (n,) m, past the line, away from the ego
    road = flat[drivable.reshape(-1)]                                    # (m, 3) m, the drivable points
    if road.shape[0] == 0:
        return out
    # The drivable points binned into squares (one int64 key per square), and the cells' far points looked up.
    lo = np.floor(min(road[:, 0].min(), x.min()) / square_m) - 1, np.floor(min(road[:, 1].min(), far_y.min()) / square_m) - 1
    span = int(np.floor(max(road[:, 1].max(), far_y.max()) / square_m) - lo[1]) + 2
    def key(px, py):
        return ((np.floor(px / square_m) - lo[0]) * span + (np.floor(py / square_m) - lo[1])).astype(np.int64)
    squares = np.unique(key(road[:, 0].astype(np.float64), road[:, 1].astype(np.float64)))
    hit = np.isin(key(x, far_y), squares)
    out.reshape(-1)[cells[hit]] = True
    return out


def curve_band(xyz: np.ndarray, on_road: np.ndarray, coefs: list, spans: list, band: float,
               heights: list | None = None, dz: float = 0.0, pool: Executor | None = None) -> np.ndarray:
    """(H, W) bool, on-road cells within band (m, in y) of a fitted curve inside its x span.

    xyz (H, W, 3) float32 metres, sensor frame; on_road (H, W) bool; coefs: (3,) float (a, b, c)
    per curve, spans: (lo, hi) x range per curve, in xyz's dtype (its inliers' min and max).
    heights: optional (2,) float (z0, z1) per curve, the line z = z0 + z1 x of its inliers (m,
    sensor frame); with dz > 0 a cell more than dz above or below it is not marked (a barrier
    or a wall standing on the curb line is no curb).
    One compiled pass over the image (_curve_band; with pool, an executor with a free worker, in two
    halves of the columns, one on it); `curve_band_numpy` is its reference.
    """
    k = len(coefs)
    c = np.asarray(coefs, dtype=np.float64).reshape(k, 3)
    s = np.asarray(spans, dtype=xyz.dtype).reshape(k, 2)
    bounded = heights is not None and dz > 0
    zl = np.asarray(heights, dtype=np.float64).reshape(k, 2) if bounded else np.zeros((k, 2))   # (k, 2) z0, z1
    out = np.zeros(on_road.shape, dtype=bool)
    # In halves of the columns: both hold half the azimuths, so about half the road (halves of the
    # rows do not: the near rows hold most of it).
    in_halves(pool, 0, on_road.shape[1], _curve_band, np.ascontiguousarray(xyz), np.ascontiguousarray(on_road),
              c, s, float(band), zl, float(dz) if bounded else 0.0, out)
    return out


def curve_band_numpy(xyz: np.ndarray, on_road: np.ndarray, coefs: list, spans: list, band: float,
                     heights: list | None = None, dz: float = 0.0) -> np.ndarray:
    """`curve_band` in NumPy: np.polyval on the span's cells (polyval is per element)."""
    out = np.zeros(on_road.shape, dtype=bool)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    cells = np.flatnonzero(on_road)                                    # (M,) only on-road cells can be curb
    xr, yr, zr = x.reshape(-1)[cells], y.reshape(-1)[cells], z.reshape(-1)[cells]   # (M,) m, float32
    near = np.zeros(cells.size, dtype=bool)
    for k, (coef, (lo, hi)) in enumerate(zip(coefs, spans)):
        span = np.flatnonzero((xr >= lo) & (xr <= hi))
        hit = np.abs(yr[span] - np.polyval(coef, xr[span])) <= band
        if heights is not None and dz > 0:
            z0, z1 = heights[k]
            hit &= np.abs(zr[span].astype(np.float64) - (z0 + z1 * xr[span].astype(np.float64))) <= dz
        near[span] |= hit
    out.reshape(-1)[cells[near]] = True
    return out


@njit(cache=True, nogil=True)
def _curve_band(xyz, on_road, coefs, spans, band, heights, dz, out, c0, c1):
    """Marks columns c0..c1-1 of out (H, W) bool (False on entry). np.polyval's Horner steps as NumPy
    runs them on a float32 x: y = 0 * x in float32, then y = y x + c in float64 (a float64
    coefficient promotes), |y_cell - y| in float64; with dz > 0, |z_cell - (z0 + z1 x)| <= dz in
    float64 too."""
    h = on_road.shape[0]
    zero = np.zeros(1, dtype=xyz.dtype)[0]
    for r in range(h):
        for col in range(c0, c1):
            if not on_road[r, col]:
                continue
            x, y = xyz[r, col, 0], xyz[r, col, 1]
            for k in range(coefs.shape[0]):
                if x >= spans[k, 0] and x <= spans[k, 1]:
                    if dz > 0 and abs(np.float64(xyz[r, col, 2]) - (heights[k, 0] + heights[k, 1] * np.float64(x))) > dz:
                        continue
                    v = np.float64(zero * x) + coefs[k, 0]
                    for j in range(1, coefs.shape[1]):
                        v = v * np.float64(x) + coefs[k, j]
                    if abs(np.float64(y) - v) <= band:
                        out[r, col] = True
