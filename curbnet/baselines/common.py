"""What the baselines share: their result type, a +-k point window along the rings, and side fits.

Every baseline is a detector: `reset()` starts a sequence, `process(scan)` returns an object with
at least `curb` (H, W) bool, `left` / `right` (3,) fits and `timings` (stage -> ms); the
geometric detectors also carry `left_tracked` / `right_tracked` (NaN: no tracking).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..stages.fitting import NO_FIT, FitConfig, innermost, left_of, ransac_quadratic
from ..scan import Scan

# The baselines' own side-fit gates (0.15 m inliers; at least 30 of them over 4 m, reaching
# within 15 m of the ego and at least to 5 m behind it), independent of the detector's defaults.
BASELINE_FIT = dict(max_distance=0.15, min_inliers=30, min_extent=4.0, max_reach_gap=15.0, max_behind=5.0,
                    curvature_std=0.0005, slope_std=0.0)


def baseline_fit() -> FitConfig:
    """A FitConfig with the baselines' gates (BASELINE_FIT)."""
    return FitConfig(**BASELINE_FIT)


@dataclass
class BaselineResult:
    curb: np.ndarray                     # (H, W) bool, the curb points found
    left: np.ndarray                     # (3,) (a, b, c) of y = a x^2 + b x + c, sensor frame; NaN: no fit
    right: np.ndarray                    # (3,)
    timings: dict[str, float]            # stage -> ms
    candidates: np.ndarray | None = None  # (H, W) bool, feature points before any fit
    on_road: np.ndarray | None = None    # (H, W) bool, the road / ground the method searched
    left_tracked: np.ndarray = field(default_factory=lambda: NO_FIT.copy())   # (3,) NaN: no tracking
    right_tracked: np.ndarray = field(default_factory=lambda: NO_FIT.copy())


class Laps:
    """Stage timer: `lap("stage")` records the ms since the previous lap."""

    def __init__(self):
        self.ms: dict[str, float] = {}
        self.t = time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.ms[stage] = self.ms.get(stage, 0.0) + (now - self.t) * 1e3
        self.t = now


@dataclass
class RingWindows:
    """+-k point windows along the rings over the masked cells (row-major order, same ring only)."""

    flat: np.ndarray       # (M,) flat cell index
    xyz: np.ndarray        # (M, 3) float64 metres, sensor frame
    col: np.ndarray        # (M,) column
    nbr: np.ndarray        # (M, 2k+1) index into the M points of each window entry
    inside: np.ndarray     # (M, 2k+1) bool, the entry exists on the same ring

    @classmethod
    def build(cls, xyz: np.ndarray, mask: np.ndarray, k: int) -> "RingWindows":
        """xyz (H, W, 3) metres; mask (H, W) bool; k points on each side."""
        w = mask.shape[1]
        flat = np.flatnonzero(mask)
        m = flat.size
        row = flat // w
        j = np.arange(m)[:, None] + np.arange(-k, k + 1)[None]            # (M, 2k+1)
        jc = np.clip(j, 0, max(m - 1, 0))
        inside = (j >= 0) & (j < m) & (row[jc] == row[:, None]) if m else np.zeros((0, 2 * k + 1), bool)
        return cls(flat, xyz.reshape(-1, 3)[flat].astype(np.float64), flat % w, jc, inside)

    def z_range_std(self) -> tuple[np.ndarray, np.ndarray]:
        """(M,) m max - min of z, and (M,) m std of z, over each window."""
        z = self.xyz[self.nbr, 2]                                          # (M, 2k+1) m
        n = self.inside.sum(1)
        zr = np.where(self.inside, z, -np.inf).max(1) - np.where(self.inside, z, np.inf).min(1)
        mean = np.where(self.inside, z, 0).sum(1) / n
        std = np.sqrt(np.where(self.inside, (z - mean[:, None]) ** 2, 0).sum(1) / n)
        return zr, std

    def loam_smoothness(self) -> np.ndarray:
        """(M,) LOAM curvature |sum_j (X_j - X_i)| / (n |X_i|) over the window (Zhang & Singh 2014)."""
        d = np.where(self.inside[..., None], self.xyz[self.nbr] - self.xyz[:, None], 0).sum(1)   # (M, 3) m
        n = np.maximum(self.inside.sum(1) - 1, 1)
        return np.linalg.norm(d, axis=1) / (n * np.maximum(np.linalg.norm(self.xyz, axis=1), 1e-3))

    def neighbour_gaps(self, width: int) -> tuple[np.ndarray, np.ndarray]:
        """(M,) m XY gap to the previous and to the next point on the ring (inf at ring ends), and
        (M, 2) the same gaps divided by their column distance times r * dtheta (1 = adjacent columns)."""
        k = self.nbr.shape[1] // 2
        gaps, ratio = [], []
        r = np.hypot(self.xyz[:, 0], self.xyz[:, 1])                       # (M,) m
        for off in (k - 1, k + 1):
            o = self.nbr[:, off]
            ok = self.inside[:, off]
            g = np.where(ok, np.hypot(*(self.xyz[o, :2] - self.xyz[:, :2]).T), np.inf)
            dcol = np.maximum(np.abs(self.col[o] - self.col), 1)
            gaps.append(g)
            ratio.append(g / (np.maximum(r, r[o]) * 2 * np.pi / width * dcol))
        return np.stack(gaps, 1), np.stack(ratio, 1)


def fit_sides(xyz: np.ndarray, cand: np.ndarray, cfg: FitConfig, forward: float = 0.0, rear: float = 180.0,
              keep_innermost: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """RANSAC y = a x^2 + b x + c per side of the candidate cells.

    xyz (H, W, 3) metres, sensor frame; cand (H, W) bool; forward / rear road directions (deg)
    split left from right. Returns left, right (3,) fits and their (H, W) bool inlier cells.
    """
    pts = xyz[cand].astype(np.float64)                                      # (M, 3) m
    is_left = left_of(pts[:, :2], forward, rear)
    near = (np.abs(pts[:, 1]) <= cfg.max_lateral) & (pts[:, 0] >= cfg.min_x)
    out = []
    for mask in (is_left & near, ~is_left & near):
        if keep_innermost:
            mask[mask] = innermost(pts[mask, :2], cfg)
        coef, inl = ransac_quadratic(pts[mask, :2], cfg)
        sel = np.zeros(pts.shape[0], dtype=bool)
        sel[np.flatnonzero(mask)[inl]] = True
        img = np.zeros(cand.shape, dtype=bool)
        img[cand] = sel
        out.append((coef, img))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def score_detection(scan: Scan, predictor, threshold: float, fitting: FitConfig, stage: str) -> BaselineResult:
    """A learned detector's frame: curb = the predictor's curb score >= threshold, then a fit per side.

    predictor.predict(scan) -> (labels, (H, W) curb probability); `stage` names the network's timing.
    """
    t = Laps()
    _, score = predictor.predict(scan)                       # (H, W) float32 curb probability
    t.lap(stage)
    curb = (score >= threshold) & scan.valid                 # (H, W) bool
    left, right, _, _ = fit_sides(scan.xyz, curb, fitting)
    t.lap("fitting")
    return BaselineResult(curb, left, right, t.ms, curb, None)
