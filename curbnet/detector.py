"""The per-frame curb detector: ROI -> on/off-road -> road angles -> features -> queue -> fits -> memory -> tracks.

`CurbDetector.process(scan)` runs the stages (each a plain function in its own module) and holds
the only state across frames: the previous frame's off-road cloud, the last ego motion, a bounded
queue of recent candidate points, the curb memory (recent frames' curb points) and the tracker. A
time gap, a failed registration or an empty frame clears what would otherwise carry stale geometry.
"""
from __future__ import annotations

import logging
import time
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import numpy as np

from .config import require, require_non_negative
from .errors import CurbnetInputError
from .heap import retain_freed_memory
from .stages.features import FeatureConfig, curb_features
from .classes import GROUND, SIDEWALK
from .stages.fitting import (FitConfig, crossing_shares, curve_band, fit_covariance, height_line, innermost, left_of,
                             open_beyond, ransac_quadratic)
from .stages.memory import CurbMemory, near_points
from .stages.queue import CandidateQueue
from .stages.registration import RegistrationConfig, pose_motion, register, to_cloud
from .stages.road_angles import RoadAnglesConfig, count_ahead_behind, forward_rear, road_angles
from .stages.ground import GroundConfig, GroundModeller, GroundModel
from .stages.roi import (RoadSplit, RoiConfig, SplitConfig, cell_points, class_mask, roi_mask, split_from_ground,
                         split_from_labels)
from .stages.segments import SegmentConfig, curb_segments, on_fit
from .scan import Scan
from .worker import beside, deferred, second_thread
from .stages.tracking import CurbTracker, TrackConfig, confidence

log = logging.getLogger(__name__)
COLUMN_CELL_M = 0.5   # m, column crossings whose feet share a square this large count as one (foot_weights)


@dataclass
class DetectorConfig:
    roi: RoiConfig = field(default_factory=RoiConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    split: SplitConfig = field(default_factory=SplitConfig)
    road_angles: RoadAnglesConfig = field(default_factory=RoadAnglesConfig)
    features: FeatureConfig = field(default_factory=FeatureConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    fitting: FitConfig = field(default_factory=FitConfig)
    tracking: TrackConfig = field(default_factory=TrackConfig)
    segments: SegmentConfig = field(default_factory=SegmentConfig)
    queue_frames: int = 5          # frames, candidate points of this many recent frames are fitted...
    queue_hold_frames: int = 20    # frames, ...and of older ones up to this many in all, while the ego
    queue_hold_m: float = 1.0      # m, has moved at most this far since them (a stop; 0: off;
                                   # 20 / 1.0 chosen on 002 frames 00-49: stretches fitted 17 -> 21 of 27)
    max_gap_s: float = 0.15        # s, a longer time step between frames resets queue and tracker
    fit_band_m: float = 0.15       # m, on-road cells this close (in y) to a fitted curb, within its
                                   # inliers' x span, are curb too (rings running along a curb; 0: off)
    fit_band_reach_m: float = 5.0  # m, ...and up to this far beyond that span: a ring grazing the curb's foot
                                   # beside the ego crosses no step, so no inlier lies there (0: the span only;
                                   # docs/results.md, "The fit band beyond its inliers")
    fit_band_open_m: float = 0.0   # m, ...but not where the point this far past the curb line, away from the ego,
                                   # lies on drivable ground (a 0.3 m square holding a drivable cell): a cross
                                   # street's mouth, a driveway, a lot (0: off; stages.fitting.open_beyond)
    fit_band_dz: float = 0.3       # m, ...and within this of the height line z(x) of the fit's inliers (a
                                   # barrier or wall standing on the curb line is no curb; 0: any height;
                                   # docs/results.md, "The fit band held to the fit's height")
    column_fit_weight: float = 0.2 # 1, weight of a foot found along a column (across the rings) in the fits
    support_m: float = 0.15        # m, a tracked side without a fit is supported by this frame's
    support_points: int = 3        # candidates this close to its predicted curve, at least this many
    memory_frames: int = 5         # frames, the on-road cells within memory_m (XY) and memory_dz (height) of
    memory_m: float = 0.075        # m, the curb points found in the last this many frames (moved by the ego
    memory_dz: float = 0.3         # m, motion) are curb too (stages.memory; 0: off; the fits never see them;
                                   # 5 / 0.075 chosen on 002 00-44 and the simulated tuning seeds)
    memory_remembers: str = "curb" # what the memory adds each frame: "curb", every curb cell found; "found", the
                                   # crossings', face runs' and fit band's cells, not those only the strip marked;
                                   # "fitted", those and the strip's marks within fit_band_m + spread_m of a fit
    threads: int = 2               # 2: the column search runs beside the ring search, the road angles beside
                                   # the features' last steps, the memory's search beside the fits
                                   # (curbnet.worker; the same outputs, bit for bit); 1: in line

    def check(self) -> None:
        require(self.queue_frames >= 1 and self.max_gap_s > 0, "detector", "queue_frames >= 1, max_gap_s > 0 s")
        require(self.queue_hold_frames >= self.queue_frames, "detector", "queue_hold_frames >= queue_frames")
        require_non_negative(self, "detector", "fit_band_m", "fit_band_reach_m", "fit_band_open_m", "fit_band_dz",
                             "support_m", "support_points", "queue_hold_m", "memory_frames")
        require(self.memory_m > 0 and self.memory_dz > 0, "detector", "memory_m > 0 m and memory_dz > 0 m")
        require(self.memory_remembers in ("curb", "found", "fitted"), "detector",
                f"memory_remembers is 'curb', 'found' or 'fitted', got {self.memory_remembers!r}")
        require(self.threads in (1, 2), "detector", f"threads is 1 or 2, got {self.threads}")


@dataclass
class CurbResult:
    curb: np.ndarray               # (H, W) bool, every curb point found in the ROI
    curb_points: np.ndarray        # (N,) bool per input point (Scan.to_points)
    left: np.ndarray               # (3,) float (a, b, c) of y = a x^2 + b x + c, sensor frame; NaN: no fit
    right: np.ndarray              # (3,) likewise
    left_inliers: np.ndarray       # (H, W) bool, this frame's cells on the left fit
    right_inliers: np.ndarray      # (H, W) bool
    left_tracked: np.ndarray       # (3,) float after the Kalman filter; NaN when not tracking
    right_tracked: np.ndarray      # (3,)
    left_cov: np.ndarray           # (3, 3) covariance of left_tracked (a, b, c); NaN when not tracking
    right_cov: np.ndarray          # (3, 3)
    left_support: np.ndarray       # (2,) m, x range (sensor frame) of the points the left fit rests on; NaN: no fit
    right_support: np.ndarray      # (2,)
    left_conf: float               # [0, 1], chance the tracked left curve lies within TrackConfig.confidence_m of
                                   # its estimate over 0..gate_x ahead (from left_cov); 0 when not tracking
    right_conf: float
    segments: list                 # curbs off the two side fits (cross streets, medians, corners): (K, 2)
                                   # float64 polylines, metres, sensor frame
    road_angles: np.ndarray        # (K,) deg, 0-360 CCW from forward, road segment centres
    n_ahead: int                   # road segments ahead of the ego
    n_behind: int                  # road segments behind
    tracking: str                  # tracker state: idle, tracking, paused
    timings: dict[str, float]      # stage -> ms


def fit_weights(score: np.ndarray, floor: float) -> np.ndarray:
    """(M,) float64 fit weights of one frame's candidates from their (M,) curb probabilities.

    w = floor + (1 - floor) * score, over the frame's largest: a confident candidate counts up to
    1 / floor times as much as one the CNN gives nothing, and an uninformative score (the same
    everywhere, a scan unlike the training data) gives every candidate weight 1, as without a score.
    """
    w = floor + (1.0 - floor) * np.clip(np.asarray(score, np.float64), 0.0, 1.0)
    return w / w.max() if w.size else w


def foot_weights(feat, column_weight: float) -> np.ndarray:
    """(F,) float, the weight in the fits of each foot cell (feat.foot's, in flat order): every
    crossing of a curb counts once.

    A ring grazing a curb beside the ego leaves a hundred foot points on one short stretch, a
    ring crossing it 20 m ahead two or three: by point count the first decides the fit's angle
    alone. So a crossing's foot cells share one unit of weight; feet found along columns (up to a
    ring gap from the bottom edge) weigh column_weight, shared by the column crossings whose feet
    fall in one COLUMN_CELL_M square. One compiled pass (`fitting.crossing_shares`; on the
    SemanticKITTI frame 0.11 -> 0.05 ms alone, 0.44 -> 0.19 ms inside the frame's run);
    `foot_weights_numpy` is its reference, to the bit.
    """
    foot_cells = np.flatnonzero(feat.foot)                               # (F,) flat cells, ascending
    out, filled = crossing_shares(np.asarray(feat.cross_cells, np.int64), np.asarray(feat.cross_of, np.int64),
                                  foot_cells, np.ascontiguousarray(feat.foot_ring).reshape(-1),
                                  np.ascontiguousarray(feat.cross_xy, dtype=np.float64), float(column_weight),
                                  COLUMN_CELL_M)
    if filled != foot_cells.size:   # every foot cell is a crossing's (curb_features)
        raise RuntimeError(f"{filled} of {foot_cells.size} foot cells belong to a crossing")
    return out


def foot_weights_numpy(feat, column_weight: float) -> np.ndarray:
    """`foot_weights` in NumPy (the tests' reference)."""
    cells, of = feat.cross_cells, feat.cross_of                          # (K,) flat cells, crossing
    fit = feat.foot.reshape(-1)[cells]
    n = np.bincount(of[fit], minlength=feat.cross_xy.shape[0])           # (P,) foot cells per crossing
    share = 1.0 / np.maximum(n, 1)                                       # (P,) weight of each foot cell
    # Adjacent columns cross a curb beside the ego between the same two rings: a hundred
    # crossings of one ring gap are one observation, so column crossings whose feet share a
    # COLUMN_CELL_M square share column_weight.
    col = np.bincount(of[fit], feat.foot_ring.reshape(-1)[cells[fit]], minlength=n.size) == 0   # (P,) column crossings
    key = np.floor(feat.cross_xy[col] / COLUMN_CELL_M).astype(np.int64)   # (C, 2) squares
    if key.shape[0]:
        # One int64 per square (np.unique over rows sorts structured rows: ten times slower).
        key = key - key.min(axis=0)
        _, inv, cnt = np.unique(key[:, 0] * (int(key[:, 1].max()) + 1) + key[:, 1], return_inverse=True,
                                return_counts=True)
        share[col] *= column_weight / cnt[inv]
    # A cell of two crossings takes the later one's share (as a fancy assignment into an image
    # would); every foot cell is a crossing's, so the unique cells are the foot cells, ascending.
    at = cells[fit]                                                      # (F,) flat foot cells, may repeat
    _, last = np.unique(at[::-1], return_index=True)                     # first from the end: the last
    return share[of[fit][at.size - 1 - last]]


class CurbDetector:
    """Stateful per-sequence curb detector; see `process`."""

    def __init__(self, config: DetectorConfig | None = None):
        retain_freed_memory()   # per-frame arrays reuse their pages (curbnet.heap: faults cost ms a frame)
        self.config = config or DetectorConfig()
        self.tracker = CurbTracker(self.config.tracking)
        self.ground = GroundModeller(self.config.ground)   # the split when there are no labels
        self.reset()

    def reset(self) -> None:
        """Start over: forget the previous frame, the motion, the queue and the tracks."""
        self.prev_cloud = None
        self.prev_pose: np.ndarray | None = None
        self.prev_time: float | None = None
        self.motion = np.eye(4)  # (4, 4) last current->previous motion, the next ICP's start
        self.queue = CandidateQueue(self.config.queue_frames, self.config.queue_hold_frames, self.config.queue_hold_m)   # recent frames' candidates, this frame's coordinates
        self.memory = CurbMemory(self.config.memory_frames)   # recent frames' curb points, this frame's coordinates
        self.tracker.reset()
        self.ground.reset()

    def ground_of(self, scan: Scan) -> GroundModel:
        """The scan's ground model (config.ground), the label-free split's source."""
        return self.ground(scan.xyz, scan.valid)

    def process(self, scan: Scan, labels: np.ndarray | None = None,
                curb_score: np.ndarray | None = None, split: RoadSplit | None = None,
                road: np.ndarray | None = None, face_raised: np.ndarray | None = None) -> CurbResult:
        """Detect (and track) the curbs of one scan.

        Parameters
        ----------
        scan : the frame; frames must come in time order
        labels : optional (H, W) uint8 curbnet ids; defaults to scan.labels. Without labels (and
            without `split`) the on/off-road split comes from the ground model (config.ground)
        curb_score : optional (H, W) float in [0, 1], a per-cell curb probability (e.g. from the
            CNN): evidence, not a gate; it weights the fits and relaxes the feature tests' lower
            limits where it is confident (features.score_min .. score_confident); ignored when None
        split : optional on/off-road split (e.g. the hybrid's ground model refined by the CNN);
            used instead of labels, restricted to the ROI
        road : optional (H, W) bool, with `split`: cells surely road (the hybrid's `roi.sure_road`);
            a step with at least split.road_share of it on both sides is no curb (features.road_both's
            test on this road instead of the ground model's)
        face_raised : optional (H, W) bool, with `split`: cells a network calls a curb's raised side
            (the hybrid's Sidewalk / Ground, split.raised_confidence); only the faces a ring runs along
            read them (`curb_features`), which without classes are not searched
        """
        cfg = self.config
        labels = scan.labels if labels is None else labels
        if labels is not None and labels.shape != scan.shape:
            raise CurbnetInputError(scan.source or scan.name or None, f"labels {labels.shape} do not match the scan {scan.shape}")
        if split is not None and np.shape(split.on_road) != scan.shape:
            raise CurbnetInputError(scan.source or scan.name or None, f"split {np.shape(split.on_road)} does not match the scan {scan.shape}")
        if curb_score is not None and np.shape(curb_score) != scan.shape:
            raise CurbnetInputError(scan.source or scan.name or None, f"curb_score {np.shape(curb_score)} does not match the scan {scan.shape}")
        tm: dict[str, float] = {}
        clock = time.perf_counter()
        pool = second_thread() if cfg.threads > 1 else None

        def lap(stage: str) -> None:
            nonlocal clock
            now = time.perf_counter()
            tm[stage] = (now - clock) * 1e3
            clock = now

        if self.prev_time is not None:
            dt = scan.timestamp - self.prev_time
            if not 0 < dt <= cfg.max_gap_s:
                log.info("%s: %.3f s since the previous frame: queue and tracker reset", scan.name, dt)
                self.reset()
        self.prev_time = scan.timestamp

        roi = roi_mask(scan.xyz, scan.valid, cfg.roi, pool)               # (H, W) bool
        lap("roi")
        from_labels = split is None and labels is not None
        if split is not None:
            split = RoadSplit(split.on_road & roi, split.off_road & roi, split.drivable & roi)
        elif from_labels:
            split = split_from_labels(labels, roi)
        else:   # no labels: the ground model's split
            split = split_from_ground(self.ground_of(scan), scan.valid, roi)
        on_road, off_road, drivable = split.on_road, split.off_road, split.drivable   # (H, W) bool each
        if not roi.any():
            log.info("%s: empty ROI (no valid return inside it)", scan.name)
        lap("split")

        if not off_road.any():
            log.info("%s: no off-road points: road angles default to 0/180 deg", scan.name)
        # Off-road cells at least min_height high block the beams (tested inside the beam pass). They
        # need only the split: the second thread takes them once the features' column search is done.
        angles_job, angles_of = deferred(road_angles, scan.xyz, off_road, cfg.road_angles, drivable,
                                         cfg.road_angles.min_height)

        # (H, W) bool, a curb's possible raised side: the classes' Sidewalk / Ground. Without labels
        # the class-agreement test is off (None): the ground model's road ends at the first step,
        # so its split has no class edge to agree with (measured: no curb left on a simulated curve);
        # optionally the features reject a step with the ground model's road on both sides
        # (features.road_both: a crown or a cross-slope change; off by default).
        raised = class_mask(labels, (GROUND, SIDEWALK)) if from_labels and cfg.features.raised_share > 0 else None
        # A caller's sure road (the hybrid's CNN) takes the ground model's place in that test, at
        # split.road_share: the network says where both sides are road, so a step there is no curb.
        feat_cfg, sure = cfg.features, None
        if road is not None and split is not None and not from_labels:
            feat_cfg, sure = replace(cfg.features, road_both=cfg.split.road_share), np.asarray(road, bool) & on_road
        if face_raised is not None and np.shape(face_raised) != scan.shape:
            raise CurbnetInputError(scan.source or scan.name or None, f"face_raised {np.shape(face_raised)} does not match the scan {scan.shape}")
        face_up = None if from_labels or face_raised is None else np.asarray(face_raised, bool)   # read on on-road cells only
        feat = curb_features(scan.xyz, on_road, feat_cfg, curb_score, raised, drivable, sure, pool, face_up,
                             angles_job)
        curb, foot = feat.curb, feat.foot                                  # (H, W) bool each
        if not curb.any():
            log.info("%s: no curb candidates", scan.name)
        lap("features")
        angles = angles_of.result()                                        # (K,) deg, road directions
        n_ahead, n_behind = count_ahead_behind(angles, cfg.road_angles.sideways_deg)
        forward, rear = forward_rear(angles)
        lap("road_angles")              # what is left of them after the features (beside their last steps)

        self._move_queue(scan, cell_points(scan.xyz, off_road))                        # (n_off, 3) m, sensor frame
        lap("registration")
        # The memory's search needs only its points, now moved into this frame: it runs beside the
        # queue and the fits. Cell by cell, so this frame's finds are taken out after (on_road & ~curb).
        remembered = (beside(pool, near_points, scan.xyz, on_road, self.memory.points(), cfg.memory_m, cfg.memory_dz)
                      if cfg.memory_frames > 0 else None)                   # getter of (H, W) bool

        # The fits (and the queue) use the curb's foot and lower face: its bottom edge in XY.
        cand_xyz = cell_points(scan.xyz, foot).astype(np.float64)                       # (M, 3) m, sensor frame
        cand_w = foot_weights(feat, cfg.column_fit_weight)                                # (M,)
        if curb_score is not None:   # evidence: weights normalized per frame (fit_weights)
            cand_w = cand_w * fit_weights(np.asarray(curb_score)[foot], cfg.features.score_weight_floor)
        self.queue.add(cand_xyz, cand_w)
        pts, wts = self.queue.points()                                     # (sum M, 3) m, (sum M,)
        lap("queue")

        is_left = left_of(pts[:, :2], forward, rear)
        near = (np.abs(pts[:, 1]) <= cfg.fitting.max_lateral) & (pts[:, 0] >= cfg.fitting.min_x)
        cur = np.zeros(pts.shape[0], dtype=bool)
        cur[-cand_xyz.shape[0]:] = cand_xyz.shape[0] > 0                   # the current frame's points
        fits, inliers, support, span, fit_cov = {}, {}, {}, {}, {}
        for side, mask in (("left", is_left & near), ("right", ~is_left & near)):
            track = getattr(self.tracker, side).kf
            support[side] = track is not None and int(np.sum(
                cur & mask & (np.abs(pts[:, 1] - np.polyval(track.x[:3, 0], pts[:, 0])) <= cfg.support_m))) >= cfg.support_points
            if track is not None and cfg.fitting.track_window > 0:
                # While a side is tracked, its fit searches near the track only; a track that
                # finds nothing there for max_misses frames is dropped and the search opens again.
                mask &= np.abs(pts[:, 1] - np.polyval(track.x[:3, 0], pts[:, 0])) <= cfg.fitting.track_window
            mask[mask] = innermost(pts[mask, :2], cfg.fitting)
            extra = track.x[:3, 0][None] if track is not None and cfg.fitting.track_hypothesis else None
            coef, inl = ransac_quadratic(pts[mask, :2], cfg.fitting, wts[mask], extra)
            if not np.isfinite(coef).all():
                log.debug("%s: no %s curb fit", scan.name, side)
            sel = np.zeros(pts.shape[0], dtype=bool)
            sel[np.flatnonzero(mask)[inl]] = True
            # Where the fit has data (queued frames included): beyond it the curve is extrapolated.
            span[side] = (np.array([pts[sel, 0].min(), pts[sel, 0].max()]) if np.isfinite(coef).all() and sel.any()
                          else np.full(2, np.nan))
            img = np.zeros(scan.shape, dtype=bool)
            img[foot] = sel[cur]
            fits[side], inliers[side] = coef, img
            fit_cov[side] = fit_covariance(pts[mask, :2], inl, cfg.fitting, wts[mask]) if np.isfinite(coef).all() else None
        # The sides' bands (curves, x ranges, height lines): for the fit band and the "fitted" memory.
        bands = (self._bands(scan.xyz, fits, inliers)
                 if cfg.fit_band_m > 0 or (remembered is not None and cfg.memory_remembers == "fitted") else None)
        band = self._near_fits(scan.xyz, on_road, bands, pool=pool) if cfg.fit_band_m > 0 else None   # (H, W) bool
        if band is not None and cfg.fit_band_open_m > 0:   # the road goes on past the line: no curb there
            band &= ~open_beyond(scan.xyz, band & ~curb, drivable, bands[0], cfg.fit_band_open_m)
        if band is not None:
            curb = curb | band
        lap("fitting")

        if remembered is not None:
            # This frame's own finds are remembered, never what the memory marks (stages.memory).
            marked = remembered() & ~curb
            kept = curb if cfg.memory_remembers == "curb" else feat.found | (band if band is not None else False)
            if cfg.memory_remembers == "fitted":   # ...and the strip's marks beside a fit (its reach beyond the band)
                rest = np.flatnonzero((curb & ~kept).reshape(-1))          # (n,) flat cells, a few thousand
                near = self._near_fits(scan.xyz.reshape(-1, 3)[rest][None], np.ones((1, rest.size), bool), bands,
                                       cfg.fit_band_m + cfg.features.spread_m)[0]
                kept.reshape(-1)[rest[near]] = True                        # kept is a new array here
            self.memory.add(cell_points(scan.xyz, kept))
            curb = curb | marked
        lap("memory")

        # The crossings off both side fits are the other curbs of the scene.
        off = ~(on_fit(feat.cross_xy, fits["left"], span["left"], cfg.segments.off_fit_m)
                | on_fit(feat.cross_xy, fits["right"], span["right"], cfg.segments.off_fit_m))
        segments = curb_segments(feat.cross_xy[off], cfg.segments)
        lap("segments")

        lt, rt, state = self.tracker.step(fits["left"], fits["right"], n_ahead, n_behind,
                                          (support["left"], support["right"]),
                                          (fit_cov["left"], fit_cov["right"]), (span["left"], span["right"]))
        conf = {side: confidence(getattr(self.tracker, side).covariance(), cfg.tracking.confidence_m,
                                 np.linspace(0.0, cfg.tracking.gate_x, 5)) for side in ("left", "right")}
        lap("tracking")
        curb_points = scan.to_points(curb, fill=False)                     # (N,) bool per input point
        lap("output")

        return CurbResult(curb=curb, curb_points=curb_points,
                          left=fits["left"], right=fits["right"],
                          left_inliers=inliers["left"], right_inliers=inliers["right"],
                          left_tracked=lt, right_tracked=rt,
                          left_cov=self.tracker.left.covariance(), right_cov=self.tracker.right.covariance(),
                          left_support=span["left"], right_support=span["right"],
                          left_conf=conf["left"], right_conf=conf["right"], segments=segments, road_angles=angles,
                          n_ahead=n_ahead, n_behind=n_behind, tracking=state, timings=tm)

    def _bands(self, xyz: np.ndarray, fits: dict, inliers: dict) -> tuple[list, list, list | None]:
        """The fit band of each side with a fit and inliers in this frame: (a, b, c), its x range (the
        inliers' span widened by fit_band_reach_m) and, with fit_band_dz, the inliers' height line
        (`curve_band`'s coefs, spans, heights; heights None without fit_band_dz).

        Near the ego the rings run along the curb, so no ring shows a step there; the fit found
        from the crossings farther out still says where the curb is.
        """
        dz = self.config.fit_band_dz
        coefs, spans, heights = [], [], []
        for side in ("left", "right"):
            coef, inl = fits[side], inliers[side]
            if not np.isfinite(coef).all() or not inl.any():
                continue
            xs = xyz[..., 0][inl]                                      # (n,) m, the inliers' x
            coefs.append(coef)
            reach = xs.dtype.type(self.config.fit_band_reach_m)
            spans.append((xs.min() - reach, xs.max() + reach))   # the curve where it has data (and reach m beyond)
            if dz > 0:
                heights.append(height_line(xs, xyz[..., 2][inl]))
        return coefs, spans, heights if dz > 0 else None

    def _near_fits(self, xyz: np.ndarray, on_road: np.ndarray, bands: tuple, width: float | None = None,
                   pool: Executor | None = None) -> np.ndarray:
        """(H, W) bool on-road cells within fit_band_m (or width, m) of a side's fit, inside its band's
        x range and within fit_band_dz of the inliers' height line (bands: `_bands`; pool: a free
        worker for half the columns, `curve_band`)."""
        coefs, spans, heights = bands
        return curve_band(xyz, on_road, coefs, spans, self.config.fit_band_m if width is None else width,
                          heights, self.config.fit_band_dz, pool)

    def _move_queue(self, scan: Scan, off_xyz: np.ndarray) -> None:
        """Bring the queued candidates into this frame by the ego motion (ICP, or poses)."""
        cfg = self.config.registration
        ok = True
        if cfg.enabled:
            cloud = to_cloud(off_xyz, cfg.voxel)
            if self.prev_cloud is not None and self.queue:
                m = register(cloud, self.prev_cloud, self.motion, cfg)
                ok = m.ok
                if ok:
                    self.motion = m.transform
                else:
                    log.info("%s: registration failed (rmse %.2f m, fitness %.2f): candidate queue reset",
                             scan.name, m.rmse, m.fitness)
                    self.motion = np.eye(4)
            self.prev_cloud = cloud
        elif self.prev_pose is not None:
            self.motion = pose_motion(scan.pose, self.prev_pose)
        self.prev_pose = np.asarray(scan.pose, dtype=np.float64)
        if not ok:
            self.queue.clear()
            self.memory.clear()
            return
        back = np.linalg.inv(self.motion)      # (4, 4) previous frame -> current frame
        self.tracker.move(back)
        self.queue.move(back)
        self.memory.move(back)


class LabelFreeDetector(CurbDetector):
    """`CurbDetector` on scans stripped of their labels: the ground model's split and the geometric
    stages, no network (`curbnet detect --labels none`). On the generalization sets of issue 11 it
    scores as the hybrid does, in a third of the time (docs/results.md)."""

    def process(self, scan: Scan) -> CurbResult:
        """Detect curbs in a scan; labels on the scan, if any, are not used."""
        return super().process(scan.with_labels(None))
