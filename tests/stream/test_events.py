"""The hazard state machine: one event per change, on scripted sequences and on detector output."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from curbnet.stream.events import HazardConfig, HazardMonitor, HazardState, Observation, observe, side_gap, step

INF = math.inf
CFG = HazardConfig()


def run_script(frames: list[Observation], cfg: HazardConfig = CFG) -> list[tuple[int, str, str | None]]:
    state, out = HazardState(), []
    for i, obs in enumerate(frames):
        state, events = step(state, obs, cfg)
        out += [(i, kind, side) for kind, side, _ in events]
    return out


def obs(left: bool, right: bool, paused: bool = False, gap_left: float = 3.0, gap_right: float = 3.0) -> Observation:
    return Observation((left, right), (gap_left if left else INF, gap_right if right else INF), paused)


def test_parked_cars_then_intersection_fire_once_per_change():
    # Both curbs seen; the left one hidden behind parked cars (the tracker coasts, then lets go);
    # a one-frame glimpse between two cars; then an intersection: tracking paused, fits gone, resumed.
    script = ([obs(True, True)] * 5                     # 0-4  both curbs
              + [obs(False, True)] * 6                  # 5-10 left lost behind cars
              + [obs(True, True)]                       # 11   a glimpse: no event (debounce 2)
              + [obs(False, True)] * 4                  # 12-15
              + [obs(True, True)] * 4                   # 16-19 left back
              + [obs(True, True, paused=True)] * 3      # 20-22 intersection ahead, fits still there
              + [obs(False, False, paused=True)] * 4    # 23-26 in the crossing: no curbs
              + [obs(True, True)] * 3)                  # 27-29 through: resumed, curbs back
    assert run_script(script) == [
        (1, "curb_found", "left"), (1, "curb_found", "right"),
        (6, "curb_lost", "left"),
        (17, "curb_found", "left"),
        (20, "intersection_ahead", None),
        (24, "curb_lost", "left"), (24, "curb_lost", "right"),
        (27, "intersection_passed", None),
        (28, "curb_found", "left"), (28, "curb_found", "right"),
    ]


def test_nothing_fires_while_nothing_changes():
    assert run_script([obs(True, True)] * 2) == [(1, "curb_found", "left"), (1, "curb_found", "right")]
    assert run_script([obs(True, True)] * 50)[2:] == []
    assert run_script([obs(False, False)] * 50) == []


def test_curb_near_with_hysteresis():
    gaps = [1.0, 0.8, 0.45, 0.55, 0.4, 0.65, 0.75, 0.3, 0.3]   # near_m 0.5, clear above 0.7
    script = [obs(True, False, gap_left=g) for g in gaps]
    assert run_script(script) == [(1, "curb_found", "left"), (2, "curb_near", "left"),
                                  (6, "curb_clear", "left"), (7, "curb_near", "left")]
    # the distance is configurable
    assert (1, "curb_near", "left") in run_script(script, HazardConfig(near_m=0.9))


def test_near_curb_that_is_lost_clears_once():
    script = [obs(True, False, gap_left=0.2)] * 3 + [obs(False, False)] * 3
    assert run_script(script) == [(1, "curb_found", "left"), (1, "curb_near", "left"),
                                  (4, "curb_lost", "left"), (4, "curb_clear", "left")]


def test_gap_from_the_curve():
    cfg = HazardConfig(half_width_m=1.0, near_x=(0.0, 5.0))
    assert side_gap(np.array([0.0, 0.0, 2.5]), "left", cfg) == pytest.approx(1.5)
    assert side_gap(np.array([0.0, 0.0, -1.2]), "right", cfg) == pytest.approx(0.2)
    # a curve drifting toward the ego: its closest point over 0-5 m counts (y(5) = 2.5 - 0.1 * 5)
    assert side_gap(np.array([0.0, -0.1, 2.5]), "left", cfg) == pytest.approx(1.0)
    assert side_gap(np.full(3, np.nan), "left", cfg) == INF


def _result(left, right, left_tracked=None, right_tracked=None, tracking="tracking"):
    nan = np.full(3, np.nan)
    return SimpleNamespace(left=np.asarray(left, float), right=np.asarray(right, float),
                           left_tracked=nan if left_tracked is None else np.asarray(left_tracked, float),
                           right_tracked=nan if right_tracked is None else np.asarray(right_tracked, float),
                           tracking=tracking)


def test_observe_prefers_the_track_and_falls_back_to_the_fit():
    nan = [np.nan] * 3
    o = observe(_result([0, 0, 9.0], nan, left_tracked=[0, 0, 3.0], tracking="tracking"), CFG)
    assert o.present == (True, False) and o.gap_m[0] == pytest.approx(3.0 - CFG.half_width_m) and o.gap_m[1] == INF
    o = observe(_result([0, 0, 4.0], [0, 0, -4.0], tracking="paused"), CFG)     # paused: fits, no tracks
    assert o.present == (True, True) and o.paused


def test_monitor_on_the_simulated_intersection(sim_run):
    _, results = sim_run
    mon = HazardMonitor()
    got = [(i, k, s) for i, (_, r) in enumerate(results) for k, s, _ in mon.update(r)]
    # the detector pauses at frame 2 (see curbnet.stages.tracking: pause_after 3 frames of more roads ahead)
    states = [r.tracking for _, r in results]
    first_pause = states.index("paused")
    assert (first_pause, "intersection_ahead", None) in got
    assert sum(k == "intersection_ahead" for _, k, _ in got) == 1
    assert [(k, s) for _, k, s in got if k == "curb_found"] == [("curb_found", "left"), ("curb_found", "right")]
    assert not [k for _, k, _ in got if k == "curb_lost"]


@pytest.mark.slow
def test_detector_on_parked_cars_and_a_cross_street():
    """A synthetic street: the left curb hidden behind a row of parked vans, then a cross street.

    The vans are 3 m tall: behind 1.5 m cars the detector keeps the left curb to the cross street
    (measured 2026-12-17, on the code of 97e7d2b too), so they no longer hide it. Behind the vans
    it still fits the stretch it saw before them, behind the car, until that stretch is 30 m back
    (`fitting.max_behind`; with the fit gates of 2026-12-18 evening a 1.5 m stretch of weight 2
    fits): so the row runs 47 m and the cross street comes after it (at 40 m it came in the frame
    the curb was lost)."""
    from synthetic_scan import make_scan
    from curbnet.detector import CurbDetector
    det, mon, got = CurbDetector(), HazardMonitor(), []
    for k in range(46):
        s = 1.0 * k                                                   # m travelled (10 m/s, 10 Hz)
        pose = np.eye(4)
        pose[0, 3] = s
        cars = tuple((x0 - s, x0 - s + 4.5, 3.2, 4.9, 3.0) for x0 in np.arange(8.0, 55.0, 5.0))
        scan = make_scan(cars=cars, cross_street=(55.0 - s, 67.0 - s), timestamp=0.1 * k, pose=pose, name=f"{k:03d}", seed=k)
        got += [(k, kind, side) for kind, side, _ in mon.update(det.process(scan))]
    kinds = [(kind, side) for _, kind, side in got]
    assert kinds.count(("curb_lost", "left")) == 1, got
    assert kinds.count(("intersection_ahead", None)) == 1, got
    lost = next(k for k, kind, side in got if kind == "curb_lost")
    ahead = next(k for k, kind, _ in got if kind == "intersection_ahead")
    assert lost < ahead, got

