"""The curb-feature stage's config, shared by its helpers (so none imports the stage itself)."""
from __future__ import annotations

from dataclasses import dataclass

from ...config import require, require_non_negative, require_positive


@dataclass
class FeatureConfig:
    side_near: float = 0.1           # m, height windows start this far from the point...
    side_far: float = 2.4            # m, ...and end this far, on each side (a ring crossing a smeared face
                                     # obliquely climbs it over metres)
    min_side_points: int = 2         # points needed in each height window
    height_min: float = 0.05         # m, |mean height after - before|, lower limit (a curb)
    height_max: float = 0.4          # m, upper limit (taller is a wall or a car)
    height_min_per_m: float = 0.004  # m per m of range beyond height_min_from, added to height_min...
    height_min_from: float = 10.0    # m, ...(far rings are sparse and noisy)
    band_m: float = 0.1              # m, cells within this arc of a height-step peak are curb (0.15 until 2026-12-18)
    window_m: float = 0.3            # m, half window for smoothness and height deviation
    smoothness_min: float = 0.0      # 1, LOAM curvature lower limit (edge points are high)
    height_std_min: float = 0.0      # m, std of z over +-window_m, lower limit
    continuity_k: float = 2.0        # 1, ring gap < k * r * dtheta * columns apart (Wang 2021: 2)
    continuity_slack: float = 0.05   # m, added to the ring gap limit (range noise)
    column_gap_max: float = 1.5      # m, largest gap between adjacent rings in one column
    step_min: float = 0.05           # m, a run of ring gaps with net |dz| in [step_min, step_max]...
    step_max: float = 0.4            # m
    jump_max: float = 4.0            # m, ...and at most this long is a curb step, not an occlusion
    clean_windows: bool = False      # true: side windows may hold no occlusion gap (fewer false steps at cars)
    band_at_foot: bool = True        # the band_m band is centred on each crossing's foot (else its peak)
    max_window_points: int = 96      # points, +-window_m windows are cut to this many (near the sensor)
    agree_m: float = 2.0             # m, crossings (feet, XY) this close are a crossing's neighbours (agreement.py; 0: off)
    agree_min: int = 3               # crossings, at least this many neighbours, itself included...
    agree_other: int = 1             # ...of them at least this many on other rings / columns...
    agree_tol: float = 0.15          # m, ...lying on a line: smaller principal std at most this...
    agree_extent: float = 0.3        # m, ...larger principal std at least this
    agree_tol_per_m: float = 0.01    # m per m of range beyond agree_tol_from, added to agree_tol (far feet scatter)
    agree_tol_from: float = 10.0     # m, range where the extra line tolerance starts
    across_rings: bool = True        # also search along columns (curbs the rings run parallel to)
    column_height_min: float = 0.0   # m, without classes the column search's height_min (0: height_min, the
                                     # default): no class test guards the columns then, and a crown or a
                                     # cross-slope along a sideways column passes 5 cm. 0.09 helps real streets
                                     # and costs simulated parked cars (features/__init__.py): not the default
    back_edge_m: float = 12.0        # m, without classes a step on the raised side of the next step on its road
                                     # side, side_far to this far along the line, is no curb: a sidewalk's back
                                     # edge (height_step.beyond_raised; dropped after the line agreement; 0: off)
    column_rise_ratio: float = 0.75  # 1, without classes a column's raised side window may climb (its own slope beyond
                                     # the road's grade, over its length) at most this x the step: a ramp or a grade
                                     # change is no curb (road_line.raised_climbs; 0: off; rings, and columns with
                                     # classes, never take the test)
    eval_spacing_m: float = 0.08     # m, along rings the step is evaluated at most this often (0: every point)
    road_slope_max: float = 0.15     # 1, the road side's slope along a line is clipped to +-this
    road_flatter: float = 0.02       # 1, the road side is the flatter one: at most this much steeper than the raised side
    inward_weight: float = 0.5       # 1, a step rising towards the ego competes at this share of its height (road_line)
    step_t: float = 3.0              # 1, the step must exceed this many standard errors of the line's noise
    level_ratio: float = 0.5         # 1, beyond the raised side the surface may rise at most this x the step more
                                     # than the road's grade (road_line.levels_off; 0: off)
    level_needs_outer: bool = False   # the level test needs points beyond the raised side (else it passes)
    raised_share: float = 0.5        # 1, the raised side window must hold this share of raised classes (Sidewalk,
                                     # Ground) when the caller passes them (0: off)
    road_both: float = 0.0           # 1, without classes: a step whose both side windows hold this share of the
                                     # ground model's road is no curb (a crown, a cross-slope change; 0: off, the
                                     # default; 0.5 measured in height_step's docstring)
    side_cover: float = 0.5          # 1, both side windows must hold points over this share of their length (0: off)
    foot_noise_k: float = 2.0        # 1, a foot lies within max(foot_tol, this x the line's noise) of the road line
    outward_rise: bool = True        # feet only where the step rises away from the ego (|y| grows)
    face_fraction: float = 0.2       # 1, face points from a foot up to this fraction of the step are fitted too (0: off)
    foot_tol: float = 0.01           # m, a foot point lies at most this far above the lowest road-side height near the step
    foot_refits: int = 1             # times the road line is fitted again beyond the foot found (grazing rings)
    foot_gap_m: float = 0.2          # m, a road point this far before a low face point is not the foot (sparse lines; 0: off)
    foot_band_m: float = 0.1         # m, around a foot, road-level points this close (horizontally) are foot too
    spread_m: float = 0.25           # m, on-road cells of any line this close (XY) to a kept crossing's marked
    spread_dz: float = 0.3           # cells, and within this height of them, are curb too (curb_foot.spread_cells; 0: off)
    face_runs: bool = True           # also find curb faces a ring runs along (face_runs.py; needs classes)
    face_step_m: float = 0.15        # m, a face run has no XY gap over this between neighbours along the ring
    face_gap_m: float = 0.5          # m, the road and the face's first entry lie at most this far apart (XY; the
                                     # ego's body hides some: 002 frame 48, validation)
    face_ref_m: float = 0.5          # m, the road's ground range: median of the drivable entries this far before
    face_lead_m: float = 0.2         # m, the climb starts at most this far from the last drivable entry
    face_on_m: float = 0.01          # m, a face run stays at least this high above the road (h = (R - rho) tan(el))
    face_tol_m: float = 0.02         # m, RMS distance of a run's XY points from their line (a priori: range noise)
    face_min_m: float = 0.5          # m, a face run is at least this long (arc)
    face_max_m: float = 8.0          # m, a face run ends after this much arc
    face_seed_shift: bool = False    # a face run may start at a drivable entry across the ring's jump onto the face
                                     # (its first entry called drivable; face_runs.py)
    face_fit: bool = False           # face runs feed the fits too (off: issue 4's curve level fell to 96.8 % of fits
                                     # within 0.15 m, parked-cars seed 2 0.94 -> 0.68; a run beside the ego makes a
                                     # fit claim 20 m ahead from 1.5 m of support)
    score_gate: float = 0.0          # 1, with a curb score, cells below it are no candidates (0: no gate;
                                     # the score is evidence: a scan unlike the training data scores low)
    score_min: float = 0.5           # 1, from this curb probability to score_confident the lower limits
    score_confident: float = 0.9     # (height step, std, smoothness) scale from limit_at_min (1: as
    limit_at_min: float = 1.0        # without a score) to limit_at_confident (relaxed where the
    limit_at_confident: float = 0.5  # calibrated CNN is sure); below score_min: limit_at_min
    score_weight_floor: float = 0.5  # 1, fit weight of a candidate the CNN scores 0 (1 at score 1)

    def check(self) -> None:
        require(0 <= self.side_near < self.side_far and self.height_min < self.height_max, "features",
                "0 <= side_near < side_far (m) and height_min < height_max (m)")
        require(self.window_m > 0 and self.step_min < self.step_max and self.agree_min >= 1, "features",
                "window_m > 0 m, step_min < step_max, agree_min >= 1")
        require_positive(self, "features", "min_side_points", "continuity_k", "column_gap_max", "jump_max",
                         "max_window_points", "limit_at_min", "limit_at_confident", "agree_other")
        require_non_negative(self, "features", "height_min", "height_min_per_m", "height_min_from", "band_m",
                             "smoothness_min", "height_std_min", "continuity_slack", "step_min", "foot_band_m",
                             "agree_m", "agree_tol", "agree_extent", "spread_m", "spread_dz", "agree_tol_per_m", "agree_tol_from", "eval_spacing_m", "road_flatter",
                             "inward_weight", "level_ratio", "foot_noise_k", "foot_refits", "foot_gap_m",
                             "column_height_min", "column_rise_ratio", "back_edge_m")
        require(0 <= self.score_min <= self.score_confident <= 1, "features",
                f"0 <= score_min <= score_confident <= 1, got {self.score_min}, {self.score_confident}")
        require(0 <= self.raised_share <= 1 and 0 <= self.side_cover <= 1 and 0 <= self.road_both <= 1, "features",
                "0 <= raised_share <= 1, 0 <= side_cover <= 1 and 0 <= road_both <= 1")
        require_positive(self, "features", "face_step_m", "face_gap_m", "face_tol_m", "face_max_m", "face_ref_m")
        require_non_negative(self, "features", "face_on_m", "face_lead_m", "face_min_m")
        require(0 <= self.face_fraction < 1 and self.foot_tol > 0 and self.road_slope_max >= 0 and self.step_t >= 0,
                "features", "0 <= face_fraction < 1, foot_tol > 0 m, road_slope_max >= 0, step_t >= 0")
