"""The compiled ground walk (numba) against its NumPy reference: identical masks and heights."""
from __future__ import annotations

import numpy as np
import pytest

from curbnet.stages.ground import GroundConfig, column_ground


def assert_same(xyz: np.ndarray, valid: np.ndarray, cfg: GroundConfig) -> None:
    a = column_ground(xyz, valid, cfg, compiled=True)
    b = column_ground(xyz, valid, cfg, compiled=False)
    for name in ("ground", "weak", "road"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(x, y), f"{name}: {(x != y).sum()} cells differ"
    assert np.array_equal(a.height, b.height), f"height: up to {np.abs(a.height - b.height).max()} m apart"
    assert a.sensor_height == b.sensor_height


@pytest.mark.parametrize("scenario,variation", [("straight", "default"), ("intersection", "unseen"),
                                                ("parked-driveways", "train"), ("curve", "unseen")])
def test_compiled_walk_equals_numpy_on_simulated_streets(scenario, variation):
    from curbnet.sim import simulate
    for scan, _ in simulate(scenario, 2, 11, variation=variation):
        assert_same(scan.xyz, scan.valid, GroundConfig())
        assert column_ground(scan.xyz, scan.valid, GroundConfig()).ground.any()   # not a trivially empty scan


def test_compiled_walk_equals_numpy_on_pandaset(pandaset_seq):
    under = GroundConfig(road_under_harmonics=4, first_road_step=0.05)   # per-column virtual cells
    for i in range(0, len(pandaset_seq), 9):
        s = pandaset_seq[i]
        assert_same(s.xyz, s.valid, GroundConfig())
        assert_same(s.xyz, s.valid, under)
        moved = column_ground(s.xyz, s.valid, under).road
        assert not np.array_equal(moved, column_ground(s.xyz, s.valid, GroundConfig()).road)


def test_compiled_walk_equals_numpy_on_noise_and_other_settings():
    """Invalid cells holding NaN, returns behind the last ground cell, steps and faces everywhere,
    and a config far from the default: every branch of the walk is taken."""
    rng = np.random.default_rng(3)
    h, w = 32, 256
    el = np.deg2rad(np.linspace(2, -25, h))[:, None]
    rr = rng.uniform(2.5, 40, (h, w)).astype(np.float32)
    rr = np.sort(rr, axis=0)[::-1]                                      # far (top rows) to near
    az = np.linspace(-np.pi, np.pi, w, endpoint=False)[None, :]
    z = (-1.8 + rng.choice([0, 0, 0, 0.1, 0.5], (h, w)) + rng.normal(0, 0.02, (h, w))).astype(np.float32)
    xyz = np.stack([rr * np.cos(az), rr * np.sin(az), np.broadcast_to(z, (h, w))], -1).astype(np.float32)
    xyz[:4, :, 2] = (rr[:4] * np.tan(el[:4])).astype(np.float32)        # rows above the horizon
    valid = rng.random((h, w)) > 0.15
    xyz[~valid] = np.nan
    for cfg in (GroundConfig(), GroundConfig(sensor_height=1.7, flat_tol=0.05, obstacle_height=0.2,
                                             back_tol=0.3, burst_m=3.0, foot_m=1.0, foot_lift=0.02,
                                             first_road_step=0.2, road_under_harmonics=4),
                GroundConfig(face_grade=1.0), GroundConfig(face_grade=0.3, flat_tol=0.05)):
        assert_same(xyz, valid, cfg)


def test_compiled_walk_equals_numpy_with_face_grade_beside_a_wall():
    # A barrier 3.4 m beside the HDL-64E, its rows 2-4 cm apart up the face: face_grade takes it off the ground.
    from curbnet.sim import simulate
    frames = list(simulate("driveways", 20, 100, sensor="hdl64"))
    for scan, _ in frames[10:16:5]:
        cfg = GroundConfig(face_grade=1.0)
        assert_same(scan.xyz, scan.valid, cfg)
        barrier = scan.valid & (scan.labels == 11)
        before = column_ground(scan.xyz, scan.valid, GroundConfig()).ground & barrier
        after = column_ground(scan.xyz, scan.valid, cfg).ground & barrier
        assert after.sum() < 0.2 * before.sum() and before.sum() > 500, (before.sum(), after.sum())


def test_compiled_stack_clearing_equals_numpy_beside_a_barrier():
    # The simulated HDL-64E curve street (tuning seed 101) has a 0.8 m barrier 4 m beside the road,
    # which the walk alone calls ground to its top; stack_faces clears it, the same in both versions.
    from curbnet.sim import simulate
    frames = list(simulate("curve", 20, 101, sensor="hdl64"))
    for scan, _ in frames[5:16:10]:
        cfg = GroundConfig(stack_faces=True)
        assert_same(scan.xyz, scan.valid, cfg)
        barrier = scan.valid & (scan.labels == 11)
        before = column_ground(scan.xyz, scan.valid, GroundConfig()).ground & barrier
        after = column_ground(scan.xyz, scan.valid, cfg).ground & barrier
        assert after.sum() < 0.5 * before.sum() and before.sum() > 500, (before.sum(), after.sum())
    # and on random columns with walls, NaN holes and other settings (every branch of the pass)
    rng = np.random.default_rng(8)
    h, w = 40, 128
    rr = np.sort(rng.uniform(2.5, 30, (h, w)).astype(np.float32), axis=0)[::-1]
    wall = rng.random((h, w)) < 0.4
    rr[wall] = np.float32(6.0) + rng.normal(0, 0.02, wall.sum()).astype(np.float32)
    az = np.linspace(-np.pi, np.pi, w, endpoint=False)[None, :]
    z = (-1.8 + np.where(wall, rng.uniform(0, 0.6, (h, w)), 0) + rng.normal(0, 0.01, (h, w))).astype(np.float32)
    xyz = np.stack([rr * np.cos(az), rr * np.sin(az), z], -1).astype(np.float32)
    valid = rng.random((h, w)) > 0.1
    xyz[~valid] = np.nan
    for cfg in (GroundConfig(stack_faces=True), GroundConfig(stack_faces=True, foot_m=0.05, obstacle_height=0.1,
                                                             flat_tol=0.08, face_grade=1.0)):
        assert_same(xyz, valid, cfg)
        assert not np.array_equal(column_ground(xyz, valid, cfg).ground,
                                  column_ground(xyz, valid, GroundConfig(**{**cfg.__dict__, "stack_faces": False})).ground)


def test_compiled_first_row_below_equals_numpy(pandaset_seq):
    """The horizon row the compiled kernel stops at is the NumPy one's: PandaSet frames, a tilted
    mount (rows cross the elevation gradually), and scans with no qualifying row at all."""
    from curbnet.stages.ground import first_row_below
    from curbnet.sim import simulate
    scans = [pandaset_seq[i] for i in range(0, len(pandaset_seq), 7)]
    scans += [s for s, _ in simulate("intersection", 2, 5, variation="unseen")]
    rng = np.random.default_rng(4)
    for s in scans:
        for el in (-3.0, 0.0, 2.0, 5.0, 30.0, 89.0):
            for xyz in (s.xyz, s.xyz + rng.normal(0, 0.5, s.xyz.shape).astype(np.float32)):
                a = first_row_below(xyz, s.valid, el, compiled=True)
                b = first_row_below(xyz, s.valid, el, compiled=False)
                assert a == b, f"elevation {el}: row {a} compiled, {b} NumPy"
    empty = np.zeros((4, 64), bool)
    assert first_row_below(np.zeros((4, 64, 3), np.float32), empty, 2.0, compiled=True) == 4
