"""Stage 8: constant-velocity Kalman tracking of each side's curb polynomial (filterpy).

State per side: (a, b, c, da/dt, db/dt, dc/dt); the measurement is the frame's RANSAC fit
(a, b, c). Q and R are diagonal, so the filter runs c (the lateral drift) and a, b (the
curvature) as independent constant-velocity blocks, as the paper does. Tracking pauses when
more road segments lie ahead than behind (an intersection is coming: the ego road's curbs end)
and starts afresh from the next fits once the ego is through.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from ..config import require, require_non_negative, require_positive

log = logging.getLogger(__name__)
NOT_TRACKING = np.full(3, np.nan)

IDLE, TRACKING, PAUSED = "idle", "tracking", "paused"   # tracker states


@dataclass
class TrackConfig:
    dt: float = 0.1                              # s, nominal frame period
    meas_std: tuple = (0.0005, 0.005, 0.03)      # (1/m, 1, m), measurement noise of a, b, c
    accel_std: tuple = (0.005, 0.1, 1.0)         # (1/m/s, 1/s, m/s) per sqrt(s), process noise of a, b, c
    init_std: tuple = (0.002, 0.02, 0.1)          # initial state std of a, b, c; rates start at 0
    gate_m: float = 0.5                          # m, a fit farther than this from the prediction (max |dy|
                                                 # over 0..gate_x ahead) is an outlier
    gate_x: float = 20.0                         # m, ahead of the ego over which the gate compares curves
    max_misses: int = 3                          # frames without a usable fit before the side is dropped...
    max_coast: int = 10                          # ...or, while this frame's candidates still lie on the
                                                 # predicted curve (`support`), this many (a curb glimpsed
                                                 # between parked cars keeps its track)
    confidence_m: float = 0.15                   # m, the side confidence is the chance of being within this
    pause_after: int = 3                         # frames in a row with more roads ahead than behind: pause
    resume_after: int = 2                        # frames in a row without: resume

    def check(self) -> None:
        require_positive(self, "tracking", "meas_std", "init_std", "gate_m", "gate_x", "pause_after", "resume_after")
        require_non_negative(self, "tracking", "accel_std", "max_misses", "max_coast")
        require(self.dt > 0 and len(self.meas_std) == 3 and len(self.accel_std) == 3 and len(self.init_std) == 3, "tracking",
                "dt > 0 s; meas_std, accel_std, init_std have 3 entries (a, b, c)")


def moved_curve(coef: np.ndarray, T: np.ndarray, gate_x: float) -> np.ndarray:
    """(3,) (a, b, c) of the curve y = a x^2 + b x + c after the (4, 4) rigid motion T, refitted
    over x = -gate_x .. 1.5 gate_x of the previous frame. The reference `moved_curves` (what the
    tracker calls) is tested against."""
    xs = np.linspace(-gate_x, 1.5 * gate_x, 9)                                   # (9,) m, previous frame
    pts = np.stack([xs, np.polyval(coef, xs), np.zeros_like(xs)], axis=1)
    moved = pts @ T[:3, :3].T + T[:3, 3]                                          # (9, 3) m, current frame
    return np.polyfit(moved[:, 0], moved[:, 1], 2)


def moved_curves(coefs: np.ndarray, T: np.ndarray, gate_x: float) -> np.ndarray:
    """(K, 3) `moved_curve` of K curves (K, 3) at once, to the bit (tests/stages/test_tracking.py).

    The curve and its six central-difference neighbours move together every frame: one call of
    np.polyfit each took 90 us (its checks, np.vander, the wrapper of np.linalg.lstsq), 1.3 ms a
    frame for two tracked sides. Here the samples, the motion and polyfit's scaled design are
    built for all K in one pass, with polyfit's own operations (x^2 as x * x, the column scale as
    the root of the summed squares, rcond as len(x) * eps), and only np.linalg.lstsq runs per curve.
    """
    coefs = np.asarray(coefs, dtype=np.float64)
    k = coefs.shape[0]
    xs = np.linspace(-gate_x, 1.5 * gate_x, 9)                                   # (9,) m, previous frame
    y = np.zeros((k, xs.size))
    for j in range(coefs.shape[1]):                                               # np.polyval's Horner steps
        y = y * xs + coefs[:, j:j + 1]
    pts = np.zeros((k, xs.size, 3))                                               # (K, 9, 3) m, previous frame
    pts[:, :, 0] = xs
    pts[:, :, 1] = y
    moved = pts @ T[:3, :3].T + T[:3, 3]                                          # (K, 9, 3) m, current frame
    x = moved[:, :, 0] + 0.0
    lhs = np.empty((k, xs.size, 3))                                               # np.vander(x, 3) per curve
    lhs[:, :, 2] = 1
    lhs[:, :, 1] = x
    lhs[:, :, 0] = x * x
    scale = np.sqrt((lhs * lhs).sum(axis=1))                                      # (K, 3) polyfit's column scale
    lhs /= scale[:, None, :]
    rcond = xs.size * np.finfo(np.float64).eps
    out = np.empty((k, 3))
    for i in range(k):
        out[i] = np.linalg.lstsq(lhs[i], moved[i, :, 1], rcond)[0]
    out /= scale
    return out


def lateral_std(coef_cov: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(X,) m, the std of y = a x^2 + b x + c at x from the (3, 3) covariance of (a, b, c)."""
    v = np.stack([x * x, x, np.ones_like(x)], axis=1)                             # (X, 3)
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", v, coef_cov, v), 0.0))


def confidence(coef_cov: np.ndarray, tol: float, x: np.ndarray) -> float:
    """In [0, 1]: the chance the curve lies within +-tol m of its estimate, at the least certain of
    the x (Gaussian, from the (3, 3) covariance); 0 when the covariance is NaN (not tracked)."""
    if not np.isfinite(coef_cov).all():
        return 0.0
    from math import erf, sqrt
    sd = float(lateral_std(coef_cov, x).max())
    return erf(tol / (sqrt(2.0) * sd)) if sd > 0 else 1.0


class SideTrack:
    """One side's Kalman filter; `step(fit)` with (3,) fit, NaN when the frame gave none."""

    def __init__(self, cfg: TrackConfig):
        self.cfg = cfg
        self.kf: KalmanFilter | None = None
        self.misses = 0        # frames in a row without a fit
        self.unsupported = 0   # of those, in a row without candidates on the predicted curve

    def _new_filter(self, z: np.ndarray, fit_cov: np.ndarray | None = None) -> KalmanFilter:
        cfg = self.cfg
        kf = KalmanFilter(dim_x=6, dim_z=3)
        kf.F = np.eye(6)
        kf.F[:3, 3:] = np.eye(3) * cfg.dt
        kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
        kf.R = np.diag(np.square(cfg.meas_std))
        q = np.square(cfg.accel_std)
        dt = cfg.dt  # discrete white-noise acceleration, per parameter
        kf.Q = np.block([[np.diag(q) * dt ** 3 / 3, np.diag(q) * dt ** 2 / 2],
                         [np.diag(q) * dt ** 2 / 2, np.diag(q) * dt]])
        kf.P = np.diag(np.concatenate([np.square(cfg.init_std), q]))
        if fit_cov is not None and np.isfinite(fit_cov).all():
            kf.P[:3, :3] += fit_cov             # a first fit from a short stretch starts uncertain
        kf.x = np.concatenate([z, np.zeros(3)]).reshape(6, 1)   # column vector, filterpy's shape
        return kf

    def reset(self) -> None:
        self.kf, self.misses, self.unsupported = None, 0, 0

    def covariance(self) -> np.ndarray:
        """(3, 3) covariance of the tracked (a, b, c) (units 1/m, 1, m squared and crossed); NaN when not tracked."""
        if self.kf is None:
            return np.full((3, 3), np.nan)
        return np.array(self.kf.P[:3, :3], dtype=float)

    def move(self, T: np.ndarray) -> None:
        """Carry the tracked curve into the next sensor frame by the (4, 4) rigid motion T
        (previous frame -> current frame): a heading change otherwise swings the curve by tens of
        centimetres at 20 m per frame, which the constant-velocity model cannot follow."""
        if self.kf is None:
            return
        coef = self.kf.x[:3, 0].copy()
        # The covariance goes through the same map (its Jacobian, by central differences): a
        # turn rotates the uncertainty of the slope into the offset ahead. The curve and its six
        # neighbours coef +- h e_k move in one call.
        steps = (1e-5, 1e-4, 1e-3)                                                # h per coefficient a, b, c
        curves = [coef]                                                           # coef, then coef + d, coef - d per k
        for k, h in enumerate(steps):
            d = np.zeros(3)
            d[k] = h
            curves += [coef + d, coef - d]
        moved = moved_curves(np.array(curves), T, self.cfg.gate_x)                # (7, 3)
        new = moved[0]
        J = np.zeros((3, 3))
        for k, h in enumerate(steps):
            J[:, k] = (moved[1 + 2 * k] - moved[2 + 2 * k]) / (2 * h)
        self.kf.x[:3, 0] = new
        G = np.eye(6)
        G[:3, :3] = J
        self.kf.P = G @ self.kf.P @ G.T

    def step(self, fit: np.ndarray, supported: bool = False, fit_cov: np.ndarray | None = None,
             span: np.ndarray | None = None) -> np.ndarray:
        """Advance one frame; returns the tracked (a, b, c), NaN when the side is not tracked.

        supported: without a fit, this frame still has curb candidates on the predicted curve, too
        few for a fit of their own; the side then coasts up to max_coast frames instead of max_misses.
        fit_cov: optional (3, 3) covariance of the fit (`fitting.fit_covariance`), added to the
            measurement noise: a fit from a short stretch or from behind the ego pins its slope
            poorly, and the track's covariance (and confidence) ahead then says so.
        span: optional (2,) m, the fit's support (x range); the gate compares fit and prediction
            there (a fit from behind is not judged by its extrapolation ahead), else over 0..gate_x.
        """
        have = bool(np.isfinite(fit).all())
        R = None
        if have and fit_cov is not None and np.isfinite(fit_cov).all():
            R = np.diag(np.square(self.cfg.meas_std)) + fit_cov
        if self.kf is None:
            if not have:
                return NOT_TRACKING.copy()
            self.kf, self.misses, self.unsupported = self._new_filter(np.asarray(fit, float), fit_cov), 0, 0
            return np.asarray(fit, float).copy()
        self.kf.predict()
        lo, hi = (0.0, self.cfg.gate_x)
        if span is not None and np.isfinite(span).all():
            lo, hi = max(float(span[0]), -self.cfg.gate_x), min(float(span[1]), self.cfg.gate_x)
            if hi < lo:
                lo, hi = float(span[0]), float(span[1])
        xs = np.linspace(lo, hi, 5)                               # (5,) m where the fit has data
        if have and np.abs(np.polyval(fit, xs) - np.polyval(self.kf.x[:3, 0], xs)).max() <= self.cfg.gate_m:
            self.kf.update(np.asarray(fit, float).reshape(3, 1), R=R)   # filterpy 2.0 wants (dim_z, 1)
            self.misses = self.unsupported = 0
        else:
            self.misses += 1
            # A fit that disagrees with the track is evidence against it, whatever lies on the curve.
            self.unsupported = 0 if supported and not have else self.unsupported + 1
            self.kf.x[3:] = 0.0   # coast without the rates: a lost curb must not run away
            if self.unsupported > self.cfg.max_misses or self.misses > self.cfg.max_coast:
                log.info("curb track lost after %d frames without a matching fit", self.misses)
                self.reset()
                if have:  # the fits that outvoted the track start the new one
                    self.kf = self._new_filter(np.asarray(fit, float), fit_cov)
                    return np.asarray(fit, float).copy()
                return NOT_TRACKING.copy()
        return self.kf.x[:3, 0].copy()


class CurbTracker:
    """Left and right tracks, paused at intersections (more road segments ahead than behind)."""

    def __init__(self, cfg: TrackConfig | None = None):
        self.cfg = cfg or TrackConfig()
        self.left, self.right = SideTrack(self.cfg), SideTrack(self.cfg)
        self.state = IDLE
        self.streak = 0   # frames in a row that disagree with the current paused / running mode

    def move(self, T: np.ndarray) -> None:
        """Carry both tracks into the current sensor frame by T (4, 4), previous -> current."""
        self.left.move(T)
        self.right.move(T)

    def reset(self) -> None:
        self.left.reset()
        self.right.reset()
        self.state = IDLE
        self.streak = 0

    def step(self, left_fit: np.ndarray, right_fit: np.ndarray, n_ahead: int, n_behind: int,
             supported: tuple[bool, bool] = (False, False), fit_cov: tuple = (None, None),
             span: tuple = (None, None)) -> tuple[np.ndarray, np.ndarray, str]:
        """Returns tracked left (3,), right (3,) and the state: idle, tracking or paused.

        supported, fit_cov, span: per side (left, right), see `SideTrack.step`."""
        # Hysteresis: one flickering frame of the beam model neither pauses nor resumes.
        crossing = n_ahead > n_behind
        self.streak = self.streak + 1 if crossing != (self.state == PAUSED) else 0
        if self.state != PAUSED and crossing and self.streak >= self.cfg.pause_after:
            log.info("intersection ahead (%d road segments ahead, %d behind): tracking paused", n_ahead, n_behind)
            self.left.reset()
            self.right.reset()
            self.state, self.streak = PAUSED, 0
        elif self.state == PAUSED and not crossing and self.streak >= self.cfg.resume_after:
            log.info("past the intersection: tracking resumes")
            self.state, self.streak = IDLE, 0
        if self.state == PAUSED:
            return NOT_TRACKING.copy(), NOT_TRACKING.copy(), self.state
        lt = self.left.step(left_fit, supported[0], fit_cov[0], span[0])
        rt = self.right.step(right_fit, supported[1], fit_cov[1], span[1])
        self.state = TRACKING if np.isfinite(lt).all() or np.isfinite(rt).all() else IDLE
        return lt, rt, self.state
