"""Stage 4: curb feature points from on-road cells, along the rings (and across them).

The on-road cells of the road rows, taken row by row, give each ring's points in azimuth order
with off-road cells skipped; taken column by column they give the points across the rings, where
a curb beside the ego (which the rings run parallel to) is crossed. Each line goes through the
height-step test (`height_step`: the paper's height difference, deviation and smoothness tests
on metric windows), whose peaks give the curb band and the curb's foot (`curb_foot`, the points
the fits use); ring candidates need vertical continuity (`ring_continuity`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import require
from .height_step import line_candidates
from .ring_continuity import sorted_search, step_jumps, vertical_continuity, vertical_continuity_xy
from .roi import road_rows

__all__ = ["FeatureConfig", "curb_features", "line_candidates", "sorted_search", "step_jumps",
           "vertical_continuity", "vertical_continuity_xy"]


@dataclass
class FeatureConfig:
    side_near: float = 0.1           # m, height windows start this far from the point...
    side_far: float = 1.2            # m, ...and end this far, on each side
    min_side_points: int = 2         # points needed in each height window
    height_min: float = 0.05         # m, |mean height after - before|, lower limit (a curb)
    height_max: float = 0.4          # m, upper limit (taller is a wall or a car)
    height_min_per_m: float = 0.004  # m per m of range beyond height_min_from, added to height_min...
    height_min_from: float = 10.0    # m, ...(far rings are sparse and noisy)
    band_m: float = 0.15             # m, cells within this arc of a height-step peak are curb
    window_m: float = 0.3            # m, half window for smoothness and height deviation
    smoothness_min: float = 0.0005   # 1, LOAM curvature lower limit (edge points are high)
    height_std_min: float = 0.01     # m, std of z over +-window_m, lower limit
    continuity_k: float = 2.0        # 1, ring gap < k * r * dtheta * columns apart (Wang 2021: 2)
    continuity_slack: float = 0.05   # m, added to the ring gap limit (range noise)
    column_gap_max: float = 1.5      # m, largest gap between adjacent rings in one column
    step_min: float = 0.05           # m, a run of ring gaps with net |dz| in [step_min, step_max]...
    step_max: float = 0.4            # m
    jump_max: float = 4.0            # m, ...and at most this long is a curb step, not an occlusion
    clean_windows: bool = False      # true: side windows may hold no occlusion gap (fewer false steps at cars)
    max_window_points: int = 96      # points, +-window_m windows are cut to this many (near the sensor)
    vertical_cols: int = 12          # columns, a ring candidate needs one in an adjacent ring within this
                                     # (used when vertical_m is 0)
    vertical_m: float = 2.5          # m, horizontal: a ring candidate needs one in an adjacent ring this
                                     # close (a ring meeting a curb at a shallow angle crosses it tens
                                     # of columns from the next ring's crossing)
    across_rings: bool = True        # also search along columns (curbs the rings run parallel to)
    detrended_step: bool = True      # the step model with a common slope (height_step.detrended_step)
    ramp_flat_ratio: float = 0.3     # 1, a ramp-like step needs flat outer windows (height_step.ramp_step; 0: off)
    ramp_scales: tuple = (1.0, 2.0)  # 1, side window lengths (times side_far) of the ramp test
    outward_rise: bool = True        # feet only where the step rises away from the ego (|y| grows)
    face_fraction: float = 0.2       # 1, face points from a foot up to this fraction of the step are fitted too (0: off)
    foot_tol: float = 0.03           # m, a foot point lies at most this far above the lowest road-side height near the step
    foot_band_m: float = 0.1         # m, around a foot, road-level points this close (horizontally) are foot too
    score_min: float = 0.5           # 1, with a curb score, cells below it are no candidates...
    score_confident: float = 0.9     # 1, ...and from score_min to this score the lower limits (height
    limit_at_min: float = 1.0        # step, std, smoothness) scale from this factor (tightened
    limit_at_confident: float = 0.5  # where the CNN barely passes) to this one (relaxed where it is sure)

    def check(self) -> None:
        require(0 <= self.side_near < self.side_far and self.height_min < self.height_max, "features",
                "0 <= side_near < side_far (m) and height_min < height_max (m)")
        require(self.window_m > 0 and self.step_min < self.step_max and self.vertical_cols >= 0, "features",
                "window_m > 0 m, step_min < step_max, vertical_cols >= 0")
        require(len(self.ramp_scales) > 0 and min(self.ramp_scales) >= 1 and 0 <= self.face_fraction < 1
                and self.foot_tol > 0, "features", "ramp_scales >= 1, 0 <= face_fraction < 1, foot_tol > 0 m")


def limit_scale(score: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """Per-cell factor on the feature tests' lower limits from the CNN's curb score (same shape).

    Linear from limit_at_min at score_min to limit_at_confident at score_confident, constant
    beyond: where the network is sure, a weaker height step suffices; where it barely passes the
    gate, the geometry must be clearer than usual.
    """
    return np.interp(score, [cfg.score_min, max(cfg.score_confident, cfg.score_min + 1e-6)],
                     [cfg.limit_at_min, cfg.limit_at_confident])


def curb_features(xyz: np.ndarray, on_road: np.ndarray, cfg: FeatureConfig,
                  score: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Curb candidate cells, and their feet (the curb's bottom edge, the points the fits use).

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    on_road : (H, W) bool, on-road cells inside the ROI
    score : optional (H, W) float in [0, 1], a per-cell curb score that gates candidates and scales
        the tests' lower limits (`limit_scale`)

    Returns
    -------
    curb : (H, W) bool, every candidate curb cell
    foot : (H, W) bool, the points the fits use: each step's foot and lower face (subset of curb)
    """
    h_all, w = on_road.shape
    out = np.zeros((h_all, w), dtype=bool)
    foot = np.zeros((h_all, w), dtype=bool)
    rows = road_rows(on_road)
    sub = on_road[rows]                                         # (h, W) bool, road rows only
    h = sub.shape[0]
    sub_xyz = xyz[rows].reshape(-1, 3)                          # (h*W, 3) m, sensor frame
    idx = np.flatnonzero(sub)                                   # (M,) flat cells, ring by ring
    if idx.size < 3:
        return out, foot
    img = np.zeros(sub.size, dtype=bool)
    low = np.zeros(sub.size, dtype=bool)
    scale = None                                                # (h*W,) limit factor per cell
    if score is not None and (cfg.limit_at_min != 1 or cfg.limit_at_confident != 1):
        scale = limit_scale(np.asarray(score, dtype=np.float64)[rows].reshape(-1), cfg)
    ring_of = np.repeat(np.arange(h), sub.sum(axis=1))          # (M,) row of each cell (no int division)
    ring, ring_low = line_candidates(sub_xyz[idx].astype(np.float64), ring_of, idx - ring_of * w, w, True, cfg,
                                     None if scale is None else scale[idx])
    img[idx[ring]] = True
    low[idx[ring_low]] = True
    img = img.reshape(h, w)
    if cfg.vertical_m > 0:
        img = vertical_continuity_xy(img, xyz[rows], cfg.vertical_m)
    else:
        img = vertical_continuity(img, cfg.vertical_cols)
    low = low.reshape(h, w) & img
    if cfg.across_rings and h >= 3:
        tidx = np.flatnonzero(sub.T)                            # (M,) flat cells of (W, h), column by column
        col_of = np.repeat(np.arange(w), sub.sum(axis=0))       # (M,) column of each cell
        cell = (tidx - col_of * h) * w + col_of                 # back to (h, W) flat cells
        col, col_low = line_candidates(sub_xyz[cell].astype(np.float64), col_of, col_of, w, False, cfg,
                                       None if scale is None else scale[cell])
        img.reshape(-1)[cell[col]] = True
        low.reshape(-1)[cell[col_low]] = True
    if score is not None:
        gate = np.asarray(score)[rows] >= cfg.score_min
        img &= gate
        low &= gate
    out[rows], foot[rows] = img, low
    return out, foot
