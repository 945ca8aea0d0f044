"""Curb truth from labels and geometry.

PandaSet has no curb class, so curb truth is derived by one rule, a pure function of a scan's
points and 13-class labels that serves any labelled dataset:

    A curb point is a valid Road, Road Marking, Sidewalk or Ground point within 30 m (horizontal
    range) that lies within 0.15 m, along its ring or across rings (same column), of a transition
    from road to a raised side (Sidewalk, or Ground), where the raised side seen 0.1-1.2 m beyond
    the transition stands 0.05-0.40 m above the road seen 0.1-1.2 m before it.

Why: annotators label the curb face Sidewalk, so the face and its top and bottom edges are the
points next to the last road point of a ring. PandaSet labels raised medians, planting strips and
traffic islands Ground (SemanticKITTI: terrain and other-ground, both curbnet Ground), and their
edges are curbs just as a sidewalk's are; `CurbTruthRule(raised_ids=(SIDEWALK,))` gives the
sidewalk-only rule of earlier releases. The height test keeps flush boundaries out
(driveways, ramps, curb cuts, painted edges). Transitions across a gap of more than 1.5 m
(occlusion) are not curbs (0.4 m across rings, where the gap bounds how far a truth point may lie
from the curb); up to that the gap is allowed, because a ring that crosses a curb at a
steep angle shows it as a range jump; and transitions between rings are used too, because a
ring that runs along a curb never crosses it. Heights are means over metric windows, so point density
does not bias them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .classes import DRIVABLE_IDS, GROUND, SIDEWALK
from .rings import RingOrder, window_sum
from .scan import Scan
from .stages.registration import transform_points


@dataclass(frozen=True)
class CurbTruthRule:
    max_range_m: float = 30.0      # evaluation range, horizontal
    near_m: float = 0.15           # curb points: within this arc length of the transition
    side_lo_m: float = 0.1         # height windows start this far from the transition...
    side_hi_m: float = 1.2         # ...and end this far
    min_step_m: float = 0.05       # sidewalk above road by at least (a real curb)...
    max_step_m: float = 0.40       # ...and at most (else a wall or a mislabel)
    max_gap_m: float = 1.5         # largest XY gap between the two transition points, along a ring
    max_gap_across_m: float = 0.4  # the same across rings: the curb lies between the two points
    min_side_points: int = 2       # points needed in each height window, along a ring
    min_side_points_across: int = 1  # the same across rings (rings lie ~0.5 m apart at 20 m)
    raised_ids: tuple = (SIDEWALK, GROUND)  # classes of the raised side of a curb (the road is DRIVABLE_IDS)


def curb_truth(scan: Scan, labels: np.ndarray | None = None, rule: CurbTruthRule = CurbTruthRule()) -> np.ndarray:
    """(H, W) bool curb truth of a labelled scan by the rule in the module docstring."""
    labels = scan.labels if labels is None else labels
    if labels is None:
        raise ValueError("curb truth needs labels")
    surface = scan.valid & np.isin(labels, DRIVABLE_IDS + tuple(rule.raised_ids))
    along = _transitions(scan.xyz, labels, surface, rule, rule.min_side_points, rule.max_gap_m)
    across = _transitions(scan.xyz.transpose(1, 0, 2), labels.T, surface.T, rule,
                          rule.min_side_points_across, rule.max_gap_across_m).T
    return along | across


def _transitions(xyz: np.ndarray, labels: np.ndarray, surface: np.ndarray, rule: CurbTruthRule,
                 min_side: int, max_gap: float) -> np.ndarray:
    """Curb cells at road/raised-side transitions along the rows of (H, W) arrays (pass transposes for columns)."""
    h, w = surface.shape
    out = np.zeros(h * w, dtype=bool)
    ring = RingOrder.from_mask(xyz, surface)
    if ring.flat.size < 2:
        return out.reshape(h, w)
    lab = labels.reshape(-1)[ring.flat]
    road = np.isin(lab, DRIVABLE_IDS)                                  # (M,) bool
    walk = np.isin(lab, rule.raised_ids)                               # (M,) bool, the raised side
    z = ring.xyz[:, 2]                                                 # (M,) metres

    # Transitions between entry i and i+1 of the same ring.
    changes = np.append((road[:-1] & walk[1:]) | (walk[:-1] & road[1:]), False)  # (M,) i -> i+1
    close = np.append(ring.step[1:] <= max_gap, False)
    i = np.flatnonzero(ring.same_ring_next & changes & close)
    if i.size == 0:
        return out.reshape(h, w)
    j = i + 1
    a_before, a_after = ring.arc[i], ring.arc[j]
    # Height windows on each side: [before] ends at i, [after] starts at j.
    s0, e0 = ring.window_bounds(a_before - rule.side_hi_m, a_before - rule.side_lo_m)
    s1, e1 = ring.window_bounds(a_after + rule.side_lo_m, a_after + rule.side_hi_m)
    road_first = road[i]                                               # road before, sidewalk after
    rz, rn = road * z, road.astype(float)
    wz, wn = walk * z, walk.astype(float)
    road_sum = np.where(road_first, window_sum(rz, s0, e0), window_sum(rz, s1, e1))
    road_cnt = np.where(road_first, window_sum(rn, s0, e0), window_sum(rn, s1, e1))
    walk_sum = np.where(road_first, window_sum(wz, s1, e1), window_sum(wz, s0, e0))
    walk_cnt = np.where(road_first, window_sum(wn, s1, e1), window_sum(wn, s0, e0))
    enough = (road_cnt >= min_side) & (walk_cnt >= min_side)
    step = walk_sum / np.maximum(walk_cnt, 1) - road_sum / np.maximum(road_cnt, 1)
    mid = 0.5 * (ring.xyz[i, :2] + ring.xyz[j, :2])
    curb = enough & (step >= rule.min_step_m) & (step <= rule.max_step_m) & (np.hypot(mid[:, 0], mid[:, 1]) <= rule.max_range_m)
    i, j = i[curb], j[curb]
    if i.size == 0:
        return out.reshape(h, w)

    # Curb points: the transition pair and every surface point within near_m of it along the ring.
    ws, we = ring.window_bounds(ring.arc[i] - rule.near_m, ring.arc[j] + rule.near_m)
    mark = np.zeros(ring.flat.size + 1, dtype=np.int64)
    np.add.at(mark, ws, 1)
    np.add.at(mark, we, -1)
    inside = np.cumsum(mark[:-1]) > 0
    horiz = np.hypot(ring.xyz[:, 0], ring.xyz[:, 1])
    out[ring.flat[inside & (horiz <= rule.max_range_m)]] = True
    return out.reshape(h, w)


@dataclass(frozen=True)
class SequenceTruthRule:
    """Curb truth gathered over a whole sequence in the world frame (`SequenceTruth`)."""

    near_m: float = 0.15           # m, XY: a surface point this close to a curb point of any frame is curb...
    dz_m: float = 0.30             # m, ...when also within this height of it (world frame; bridges, ramps)


class SequenceTruth:
    """The single-frame rule's curb points of every frame of a sequence, in the world frame.

    The single-frame rule marks a curb only where one ring shows a clean road-to-raised transition
    with both height windows filled, so a curb seen between parked cars, or along a ring that runs
    parallel to it, is truth only in the frames that happen to see it cleanly: on PandaSet 002 it
    marks 465 points in 76 frames, 0-37 a frame. Here a frame's curb is every surface point (Road,
    Road Marking and the raised classes) within near_m (XY) and dz_m (height) of a curb point found
    by `curb_truth` in *any* frame of the sequence, moved by the poses, plus its own truth. It is a
    second, clearly named truth for evaluation: it depends on the poses, and needs the whole
    sequence before any frame is scored (call `add` on every frame, then `mark`).
    """

    def __init__(self, rule: SequenceTruthRule = SequenceTruthRule(), frame_rule: CurbTruthRule = CurbTruthRule()):
        self.rule, self.frame_rule = rule, frame_rule
        self._points: list[np.ndarray] = []    # (N_k, 3) m, world frame, each frame's curb points
        self._tree = None

    def add(self, scan: Scan, truth: np.ndarray | None = None) -> np.ndarray:
        """Gather one labelled frame's single-frame curb points; returns its (H, W) bool `curb_truth`."""
        truth = curb_truth(scan, rule=self.frame_rule) if truth is None else truth
        self._points.append(_world(scan, truth))
        self._tree = None
        return truth

    def mark(self, scan: Scan, truth: np.ndarray | None = None, upto: int | None = None) -> np.ndarray:
        """(H, W) bool, the frame's sequence truth: its own truth (given, or by the rule) and every
        surface point near a gathered curb point.

        upto : only the first `upto` gathered frames count (None: all). With `upto` = the frame's
            index + 1 this is what the frame and the earlier ones showed: the part of the sequence
            truth a causal detector could have seen as a curb (the full truth holds later frames too).
        """
        own = curb_truth(scan, rule=self.frame_rule) if truth is None else truth
        if upto is None:     # the whole sequence's tree is kept: every frame is marked against it
            if self._tree is None:
                self._tree = self._tree_of(self._points)
            tree = self._tree
        else:
            tree = self._tree_of(self._points[:max(upto, 0)])
        out = own.copy()
        if tree is None:
            return out
        surface = scan.valid & np.isin(scan.labels, DRIVABLE_IDS + tuple(self.frame_rule.raised_ids))
        surface &= np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) <= self.frame_rule.max_range_m
        q = _world(scan, surface) * self._scale
        d = tree.query(q, distance_upper_bound=self.rule.near_m * (1 + 1e-9))[0]   # (n,) inf beyond
        out[surface] |= d <= self.rule.near_m
        return out

    @property
    def _scale(self) -> list[float]:
        # Height scaled so one ball holds both limits: (dx^2 + dy^2 + (dz k)^2) <= near^2 with
        # k = near / dz, i.e. within near_m XY and dz_m in height.
        return [1.0, 1.0, self.rule.near_m / self.rule.dz_m]

    def _tree_of(self, frames: list[np.ndarray]):
        """A KD-tree over the gathered points of `frames` (scaled by _scale); None without any."""
        from scipy.spatial import cKDTree
        pts = np.concatenate(frames) if frames else np.zeros((0, 3))
        return cKDTree(pts * self._scale) if len(pts) else None


def _world(scan: Scan, mask: np.ndarray) -> np.ndarray:
    """(N, 3) float64 m, world frame, of the scan's cells `mask` (by its 4x4 pose)."""
    return transform_points(scan.pose, scan.xyz[mask].astype(np.float64))
