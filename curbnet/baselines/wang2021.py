"""Wang et al. 2021 style curb detection: +-5 point ring features, a beam-model road angle, RANSAC.

From the published description (as summarized in curbnet issue 6):
- features over a +-5 point window along each ring, on the on-road points: height max - min in
  [0.02, 0.5] m and std of z > 0.01 m; LOAM smoothness > 0.001; horizontal gap to the ring
  neighbours < 2 * r * dtheta (continuity);
- road angle from a beam model: 1 deg sectors, beam length to the nearest off-road point,
  normalized (min/max range ratio), 7-sector median filter; the forward and rear road directions
  split the candidates into left and right;
- one RANSAC quadratic per side with a 0.15 m residual; no tracking, no candidate queue.

Reduced / assumed here:
- the on/off-road split uses the ground-truth labels (the paper assumes a road segmentation);
- the beam profile is normalized by the beam reach (30 m), not by each frame's longest beam,
  and toe-finding is curbnet's `road_angles` (same code as the seed, median 7, no road-extent cut);
- the gap limit scales with the column distance of the two neighbours (a dropped return between
  them is not a discontinuity), as the seed does;
- the fit keeps the innermost candidates per 2 m of x (`fitting.innermost`) like the seed, so a
  sidewalk's back edge does not win RANSAC; min_inliers / extent / plausibility as the seed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..stages.fitting import FitConfig
from ..stages.road_angles import RoadAnglesConfig, forward_rear, road_angles
from ..stages.roi import RoiConfig, roi_mask, split_on_off
from ..scan import Scan
from .common import BaselineResult, Laps, RingWindows, fit_sides, baseline_fit


@dataclass
class WangConfig:
    roi: RoiConfig = field(default_factory=RoiConfig)
    window: int = 5                  # points on each side along the ring
    z_range_min: float = 0.02        # m, height max - min in the window, lower limit
    z_range_max: float = 0.5         # m, upper limit
    z_std_min: float = 0.01          # m
    smoothness_min: float = 0.001    # 1, LOAM curvature
    gap_k: float = 2.0               # ring gap < gap_k * r * dtheta
    road_angles: RoadAnglesConfig = field(default_factory=lambda: RoadAnglesConfig(median_size=7, road_extent=False))
    fitting: FitConfig = field(default_factory=baseline_fit)


def wang_features(xyz: np.ndarray, on_road: np.ndarray, cfg: WangConfig) -> np.ndarray:
    """(H, W) bool curb feature cells among the on-road cells (xyz (H, W, 3) m, sensor frame)."""
    rw = RingWindows.build(xyz, on_road, cfg.window)
    out = np.zeros(on_road.shape, dtype=bool)
    if rw.flat.size == 0:
        return out
    zr, std = rw.z_range_std()
    smooth = rw.loam_smoothness()
    _, ratio = rw.neighbour_gaps(on_road.shape[1])
    cont = (ratio < cfg.gap_k).all(axis=1)       # both ring neighbours near (ring ends count as far)
    ok = (zr >= cfg.z_range_min) & (zr <= cfg.z_range_max) & (std > cfg.z_std_min)
    ok &= (smooth > cfg.smoothness_min) & cont
    out.reshape(-1)[rw.flat[ok]] = True
    return out


class WangDetector:
    """Wang et al. 2021 style detector (see the module docstring); ground-truth labels for on/off road."""

    name = "Wang 2021 style"

    def __init__(self, config: WangConfig | None = None):
        self.config = config or WangConfig()

    def reset(self) -> None:
        pass   # no state: no tracking, no queue

    def process(self, scan: Scan) -> BaselineResult:
        cfg, t = self.config, Laps()
        roi = roi_mask(scan.xyz, scan.valid, cfg.roi)
        on_road, off_road = split_on_off(scan.labels, roi)
        t.lap("split")
        blocking = off_road & (scan.xyz[..., 2] >= cfg.road_angles.min_height)
        angles = road_angles(scan.xyz, blocking, cfg.road_angles)   # (K,) deg; no road-extent cut
        forward, rear = forward_rear(angles)
        t.lap("road_angles")
        cand = wang_features(scan.xyz, on_road, cfg)
        t.lap("features")
        left, right, _, _ = fit_sides(scan.xyz, cand, cfg.fitting, forward, rear)
        t.lap("fitting")
        return BaselineResult(cand, left, right, t.ms, cand, on_road)
