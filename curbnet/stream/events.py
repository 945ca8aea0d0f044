"""Hazard events from the per-frame results: a small pure state machine, one event per change.

Per side, the machine keeps whether a curb is there (a fit this frame, or a track) and whether
the ego is near it; for the run, whether tracking is paused at an intersection. `step(state, obs)`
returns the next state and the events of this frame: nothing while nothing changes.

    curb_found / curb_lost     a side's curb appears / is gone for `debounce` frames in a row
    intersection_ahead         the tracker paused (more road segments ahead than behind)
    intersection_passed        it resumed
    curb_near / curb_clear     the gap from the ego's side to a curb fell below near_m / rose
                               above near_m + clear_m (hysteresis), or the curb went away

The tracker already holds a curb through short occlusions (it coasts behind parked cars) and
pauses with hysteresis, so `debounce` only has to absorb single-frame flicker.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..config import require

SIDES = ("left", "right")
FOUND, LOST = "curb_found", "curb_lost"
INTERSECTION_AHEAD, INTERSECTION_PASSED = "intersection_ahead", "intersection_passed"
NEAR, CLEAR = "curb_near", "curb_clear"


@dataclass
class HazardConfig:
    near_m: float = 0.5           # m, gap from the ego's side to a curb below which curb_near fires
    clear_m: float = 0.2          # m, curb_clear fires once the gap exceeds near_m + clear_m
    half_width_m: float = 0.95    # m, sensor (vehicle centre line) to the ego's side
    near_x: tuple = (0.0, 5.0)    # m, x range (sensor frame) over which the gap is the smallest |y|
    debounce: int = 2             # frames in a row a side's curb must be there / gone before found / lost

    def check(self) -> None:
        require(self.near_m >= 0 and self.clear_m >= 0 and self.half_width_m >= 0, "stream.hazards",
                "near_m, clear_m, half_width_m >= 0 m")
        require(len(self.near_x) == 2 and self.near_x[0] <= self.near_x[1], "stream.hazards", "near_x = [x_min, x_max] m")
        require(int(self.debounce) >= 1, "stream.hazards", "debounce >= 1 frame")


@dataclass(frozen=True)
class Observation:
    """What the machine sees of one frame."""
    present: tuple[bool, bool]     # (left, right): a fit this frame or a track
    gap_m: tuple[float, float]     # (left, right) m from the ego's side to the curb; inf: no curb
    paused: bool                   # tracking paused at an intersection


@dataclass(frozen=True)
class HazardState:
    present: tuple[bool, bool] = (False, False)   # debounced: a curb on this side
    streak: tuple[int, int] = (0, 0)              # frames in a row disagreeing with `present`
    near: tuple[bool, bool] = (False, False)      # the ego is near this side's curb
    paused: bool = False


Event = tuple[str, "str | None", dict]           # (type, side or None, detail)


def side_gap(coef: np.ndarray, side: str, cfg: HazardConfig) -> float:
    """m from the ego's side to the curve y = a x^2 + b x + c (sensor frame) over near_x; inf if NaN.

    Left curbs lie at y > 0, right ones at y < 0; a negative gap means the curve runs under the ego.
    """
    if not np.isfinite(coef).all():
        return math.inf
    x = np.linspace(cfg.near_x[0], cfg.near_x[1], 6)           # (6,) m ahead
    y = np.polyval(coef, x)                                     # (6,) m, sensor frame
    toward = y if side == "left" else -y                        # m, away from the centre line
    return float(toward.min() - cfg.half_width_m)


def observe(result, cfg: HazardConfig) -> Observation:
    """The Observation of a CurbResult: the tracked curve where there is one, else this frame's fit."""
    present, gaps = [], []
    for side in SIDES:
        fit, tracked = getattr(result, side), getattr(result, f"{side}_tracked")
        curve = tracked if np.isfinite(tracked).all() else fit
        present.append(bool(np.isfinite(curve).all()))
        gaps.append(side_gap(curve, side, cfg))
    return Observation(tuple(present), tuple(gaps), result.tracking == "paused")


def step(state: HazardState, obs: Observation, cfg: HazardConfig) -> tuple[HazardState, list[Event]]:
    """The next state and this frame's events (empty while nothing changes)."""
    events: list[Event] = []
    if obs.paused != state.paused:
        events.append((INTERSECTION_AHEAD if obs.paused else INTERSECTION_PASSED, None, {}))
    present, streak, near = list(state.present), list(state.streak), list(state.near)
    for i, side in enumerate(SIDES):
        streak[i] = streak[i] + 1 if obs.present[i] != present[i] else 0
        if streak[i] >= cfg.debounce:
            present[i], streak[i] = obs.present[i], 0
            events.append((FOUND if present[i] else LOST, side, {}))
        gap = obs.gap_m[i]
        if not near[i] and present[i] and obs.present[i] and gap < cfg.near_m:
            near[i] = True
            events.append((NEAR, side, {"gap_m": round(gap, 3)}))
        elif near[i] and (not present[i] or (obs.present[i] and gap > cfg.near_m + cfg.clear_m)):
            # a single frame without the curb (debounce) holds the state
            near[i] = False
            events.append((CLEAR, side, {"gap_m": round(gap, 3) if math.isfinite(gap) else None}))
    return replace(state, present=tuple(present), streak=tuple(streak), near=tuple(near), paused=obs.paused), events


class HazardMonitor:
    """The machine's state across a run: `update(result)` -> this frame's events."""

    def __init__(self, cfg: HazardConfig | None = None):
        self.cfg = cfg or HazardConfig()
        self.state = HazardState()

    def update(self, result) -> list[Event]:
        self.state, events = step(self.state, observe(result, self.cfg), self.cfg)
        return events
