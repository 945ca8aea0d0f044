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


def test_move_carries_the_covariance_a_turn_swings_slope_uncertainty_into_the_offset():
    from curbnet.stages.tracking import lateral_std
    t = SideTrack(TrackConfig())
    t.step(np.array([0.0, 0.0, 3.0]))
    t.kf.P[:3, :3] = np.diag([1e-8, 1e-2, 1e-4])         # slope uncertain, offset known
    before = lateral_std(t.covariance(), np.array([0.0]))[0]
    T = np.eye(4)
    T[0, 3] = -10.0                                       # the ego drove 10 m forward
    t.move(T)
    after = lateral_std(t.covariance(), np.array([0.0]))[0]
    assert after > 5 * before                             # 10 m of lever arm on a 0.1 slope std
    assert np.allclose(t.covariance(), t.covariance().T)


def test_moved_curves_is_moved_curve_to_the_bit():
    # The batched move (what SideTrack.move runs) against np.polyfit per curve (the reference),
    # over random curves, turns and drives, with the move's own central-difference neighbours.
    from curbnet.stages.tracking import moved_curve, moved_curves
    rng = np.random.default_rng(3)
    for trial in range(300):
        coef = np.array([rng.normal(0, 0.003), rng.normal(0, 0.1), rng.normal(0, 5)])
        yaw = rng.normal(0, 0.05)
        T = np.eye(4)
        T[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
        T[:3, 3] = rng.normal(0, 1, 3)
        curves = [coef] + [coef + s * h * np.eye(3)[k] for k, h in enumerate((1e-5, 1e-4, 1e-3)) for s in (1, -1)]
        want = np.array([moved_curve(c, T, 20.0) for c in curves])
        assert np.array_equal(moved_curves(np.array(curves), T, 20.0), want)
    assert moved_curves(np.zeros((0, 3)), np.eye(4), 20.0).shape == (0, 3)


def test_confidence_from_the_covariance():
    from curbnet.stages.tracking import confidence
    xs = np.linspace(0, 20, 5)
    assert confidence(np.full((3, 3), np.nan), 0.15, xs) == 0.0
    tight = confidence(np.diag([1e-10, 1e-8, 1e-4]), 0.15, xs)       # 1 cm lateral std
    loose = confidence(np.diag([1e-6, 1e-3, 1e-2]), 0.15, xs)        # ~0.7 m at 20 m
    assert tight > 0.99 and loose < 0.3


def test_a_fit_from_behind_is_gated_on_its_support_and_weighs_by_its_covariance():
    # The track's curve and a fit seen only 15-25 m behind agree there but not 20 m ahead (the
    # fit's slope is poorly known): gated on its support it updates the track, and its large
    # covariance keeps the track's slope where it was.
    t = SideTrack(TrackConfig())
    t.step(np.array([0.0, 0.0, 5.0]))
    fit = np.array([0.0, 0.04, 5.8])                     # y = 5 at x = -20, 5.8 at x = 0, 6.6 at 20
    cov = np.diag([1e-8, 1e-3, 0.4])                     # slope and offset ahead poorly pinned
    out = t.step(fit, fit_cov=cov, span=np.array([-25.0, -15.0]))
    assert t.misses == 0                                 # accepted: it agrees where it has data
    assert abs(out[1]) < 0.02 and abs(np.polyval(out, 0.0) - 5.0) < 0.2
    t2 = SideTrack(TrackConfig())
    t2.step(np.array([0.0, 0.0, 5.0]))
    t2.step(fit)                                         # judged ahead (no span): gated out
    assert t2.misses == 1
