"""Curb scores: point-level accuracy / precision / recall / F1, tolerance precision / recall at tau
metres, lateral drift of curves against true curb lines, curve smoothness, and runtime per stage.

Point level counts exact cells. Tolerance scores forgive a detection that lands beside the truth:
a detected point is correct if a truth point lies within tau horizontally (XY, sensor frame), and
a truth point is found if a detected point lies within tau of it (CurbNet's protocol, at
TOLERANCES_M). Counts add over frames, so a sequence is scored by summing `*_counts` (or feeding a
`ScoreBoard`) and calling `scores()` once.

Curves are y = a x^2 + b x + c in the sensor frame (x forward, y left, metres). Drift samples
|dy| between a curve and a true curb polyline over x = 0-30 m ahead. Smoothness, along x:
the rate of change of the slope |d(dy/dx)/dx| (1/m) and the change of the tangent angle between
consecutive samples |theta_{i+1} - theta_i|, theta_i = atan2(dy_i, dx_i) (deg per metre); both
are 0 on a straight line. Temporal jitter compares a curve with the previous frame's, moved into
the current frame by the poses: what a Kalman filter smooths.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

TOLERANCES_M = (0.05, 0.10, 0.15, 0.20, 0.30)   # m, CurbNet's tolerance levels
DRIFT_X = np.arange(0.0, 30.0 + 1e-9, 0.5)        # (61,) m ahead, where drift and smoothness are sampled
SCORED_RANGE_M = 30.0                             # m, horizontal: cells farther away are not scored
                                                  # (the curb truth's range, truth.CurbTruthRule.max_range_m)


def scored_cells(xyz: np.ndarray, valid: np.ndarray, max_range_m: float = SCORED_RANGE_M) -> np.ndarray:
    """(H, W) bool, the cells a score counts: valid returns within max_range_m (horizontal) of the sensor.

    xyz : (H, W, 3) metres, sensor frame; valid : (H, W) bool
    """
    return valid & (np.hypot(xyz[..., 0], xyz[..., 1]) <= max_range_m)


@dataclass
class CurbCounts:
    tp: int = 0              # cells detected and true
    fp: int = 0              # detected, not true
    fn: int = 0              # true, not detected
    pred_near: int = 0       # detected cells within tau of a true one
    pred_total: int = 0      # detected cells
    truth_near: int = 0      # true cells within tau of a detected one
    truth_total: int = 0     # true cells
    tn: int = 0              # valid cells neither detected nor true

    def __iadd__(self, other: "CurbCounts") -> "CurbCounts":
        for k in self.__dataclass_fields__:
            setattr(self, k, getattr(self, k) + getattr(other, k))
        return self

    def scores(self) -> dict[str, float]:
        """accuracy, precision, recall, f1 (point level) and tol_precision, tol_recall; NaN where undefined."""
        p, r = _ratio(self.tp, self.tp + self.fp), _ratio(self.tp, self.tp + self.fn)
        f1 = 2 * p * r / (p + r) if p + r > 0 else float("nan")
        return {"accuracy": _ratio(self.tp + self.tn, self.tp + self.tn + self.fp + self.fn),
                "precision": p, "recall": r, "f1": f1,
                "tol_precision": _ratio(self.pred_near, self.pred_total),
                "tol_recall": _ratio(self.truth_near, self.truth_total)}


def _ratio(a: float, b: float) -> float:
    return a / b if b else float("nan")


def _near_counts(p_xy: np.ndarray, t_xy: np.ndarray, taus) -> tuple[np.ndarray, np.ndarray]:
    """(T,) detected points within tau of a truth point, (T,) truth points within tau of a detection."""
    taus = np.asarray(taus, dtype=np.float64)
    if not (len(p_xy) and len(t_xy)):
        return np.zeros(taus.size, np.int64), np.zeros(taus.size, np.int64)
    dp = cKDTree(t_xy).query(p_xy, distance_upper_bound=taus.max())[0]    # (n_pred,) m, inf beyond
    dt = cKDTree(p_xy).query(t_xy, distance_upper_bound=taus.max())[0]    # (n_truth,) m
    return (dp[None] <= taus[:, None]).sum(1), (dt[None] <= taus[:, None]).sum(1)


def curb_counts(pred: np.ndarray, truth: np.ndarray, xyz: np.ndarray, valid: np.ndarray,
                tau: float = 0.15) -> CurbCounts:
    """Counts of one frame.

    Parameters
    ----------
    pred, truth : (H, W) bool curb cells
    xyz : (H, W, 3) float metres, sensor frame
    valid : (H, W) bool; invalid cells never count (pass valid & in-range to score a range)
    tau : metres, horizontal tolerance
    """
    pred, truth = pred & valid, truth & valid
    tp = int((pred & truth).sum())
    c = CurbCounts(tp, int(pred.sum()) - tp, int(truth.sum()) - tp)
    c.tn = int(valid.sum()) - c.tp - c.fp - c.fn
    p_xy, t_xy = xyz[pred][:, :2].astype(np.float64), xyz[truth][:, :2].astype(np.float64)  # (n, 2) m
    c.pred_total, c.truth_total = len(p_xy), len(t_xy)
    pn, tn = _near_counts(p_xy, t_xy, [tau])
    c.pred_near, c.truth_near = int(pn[0]), int(tn[0])
    return c


@dataclass
class ScoreBoard:
    """Point and multi-tolerance counts over frames; `add` one frame, `scores()` at the end."""

    taus: tuple = TOLERANCES_M
    counts: CurbCounts = field(default_factory=CurbCounts)
    pred_near: np.ndarray = field(init=False)    # (T,) detected points within each tau of a true one
    truth_near: np.ndarray = field(init=False)   # (T,) true points within each tau of a detection
    frames: int = 0

    def __post_init__(self):
        self.pred_near = np.zeros(len(self.taus), np.int64)
        self.truth_near = np.zeros(len(self.taus), np.int64)

    def add(self, pred: np.ndarray, truth: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        """One frame: (H, W) bool pred / truth, (H, W, 3) metres sensor frame, (H, W) bool cells scored."""
        pred, truth = pred & valid, truth & valid
        tp = int((pred & truth).sum())
        c = CurbCounts(tp, int(pred.sum()) - tp, int(truth.sum()) - tp)
        c.tn = int(valid.sum()) - c.tp - c.fp - c.fn
        pn, tn = _near_counts(xyz[pred][:, :2].astype(np.float64), xyz[truth][:, :2].astype(np.float64), self.taus)
        c.pred_total, c.truth_total = int(pred.sum()), int(truth.sum())
        i15 = int(np.argmin(np.abs(np.asarray(self.taus) - 0.15)))
        c.pred_near, c.truth_near = int(pn[i15]), int(tn[i15])
        self.counts += c
        self.pred_near += pn
        self.truth_near += tn
        self.frames += 1

    def scores(self) -> dict[str, float]:
        """accuracy, precision, recall, f1, tol_precision / tol_recall (0.15 m) and tol_p@T / tol_r@T per tau."""
        out = self.counts.scores()
        for t, pn, tn in zip(self.taus, self.pred_near, self.truth_near):
            out[f"tol_p@{t:.2f}"] = _ratio(int(pn), self.counts.pred_total)
            out[f"tol_r@{t:.2f}"] = _ratio(int(tn), self.counts.truth_total)
        out["truth_points"], out["pred_points"], out["frames"] = self.counts.truth_total, self.counts.pred_total, self.frames
        return out


def polyline_y(segments: list[np.ndarray], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """y of true curb polylines at x: (X,) m and (X,) bool covered.

    segments : list of (k, 2) sensor-frame xy polylines (SimTruth.segments(side)); each is used
        over its leading run of increasing x, where y is a function of x
    """
    y = np.zeros(x.shape)
    ok = np.zeros(x.shape, dtype=bool)
    for seg in segments:   # a handful of segments per side
        if len(seg) < 2:
            continue
        inc = np.diff(seg[:, 0]) > 0
        run = len(seg) if inc.all() else int(np.argmin(inc)) + 1   # leading monotonic run
        sx, sy = seg[:run, 0], seg[:run, 1]
        if run < 2:
            continue
        inside = (x >= sx[0]) & (x <= sx[-1]) & ~ok
        y[inside] = np.interp(x[inside], sx, sy)
        ok |= inside
    return y, ok


def lateral_drift(coef: np.ndarray, segments: list[np.ndarray], x: np.ndarray = DRIFT_X) -> np.ndarray:
    """(X,) m |y_curve(x) - y_true(x)| at the sample x; NaN where the truth has no curb or no curve.

    coef : (3,) (a, b, c) of y = a x^2 + b x + c, sensor frame; NaN when there is no fit
    """
    out = np.full(x.shape, np.nan)
    if not np.isfinite(coef).all():
        return out
    y_true, ok = polyline_y(segments, x)
    out[ok] = np.abs(np.polyval(coef, x[ok]) - y_true[ok])
    return out


def drift_summary(samples: np.ndarray) -> dict[str, float]:
    """mean and max of (F, X) |dy| samples (NaN ignored), and the share of frames with any sample."""
    finite = np.isfinite(samples)
    if not finite.any():
        return {"mean": float("nan"), "max": float("nan"), "coverage": 0.0}
    return {"mean": float(np.nanmean(samples)), "max": float(np.nanmax(samples)),
            "coverage": float(finite.any(axis=1).mean())}


def curve_xy(coef: np.ndarray, x: np.ndarray = DRIFT_X) -> np.ndarray:
    """(X, 2) m samples of y = a x^2 + b x + c at x (NaN y without a fit)."""
    y = np.polyval(coef, x) if np.isfinite(coef).all() else np.full(x.shape, np.nan)
    return np.column_stack([x, y])


def slope_rate(xy: np.ndarray) -> np.ndarray:
    """(K-2,) 1/m |d(dy/dx)/dx| of a polyline by finite differences (2|a| for a quadratic; 0 when straight)."""
    dx, dy = np.diff(xy[:, 0]), np.diff(xy[:, 1])
    slope = dy / dx                                            # (K-1,) 1
    mid = 0.5 * (xy[1:, 0] + xy[:-1, 0])                       # (K-1,) m
    return np.abs(np.diff(slope) / np.diff(mid))


def tangent_angle_change(xy: np.ndarray) -> np.ndarray:
    """(K-2,) deg/m |theta_{i+1} - theta_i| / ds of a polyline, theta_i = atan2(dy_i, dx_i) per segment."""
    d = np.diff(xy, axis=0)                                    # (K-1, 2) m
    theta = np.degrees(np.arctan2(d[:, 1], d[:, 0]))           # (K-1,) deg, tangent angle per segment
    dth = (np.diff(theta) + 180.0) % 360.0 - 180.0             # (K-2,) deg, wrapped
    ds = 0.5 * (np.hypot(d[1:, 0], d[1:, 1]) + np.hypot(d[:-1, 0], d[:-1, 1]))
    return np.abs(dth) / ds


def curve_jitter(coef: np.ndarray, pose: np.ndarray, prev_coef: np.ndarray, prev_pose: np.ndarray,
                 x: np.ndarray = DRIFT_X) -> np.ndarray:
    """(X,) m |y_now(x) - y_prev(x)|: the previous frame's curve moved into this frame by the poses.

    pose, prev_pose : (4, 4) sensor -> world; NaN where either curve is missing or does not reach x.
    """
    out = np.full(x.shape, np.nan)
    if not (np.isfinite(coef).all() and np.isfinite(prev_coef).all()):
        return out
    xp = np.linspace(x[0] - 10.0, x[-1] + 10.0, 4 * x.size)    # (K,) m, previous frame, wide enough for the motion
    pts = np.column_stack([xp, np.polyval(prev_coef, xp), np.zeros_like(xp), np.ones_like(xp)])
    moved = pts @ (np.linalg.inv(pose) @ prev_pose).T          # (K, 4) in the current sensor frame
    y_prev, ok = polyline_y([moved[:, :2]], x)
    out[ok] = np.abs(np.polyval(coef, x[ok]) - y_prev[ok])
    return out


def stage_ms(timings: list[dict[str, float]]) -> dict[str, float]:
    """Median ms per stage over frames, plus `total` (the median of per-frame sums)."""
    if not timings:
        return {"total": float("nan")}
    stages = list(dict.fromkeys(k for t in timings for k in t))
    out = {k: float(np.median([t.get(k, 0.0) for t in timings])) for k in stages}
    out["total"] = float(np.median([sum(t.values()) for t in timings]))
    return out
