"""Zhang et al. 2018 (IEEE T-ITS, road-segmentation-based curb detection) style detector.

From the published description: the ground is segmented from the geometry; the off-ground points
(obstacles) feed a *sliding beam* model: from launching points slid along the vehicle's heading,
beams in 1 deg sectors run to the nearest obstacle; toe-finding on the beam-length profile picks
the road segments (peaks between two toes), and the road region is the ground those beams cover.
Curb points are then searched on the scan rings inside the road region only (so curbs of parked
cars and walls are never candidates) by elevation features, and each side is fitted.

This baseline segments the road itself: it never reads the labels.

Reduced / assumed here:
- ground: one plane z = p0 + p1 x + p2 y fitted to the low points within 25 m by three rounds of
  least squares trimmed to the lowest surface; ground = within 0.3 m of it (the paper fits planes
  per region);
  obstacles = 0.3-3 m above it;
- launching points at x = -20, -10, 0, 10, 20 m on the ego's axis; beam profile and median filter
  are curbnet's `road_angles.beam_profile` (no road-extent cut); toes are scipy `find_peaks`
  bases of peaks at least 0.8 of the beam reach and 10 deg wide, as the seed's toe-finding;
- curb features: over +-5 points along a ring, elevation max - min in [0.04, 0.3] m, std > 0.01 m
  and a gradient (that range over the distance between the window's highest and lowest points)
  above 3 deg (the paper's elevation and gradient tests; our thresholds, set on one synthetic
  `straight` frame of seed 123, which is not in the evaluation set: a ring crosses a curb beside
  the ego at a grazing angle, so the gradient along the ring is small);
- left / right by the forward and rear road directions of the ego's own beam model; RANSAC
  quadratic (0.15 m residual) on the innermost candidates per side; no tracking.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import find_peaks

from ..stages.fitting import FitConfig
from ..stages.road_angles import RoadAnglesConfig, beam_profile, forward_rear, merge_angles
from ..stages.roi import RoiConfig, roi_mask
from ..scan import Scan
from .common import BaselineResult, Laps, RingWindows, fit_sides, baseline_fit


@dataclass
class ZhangConfig:
    roi: RoiConfig = field(default_factory=RoiConfig)
    ground_range: float = 25.0       # m, points used to fit the ground plane
    ground_tol: float = 0.3          # m, ground: within this of the plane
    obstacle_max: float = 3.0        # m above the plane; higher points (canopies) do not block
    launch_x: tuple = (-20.0, -10.0, 0.0, 10.0, 20.0)   # m, launching points on the ego's x axis
    beams: RoadAnglesConfig = field(default_factory=lambda: RoadAnglesConfig(road_extent=False))
    window: int = 5                  # points on each side along the ring
    dz_min: float = 0.04             # m, elevation max - min in the window
    dz_max: float = 0.3              # m
    z_std_min: float = 0.01          # m
    slope_min_deg: float = 3.0       # deg, height range over the distance between the window's highest and lowest point
    fitting: FitConfig = field(default_factory=baseline_fit)


def ground_plane(xyz: np.ndarray, valid: np.ndarray, cfg: ZhangConfig) -> np.ndarray:
    """(3,) plane (p0, p1, p2) of z = p0 + p1 x + p2 y, sensor frame: the road, by trimmed least squares."""
    p = xyz[valid & (np.hypot(xyz[..., 0], xyz[..., 1]) <= cfg.ground_range)].astype(np.float64)   # (N, 3) m
    if len(p) < 10:
        return np.array([-1.8, 0.0, 0.0])
    a = np.column_stack([np.ones(len(p)), p[:, 0], p[:, 1]])              # (N, 3)
    keep = p[:, 2] <= np.percentile(p[:, 2], 30)                          # the low points: ground
    coef = np.array([np.median(p[keep, 2]), 0.0, 0.0])
    # The road is the lowest wide surface: each round keeps points at most `above` over the plane
    # (sidewalks stand 0.1-0.25 m above the road and would tilt a symmetric fit) and 0.3 m under it.
    for above in (0.1, 0.05, 0.05):
        res = p[:, 2] - a @ coef
        keep = (res >= -0.3) & (res <= above)
        if keep.sum() >= 3:
            coef = np.linalg.lstsq(a[keep], p[keep, 2], rcond=None)[0]
    return coef


def road_sectors(prof: np.ndarray, cfg: RoadAnglesConfig) -> tuple[np.ndarray, np.ndarray]:
    """Toe-finding: (S,) bool open sectors of a road segment (between a peak's toes), (K,) centres deg."""
    n = prof.size
    tiled = np.concatenate([prof, prof, prof])
    peaks, props = find_peaks(tiled, height=cfg.open_fraction, prominence=cfg.min_prominence,
                              width=cfg.min_sector_deg / cfg.sector_deg, rel_height=1.0)
    keep = (peaks >= n) & (peaks < 2 * n)
    road = np.zeros(3 * n + 1, dtype=np.int64)     # difference array over the tiled sectors
    np.add.at(road, np.floor(props["left_ips"][keep]).astype(np.int64), 1)
    np.add.at(road, np.ceil(props["right_ips"][keep]).astype(np.int64) + 1, -1)
    # Between the toes, the open beams: a toe base can lie far out on a ragged profile.
    inside = np.cumsum(road[:-1]).reshape(3, n).any(axis=0) & (prof >= cfg.open_fraction)
    centres = ((peaks[keep] - n) + 0.5) * cfg.sector_deg % 360.0
    return inside, merge_angles(np.sort(centres), cfg.merge_deg)


def road_region(xyz: np.ndarray, ground: np.ndarray, obstacles: np.ndarray, cfg: ZhangConfig) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) bool ground cells covered by road beams from any launching point, and the ego's road angles."""
    bc = cfg.beams
    n_sec = int(round(360.0 / bc.sector_deg))
    region = np.zeros(ground.shape, dtype=bool)
    angles = np.zeros(0)
    g = xyz[ground].astype(np.float64)                                    # (G, 3) m
    for x0 in cfg.launch_x:   # a handful of launching points
        shifted = xyz - np.array([x0, 0.0, 0.0], np.float32)             # (H, W, 3) m, from the launching point
        prof = beam_profile(shifted, obstacles, bc)                       # (S,) normalized beam length
        inside, centres = road_sectors(prof, bc)
        if x0 == 0.0:
            angles = centres
        gx, gy = g[:, 0] - x0, g[:, 1]
        sec = np.minimum((np.degrees(np.arctan2(gy, gx)) % 360.0 / bc.sector_deg).astype(np.int64), n_sec - 1)
        reach = prof[sec] * bc.beam_range                                 # (G,) m, beam length there
        hit = inside[sec] & (np.hypot(gx, gy) <= reach)
        region.reshape(-1)[np.flatnonzero(ground)[hit]] = True
    return region, angles


def zhang_features(xyz: np.ndarray, region: np.ndarray, cfg: ZhangConfig) -> np.ndarray:
    """(H, W) bool curb candidates on the rings within the road region."""
    out = np.zeros(region.shape, dtype=bool)
    rw = RingWindows.build(xyz, region, cfg.window)
    if rw.flat.size == 0:
        return out
    zr, std = rw.z_range_std()
    # Gradient: the window's height range over the horizontal distance between its highest and
    # lowest point; a curb face rises steeply, a road's crown or noise over the window does not.
    z = np.where(rw.inside, rw.xyz[rw.nbr, 2], np.nan)                   # (M, 2k+1) m
    hi = rw.nbr[np.arange(z.shape[0]), np.nanargmax(z, axis=1)]
    lo = rw.nbr[np.arange(z.shape[0]), np.nanargmin(z, axis=1)]
    dxy = np.hypot(*(rw.xyz[hi, :2] - rw.xyz[lo, :2]).T)                 # (M,) m
    slope = np.degrees(np.arctan2(zr, np.maximum(dxy, 1e-3)))             # (M,) deg
    ok = (zr >= cfg.dz_min) & (zr <= cfg.dz_max) & (std > cfg.z_std_min) & (slope >= cfg.slope_min_deg)
    out.reshape(-1)[rw.flat[ok]] = True
    return out


class ZhangDetector:
    """Zhang et al. 2018 style detector (see the module docstring): needs no labels."""

    name = "Zhang 2018 style"

    def __init__(self, config: ZhangConfig | None = None):
        self.config = config or ZhangConfig()

    def reset(self) -> None:
        pass   # no state

    def process(self, scan: Scan) -> BaselineResult:
        cfg, t = self.config, Laps()
        roi = roi_mask(scan.xyz, scan.valid, cfg.roi)
        plane = ground_plane(scan.xyz, roi, cfg)
        height = scan.xyz[..., 2] - (plane[0] + plane[1] * scan.xyz[..., 0] + plane[2] * scan.xyz[..., 1])  # (H, W) m
        ground = roi & (np.abs(height) <= cfg.ground_tol)
        obstacles = roi & (height > cfg.ground_tol) & (height <= cfg.obstacle_max)
        t.lap("ground")
        region, angles = road_region(scan.xyz, ground, obstacles, cfg)
        forward, rear = forward_rear(angles)
        t.lap("road_segmentation")
        cand = zhang_features(scan.xyz, region, cfg)
        t.lap("features")
        left, right, _, _ = fit_sides(scan.xyz, cand, cfg.fitting, forward, rear)
        t.lap("fitting")
        return BaselineResult(cand, left, right, t.ms, cand, region)
