"""The curb-feature stage's config, shared by its helpers (so none imports the stage itself)."""
from __future__ import annotations

from dataclasses import dataclass

from ...config import require, require_non_negative, require_positive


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
        require_positive(self, "features", "min_side_points", "continuity_k", "column_gap_max", "jump_max",
                         "max_window_points", "limit_at_min", "limit_at_confident")
        require_non_negative(self, "features", "height_min", "height_min_per_m", "height_min_from", "band_m",
                             "smoothness_min", "height_std_min", "continuity_slack", "step_min", "vertical_m",
                             "ramp_flat_ratio", "foot_band_m")
        require(0 <= self.score_min <= self.score_confident <= 1, "features",
                f"0 <= score_min <= score_confident <= 1, got {self.score_min}, {self.score_confident}")
        require(len(self.ramp_scales) > 0 and min(self.ramp_scales) >= 1 and 0 <= self.face_fraction < 1
                and self.foot_tol > 0, "features", "ramp_scales >= 1, 0 <= face_fraction < 1, foot_tol > 0 m")
