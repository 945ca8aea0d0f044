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
    pause_after: int = 3                         # frames in a row with more roads ahead than behind: pause
    resume_after: int = 2                        # frames in a row without: resume

    def check(self) -> None:
        require_positive(self, "tracking", "meas_std", "init_std", "gate_m", "gate_x", "pause_after", "resume_after")
        require_non_negative(self, "tracking", "accel_std", "max_misses", "max_coast")
        require(self.dt > 0 and len(self.meas_std) == 3 and len(self.accel_std) == 3 and len(self.init_std) == 3, "tracking",
                "dt > 0 s; meas_std, accel_std, init_std have 3 entries (a, b, c)")


class SideTrack:
    """One side's Kalman filter; `step(fit)` with (3,) fit, NaN when the frame gave none."""

    def __init__(self, cfg: TrackConfig):
        self.cfg = cfg
        self.kf: KalmanFilter | None = None
        self.misses = 0        # frames in a row without a fit
        self.unsupported = 0   # of those, in a row without candidates on the predicted curve

    def _new_filter(self, z: np.ndarray) -> KalmanFilter:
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
        xs = np.linspace(-self.cfg.gate_x, 1.5 * self.cfg.gate_x, 9)             # (9,) m, previous frame
        pts = np.stack([xs, np.polyval(self.kf.x[:3, 0], xs), np.zeros_like(xs)], axis=1)
        moved = pts @ T[:3, :3].T + T[:3, 3]                                      # (9, 3) m, current frame
        self.kf.x[:3, 0] = np.polyfit(moved[:, 0], moved[:, 1], 2)

    def step(self, fit: np.ndarray, supported: bool = False) -> np.ndarray:
        """Advance one frame; returns the tracked (a, b, c), NaN when the side is not tracked.

        supported: without a fit, this frame still has curb candidates on the predicted curve, too
        few for a fit of their own; the side then coasts up to max_coast frames instead of max_misses.
        """
        have = bool(np.isfinite(fit).all())
        if self.kf is None:
            if not have:
                return NOT_TRACKING.copy()
            self.kf, self.misses, self.unsupported = self._new_filter(np.asarray(fit, float)), 0, 0
            return np.asarray(fit, float).copy()
        self.kf.predict()
        xs = np.linspace(0.0, self.cfg.gate_x, 5)                 # (5,) m ahead
        if have and np.abs(np.polyval(fit, xs) - np.polyval(self.kf.x[:3, 0], xs)).max() <= self.cfg.gate_m:
            self.kf.update(np.asarray(fit, float).reshape(3, 1))  # filterpy 2.0 wants (dim_z, 1)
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
                    self.kf = self._new_filter(np.asarray(fit, float))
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
             supported: tuple[bool, bool] = (False, False)) -> tuple[np.ndarray, np.ndarray, str]:
        """Returns tracked left (3,), right (3,) and the state: idle, tracking or paused.

        supported: per side (left, right), see `SideTrack.step`."""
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
        lt, rt = self.left.step(left_fit, supported[0]), self.right.step(right_fit, supported[1])
        self.state = TRACKING if np.isfinite(lt).all() or np.isfinite(rt).all() else IDLE
        return lt, rt, self.state
