import logging

import numpy as np

from curbnet.stages.tracking import PAUSED, TRACKING, CurbTracker, SideTrack, TrackConfig


def test_state_stays_a_column_and_follows_a_drift():
    t = SideTrack(TrackConfig())
    rng = np.random.default_rng(0)
    for k in range(40):
        c = 5.0 + 0.05 * k                              # 0.5 m/s drift at 10 Hz
        out = t.step(np.array([0.001, 0.02, c]) + rng.normal(0, [1e-4, 1e-3, 0.03]))
        assert t.kf.x.shape == (6, 1)
    assert abs(out[2] - c) < 0.1 and abs(t.kf.x[5, 0] - 0.5) < 0.2


def test_misses_then_drop():
    t = SideTrack(TrackConfig(max_misses=2))
    assert np.isnan(t.step(np.full(3, np.nan))).all()
    t.step(np.array([0, 0, 5.0]))
    assert np.isfinite(t.step(np.full(3, np.nan))).all()      # coasts
    t.step(np.full(3, np.nan))
    assert np.isnan(t.step(np.full(3, np.nan))).all()          # dropped after 3 misses
    assert t.kf is None


def test_support_extends_coasting_but_a_disagreeing_fit_does_not():
    none = np.full(3, np.nan)
    t = SideTrack(TrackConfig(max_misses=2, max_coast=5))
    t.step(np.array([0, 0, 5.0]))
    for _ in range(5):                                          # supported: coasts past max_misses
        assert np.isfinite(t.step(none, supported=True)).all()
    assert np.isnan(t.step(none, supported=True)).all()         # ...but not past max_coast
    t = SideTrack(TrackConfig(max_misses=2, max_coast=5))
    t.step(np.array([0, 0, 5.0]))
    other = np.array([0, 0, 8.0])                               # 3 m away: gated out each frame
    for _ in range(2):
        assert abs(t.step(other, supported=True)[2] - 5.0) < 0.1
    out = t.step(other, supported=True)                         # outvoted: the new curb takes over
    assert np.allclose(out, other) and abs(t.kf.x[2, 0] - 8.0) < 1e-9


def test_pauses_at_intersections_and_resumes(caplog):
    tr = CurbTracker(TrackConfig(pause_after=2, resume_after=2))
    fit = np.array([0, 0, 5.0])
    states = []
    with caplog.at_level(logging.INFO, logger="curbnet.stages.tracking"):
        for ahead, behind in [(1, 1)] * 3 + [(2, 1)] * 4 + [(1, 1)] * 4:
            lt, _, st = tr.step(fit, -fit, ahead, behind)
            states.append(st)
            assert np.isfinite(lt).all() == (st == TRACKING)
    assert states[:4] == [TRACKING] * 4          # one frame of "ahead" is not enough
    assert PAUSED in states and states[-1] == TRACKING
    assert "paused" in caplog.text and "resumes" in caplog.text


def test_move_carries_the_curve_into_the_new_frame():
    t = SideTrack(TrackConfig())
    t.step(np.array([0.0, 0.1, 3.0]))                    # y = 0.1 x + 3 in the previous frame
    T = np.eye(4)
    T[0, 3] = -1.0                                       # the ego drove 1 m forward
    t.move(T)
    assert np.allclose(t.kf.x[:3, 0], [0.0, 0.1, 3.1], atol=1e-6)
    yaw = np.radians(5.0)                                # then turned 5 deg left
    R = np.eye(4)
    R[:2, :2] = [[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]]   # previous -> current
    t.move(R)
    assert abs(t.kf.x[1, 0] - np.tan(np.arctan(0.1) - yaw)) < 1e-3
