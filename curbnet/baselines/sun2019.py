"""Sun et al. 2019 style (IEEE Access, dedicated road boundary detection): height features with
horizontal and vertical continuity, the nearest boundary per side, a quadratic per side.

From the published description: on the ground (road) points, a ring point is a boundary
candidate where the height changes like a curb within a short window along the ring (elevation
difference and height deviation); *horizontal continuity*: the candidate's ring neighbours are
continuous (no range jump: gap below k * r * dtheta) and candidates come in runs along the ring,
as a curb crossing is several points wide; *vertical continuity*: a curb is seen by consecutive
rings, so a candidate needs another in an adjacent ring within a few columns. The road boundary
on each side is the candidate nearest to the vehicle, and each side is fitted by a robust
quadratic.

Reduced / assumed here:
- the on/off-road split uses the ground-truth labels (the paper segments the ground itself; the
  brief asks for a given road segmentation where the paper assumes one);
- window +-4 points, elevation difference (max - min) in [0.05, 0.35] m, std > 0.01 m, runs of at
  least 2 candidates along a ring, vertical continuity within 8 columns (curbnet's
  `features.vertical_continuity`); thresholds are this implementation's, not the paper's table;
- left / right by the sign of y (the paper has no road-angle stage); "nearest to the vehicle" is
  `fitting.innermost` per 2 m of x; the fit is curbnet's RANSAC quadratic with a 0.15 m residual;
- no tracking.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..stages.features import vertical_continuity
from ..stages.fitting import FitConfig
from ..stages.roi import RoiConfig, roi_mask, road_rows, split_on_off
from ..scan import Scan
from .common import BaselineResult, Laps, RingWindows, fit_sides, baseline_fit


@dataclass
class SunConfig:
    roi: RoiConfig = field(default_factory=RoiConfig)
    window: int = 4                 # points on each side along the ring
    dz_min: float = 0.05            # m, elevation difference (max - min) in the window
    dz_max: float = 0.35            # m
    z_std_min: float = 0.01         # m
    gap_k: float = 2.0              # horizontal continuity: ring gap < gap_k * r * dtheta
    min_run: int = 2                # horizontal continuity: candidates in a row along the ring
    vertical_cols: int = 8          # vertical continuity: a candidate in an adjacent ring within this
    fitting: FitConfig = field(default_factory=baseline_fit)


def sun_features(xyz: np.ndarray, on_road: np.ndarray, cfg: SunConfig) -> np.ndarray:
    """(H, W) bool boundary candidates among on-road cells (xyz (H, W, 3) m, sensor frame)."""
    out = np.zeros(on_road.shape, dtype=bool)
    rw = RingWindows.build(xyz, on_road, cfg.window)
    if rw.flat.size < 3:
        return out
    zr, std = rw.z_range_std()
    _, ratio = rw.neighbour_gaps(on_road.shape[1])
    cand = (zr >= cfg.dz_min) & (zr <= cfg.dz_max) & (std > cfg.z_std_min) & (ratio < cfg.gap_k).all(axis=1)
    # Horizontal continuity: runs of candidates along the ring (consecutive masked cells, same ring).
    w = on_road.shape[1]
    link = (rw.flat[1:] // w == rw.flat[:-1] // w) & cand[1:] & cand[:-1]   # (M-1,) bool
    start = cand & ~np.concatenate([[False], link])
    run_id = np.maximum(np.cumsum(start) - 1, 0)                            # (M,) run of each candidate
    length = np.bincount(run_id[cand], minlength=int(run_id.max()) + 1)     # (R,) candidates per run
    cand &= length[run_id] >= cfg.min_run
    out.reshape(-1)[rw.flat[cand]] = True
    rows = road_rows(on_road)
    out[rows] = vertical_continuity(out[rows], cfg.vertical_cols)
    return out


class SunDetector:
    """Sun et al. 2019 style detector (see the module docstring); ground-truth labels for on/off road."""

    name = "Sun 2019 style"

    def __init__(self, config: SunConfig | None = None):
        self.config = config or SunConfig()

    def reset(self) -> None:
        pass   # no state

    def process(self, scan: Scan) -> BaselineResult:
        cfg, t = self.config, Laps()
        roi = roi_mask(scan.xyz, scan.valid, cfg.roi)
        on_road, _ = split_on_off(scan.labels, roi)
        t.lap("split")
        cand = sun_features(scan.xyz, on_road, cfg)
        t.lap("features")
        left, right, _, _ = fit_sides(scan.xyz, cand, cfg.fitting, 0.0, 180.0)   # y > 0 left of the x axis
        t.lap("fitting")
        return BaselineResult(cand, left, right, t.ms, cand, on_road)
