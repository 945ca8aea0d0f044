"""Stage 4b': the road-line step: a curb is the raised side standing above the road's own line.

Real roads fall 4-5 cm per metre towards the gutter and real curbs are 4-10 cm high, so a model
with one common slope over both side windows (`height_step.detrended_step`) splits the
difference between the road's fall and the curb's rise and under-reads the step. Here the road
side is modelled alone: a line z = alpha + beta u fitted over one side window (u the arc along
the line), extrapolated to the other side window, whose mean must stand above it:

    gamma_after = mean z_A - (mean z_B + beta_B (mean u_A - mean u_B))     (road before, raised after)

and the same with the roles swapped. The larger of the two is the step, and its orientation
says which side is the road; the road is never the steeper side (by more than road_flatter),
since a ring running down a smeared face would otherwise take the face for the road. A road
crown (convex) reads negative both ways; a sloped road reads zero.

The lower limit adapts to the noise the line itself shows: sigma, the robust (median) residual
std of the road-side line fits along the whole line, times the standard error of gamma,

    se = sigma sqrt(1/n_A + 1/n_B + (mean u_A - mean u_B)^2 / S_uu,B),

so a smooth near ring passes a 3 cm curb while a noisy far ring needs more (`step_limit`).
Everything comes from prefix sums and window sums: no per-window fits. The detector runs the
compiled kernels (kernels.road_line_rows, kernels.step_limit_rows); the NumPy functions here are
their references (tests/stages/test_feature_kernels.py).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .kernels import line_noise_kernel
from .line_windows import SideWindows, prefix_sums, window_sum

if TYPE_CHECKING:
    from .config import FeatureConfig

NOISE_BIN_M = 0.001     # m, resolution of the per-line noise median (a histogram, not a sort)
NOISE_BINS = 100        # bins: residual std up to 0.1 m; larger ones count in the last bin


class LineSums(NamedTuple):
    """Prefix sums over the entries of all lines: u (arc from the line start), u^2, z, u z, z^2."""

    u: np.ndarray         # (M,) m, arc from the start of each entry's line
    cu: np.ndarray        # (M+1,) m
    cuu: np.ndarray       # (M+1,) m^2
    cz: np.ndarray        # (M+1,) m
    cuz: np.ndarray       # (M+1,) m^2
    czz: np.ndarray       # (M+1,) m^2

    @classmethod
    def build(cls, s: np.ndarray, same: np.ndarray, z: np.ndarray, cz: np.ndarray) -> "LineSums":
        """s (M,) m arc (sorted), same (M-1,) bool consecutive entries on one line, z (M,) m, cz its prefix sums."""
        m = s.shape[0]
        starts = np.flatnonzero(np.concatenate([[True], ~same]))   # (L,) first entry of each line
        u = s - np.repeat(s[starts], np.diff(np.append(starts, m)))  # (M,) m
        return cls(u, prefix_sums(u), prefix_sums(u * u), cz, prefix_sums(u * z), prefix_sums(z * z))


class SideFit(NamedTuple):
    """Line fits z = mean_z + beta (u - mean_u) over one side window of Q entries."""

    n: np.ndarray         # (Q,) points in the window (at least 1)
    mean_u: np.ndarray    # (Q,) m
    mean_z: np.ndarray    # (Q,) m
    beta: np.ndarray      # (Q,) 1, slope along the line (0 where the window is degenerate)
    suu: np.ndarray       # (Q,) m^2, centred sum of squares of u
    resid: np.ndarray     # (Q,) m, residual std of the fit (NaN with fewer than 3 points)


def side_fit(sums: LineSums, i0: np.ndarray, i1: np.ndarray, max_slope: float) -> SideFit:
    """Least-squares lines over windows [i0, i1) of entries, slopes clipped to +-max_slope.

    beta = S_uz / S_uu over the window's centred sums; the residual std is
    sqrt((S_zz - beta S_uz) / (n - 2)) with the unclipped slope (the noise, not the road).
    """
    n = np.maximum(i1 - i0, 1)
    su, sz = window_sum(sums.cu, i0, i1), window_sum(sums.cz, i0, i1)
    mu, mz = su / n, sz / n
    suu = window_sum(sums.cuu, i0, i1) - mu * su                # (Q,) m^2, centred
    suz = window_sum(sums.cuz, i0, i1) - mu * sz
    szz = window_sum(sums.czz, i0, i1) - mz * sz
    ok = suu > 1e-9
    beta = np.where(ok, suz / np.where(ok, suu, 1.0), 0.0)
    ss = np.maximum(szz - beta * suz, 0.0)
    resid = np.where((n >= 3) & ok, np.sqrt(ss / np.maximum(n - 2, 1)), np.nan)
    return SideFit(n, mu, mz, np.clip(beta, -max_slope, max_slope), np.where(ok, suu, np.inf), resid)


def line_noise(resid: np.ndarray, line: np.ndarray, n_lines: int) -> np.ndarray:
    """(n_lines,) m, the median residual std of each line's side fits (NaN entries skipped).

    A histogram median (NOISE_BIN_M bins): one bincount over all lines instead of a sort per
    line. Lines without any finite residual get the median over all lines (0 if none has any).
    One compiled pass (kernels.line_noise_kernel: its eight NumPy calls cost ~0.3 ms a frame);
    `line_noise_numpy` is its reference.
    """
    return line_noise_kernel(np.ascontiguousarray(resid, dtype=np.float64), np.ascontiguousarray(line, dtype=np.int64),
                             int(n_lines), NOISE_BIN_M, NOISE_BINS)


def line_noise_numpy(resid: np.ndarray, line: np.ndarray, n_lines: int) -> np.ndarray:
    """`line_noise` in NumPy."""
    ok = np.isfinite(resid)
    q = np.minimum((resid[ok] / NOISE_BIN_M).astype(np.int64), NOISE_BINS - 1)
    hist = np.bincount(line[ok] * NOISE_BINS + q, minlength=n_lines * NOISE_BINS).reshape(n_lines, NOISE_BINS)
    cum = np.cumsum(hist, axis=1)                                # (L, B)
    total = cum[:, -1]
    med = (np.argmax(cum >= (total[:, None] + 1) // 2, axis=1) + 0.5) * NOISE_BIN_M
    have = total > 0
    fallback = float(np.median(med[have])) if have.any() else 0.0
    return np.where(have, med, fallback)


class RoadLineStep(NamedTuple):
    """The road-line step of Q entries (see the module docstring)."""

    step: np.ndarray        # (Q,) m, gamma of the better orientation (0 where the windows are not filled)
    road_after: np.ndarray  # (Q,) bool, the road (low) side lies after the entry
    se: np.ndarray          # (Q,) 1, standard error of the step per unit noise (sigma = 1)
    resid: np.ndarray       # (Q,) m, residual std of the before window's fit (NaN: too few points)
    grade: np.ndarray       # (Q,) 1, the road side's slope going towards the raised side


def road_line_step(sums: LineSums, w: SideWindows, cfg: FeatureConfig, outward_after: np.ndarray | None = None
                   ) -> RoadLineStep:
    """Both orientations of the road-line step at the entries of the side windows w.

    outward_after : optional (Q,) bool, the after window lies farther from the ego (mean |y|). A
        road falling to a gutter, seen from the crown side 1-2 m before it, reads as a step too,
        raised towards the ego; the ego road's curbs rise away from it, so a step that rises
        towards the ego counts inward_weight times its height when the orientations compete.
    """
    fb = side_fit(sums, w.b0, w.b1, cfg.road_slope_max)
    fa = side_fit(sums, w.a0, w.a1, cfg.road_slope_max)
    du = fa.mean_u - fb.mean_u                                  # (Q,) m, window centres apart
    up_after = fa.mean_z - (fb.mean_z + fb.beta * du)           # road before, raised after
    up_before = fb.mean_z - (fa.mean_z - fa.beta * du)          # road after, raised before
    # The road is the flatter side: a ring running down a smeared face must not take the face
    # for the road and read the (flat) road beyond as raised. Within road_flatter of each
    # other either side may be the road.
    sa, sb = np.abs(fa.beta), np.abs(fb.beta)
    up_after = np.where(sb <= sa + cfg.road_flatter, up_after, -np.inf)
    up_before = np.where(sa <= sb + cfg.road_flatter, up_before, -np.inf)
    if outward_after is not None and cfg.inward_weight != 1:
        up_after = np.where(outward_after | (up_after < 0), up_after, cfg.inward_weight * up_after)
        up_before = np.where(~outward_after | (up_before < 0), up_before, cfg.inward_weight * up_before)
    road_after = up_before > up_after
    step = np.where(w.enough, np.maximum(up_after, up_before), 0.0)
    inv_n = 1.0 / fa.n + 1.0 / fb.n
    se = np.sqrt(inv_n + du * du / np.where(road_after, fa.suu, fb.suu))
    return RoadLineStep(step, road_after, se, fb.resid, np.where(road_after, -fa.beta, fb.beta))


def step_limit(se: np.ndarray, noise: np.ndarray, rng_m: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """(Q,) m, the lower limit of the step: the fixed floor, the noise term and the range term.

        limit = max(height_min, step_t * sigma_line * se) + height_min_per_m * (range - height_min_from)+

    se (Q,) the step's standard error per unit noise, noise (Q,) m the line's sigma, rng_m (Q,) m
    horizontal range.
    """
    lim = np.maximum(cfg.height_min, cfg.step_t * noise * se)
    if cfg.height_min_per_m > 0:
        lim = lim + cfg.height_min_per_m * np.maximum(rng_m - cfg.height_min_from, 0.0)
    return lim


def levels_off(sums: LineSums, edges, w: SideWindows, pos: np.ndarray, road_after: np.ndarray,
               grade: np.ndarray, step: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """(Q,) bool: beyond the raised side window the surface stops rising (a curb rises once).

    A road whose grade increases (a San Francisco street turning uphill) reads as a step above
    the road line too, but it keeps climbing: one window farther out, the raised side stands
    higher again by the new grade times the window spacing. A curb's raised side (a sidewalk,
    a median) runs on at most at the road's own rise:

        (mean z_outer - mean z_raised) - max(grade, 0) |mean u_outer - mean u_raised| <= level_ratio * step

    An outer window with fewer than min_side_points passes only with level_needs_outer off.

    edges : line_windows.WindowEdges of the windows' entries; w their SideWindows; pos (Q,)
    positions among them; road_after, grade (1, towards the raised side), step (m): (Q,) each.
    """
    far = cfg.side_far
    wp = w.take(pos)
    # The raised side's window, and the one beyond it (as long, adjoining it).
    i0 = np.where(road_after, wp.b0, wp.a0)
    i1 = np.where(road_after, wp.b1, wp.a1)
    o0 = np.where(road_after, edges.at(-2 * far, pos), wp.a1)
    o1 = np.where(road_after, wp.b0, edges.at(2 * far, pos))
    n_in, n_out = np.maximum(i1 - i0, 1), np.maximum(o1 - o0, 1)
    z_in, z_out = window_sum(sums.cz, i0, i1) / n_in, window_sum(sums.cz, o0, o1) / n_out
    u_in, u_out = window_sum(sums.cu, i0, i1) / n_in, window_sum(sums.cu, o0, o1) / n_out
    excess = (z_out - z_in) - np.maximum(grade, 0.0) * np.abs(u_out - u_in)
    flat = excess <= cfg.level_ratio * step
    return np.where(o1 - o0 < cfg.min_side_points, not cfg.level_needs_outer, flat)


def raised_climbs(sums: LineSums, w: SideWindows, pos: np.ndarray, road_after: np.ndarray, grade: np.ndarray,
                  step: np.ndarray, ratio: float, cfg: FeatureConfig) -> np.ndarray:
    """(Q,) bool: the raised side window itself climbs, so the step is a ramp or a grade change.

    A road that steepens away from the road side (a ramp up to a driveway or into a car's shadow,
    a hill) stands above the road side's own line as a curb's raised side does, and more so the
    farther out it is measured. A curb's raised side (a sidewalk, a median) is nearly
    level: it falls towards the road or rises by a sidewalk's cross-slope (2 %). The raised
    window's own line, beta_R (slope away from the road, clipped as the road lines'), may climb
    over the window's length at most ratio times the step more than the road's grade does:

        (beta_R - max(grade, 0)) (side_far - side_near) <= ratio * step

    pos (Q,) positions among the windows w; road_after, grade (1, towards the raised side) and
    step (m): (Q,) each, of those positions.
    """
    wp = w.take(pos)
    i0, i1 = np.where(road_after, wp.b0, wp.a0), np.where(road_after, wp.b1, wp.a1)   # raised side window
    beta = side_fit(sums, i0, i1, cfg.road_slope_max).beta     # (Q,) 1, along the line
    rise = np.where(road_after, -beta, beta)                   # (Q,) 1, away from the road
    return (rise - np.maximum(grade, 0.0)) * (cfg.side_far - cfg.side_near) > ratio * step


def sides_cover(sums: LineSums, w: SideWindows, pos: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """(Q,) bool: both side windows of entries pos hold points over at least side_cover of their length.

    A ring that ends at a car's bumper (its lowest points often labelled road) shows a few raised
    points at the very end of a window: a step, but no surface beyond it. A curb's road and
    raised side (a sidewalk, a median) run on for a metre.
    """
    wp = w.take(pos)
    m = sums.u.shape[0]
    need = cfg.side_cover * (cfg.side_far - cfg.side_near)     # m
    span_b = sums.u[np.clip(wp.b1 - 1, 0, m - 1)] - sums.u[np.clip(wp.b0, 0, m - 1)]
    span_a = sums.u[np.clip(wp.a1 - 1, 0, m - 1)] - sums.u[np.clip(wp.a0, 0, m - 1)]
    return (span_b >= need) & (span_a >= need)
