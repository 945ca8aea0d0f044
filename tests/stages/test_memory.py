import numpy as np
from scipy.spatial import cKDTree

from curbnet.detector import CurbDetector, DetectorConfig
from curbnet.stages.memory import CurbMemory, near_points
from curbnet.stages.roi import roi_mask, split_from_labels
from synthetic_scan import straight_sequence


def _brute(xyz, cells, points, radius, dz):
    """What near_points computes, by a KD-tree over every cell (no grid)."""
    k = np.array([1.0, 1.0, radius / dz])
    d, _ = cKDTree(points * k).query(xyz.reshape(-1, 3).astype(np.float64) * k)
    return (d <= radius).reshape(cells.shape) & cells


def test_near_points_matches_a_kd_tree():
    rng = np.random.default_rng(0)
    xyz = rng.uniform([-30, -30, -2], [30, 30, 0.5], (40, 300, 3)).astype(np.float32)
    cells = rng.random((40, 300)) < 0.7
    # Points near some cells (within and just outside the limits) and far from any.
    pick = xyz.reshape(-1, 3)[rng.choice(xyz.size // 3, 400, replace=False)].astype(np.float64)
    points = np.concatenate([pick + rng.normal(0, 0.06, pick.shape) * [1, 1, 3], rng.uniform(-60, 60, (50, 3))])
    wide = np.concatenate([points, [[-300.0, -250.0, 0.0], [320.0, 280.0, 0.0]]])   # squares wider than GRID_MIN_M
    for radius, dz in ((0.075, 0.3), (0.2, 0.05), (1.5, 1.0)):   # the last: radius beyond the grid's square
        got = near_points(xyz, cells, points, radius, dz)
        want = _brute(xyz, cells, points, radius, dz)
        assert got.sum() > 10 and np.array_equal(got, want), (radius, dz)
        assert np.array_equal(near_points(xyz, cells, wide, radius, dz), want), (radius, dz)


def test_near_points_without_points_or_cells_marks_nothing():
    xyz = np.zeros((4, 5, 3), np.float32)
    assert not near_points(xyz, np.ones((4, 5), bool), np.zeros((0, 3)), 0.1, 0.3).any()
    assert not near_points(xyz, np.zeros((4, 5), bool), np.zeros((3, 3)), 0.1, 0.3).any()


def test_memory_keeps_the_latest_frames_moved_into_the_current_one():
    m = CurbMemory(2)
    back = np.eye(4)
    back[0, 3] = -1.0                       # the ego drove 1 m forward
    for i in range(4):
        m.move(back)
        m.add(np.array([[10.0, float(i), 0.0]]))
    p = m.points()
    assert len(m) == 2 and np.array_equal(p[:, 1], [2.0, 3.0])
    assert np.array_equal(p[:, 0], [9.0, 10.0])   # the older one moved by one more frame
    m.clear()
    assert len(m) == 0 and m.points().shape == (0, 3)
    off = CurbMemory(0)
    off.add(np.ones((3, 3)))
    assert len(off) == 0


def test_the_detector_marks_what_it_found_before_and_its_fits_do_not_change():
    """A curb seen in the last frames marks this frame's cells near it; fits and tracks are as without memory."""
    on = CurbDetector(DetectorConfig(memory_frames=3, memory_m=0.1))
    off = CurbDetector(DetectorConfig(memory_frames=0))
    seen = 0
    for k, scan in enumerate(straight_sequence(5, noise=0.01)):
        before = on.memory.points()
        a, b = on.process(scan), off.process(scan)
        for side in ("left", "right", "left_tracked", "right_tracked"):
            assert np.array_equal(getattr(a, side), getattr(b, side), equal_nan=True)
        assert (b.curb <= a.curb).all()
        # The added cells are exactly the on-road cells within reach of a remembered point (moved
        # into this frame by the registered motion).
        added = a.curb & ~b.curb
        back = np.linalg.inv(on.motion)
        on_road = split_from_labels(scan.labels, roi_mask(scan.xyz, scan.valid, on.config.roi)).on_road
        want = near_points(scan.xyz, on_road & ~b.curb, before @ back[:3, :3].T + back[:3, 3], 0.1, 0.3)
        assert np.array_equal(added, want)
        seen += int(added.sum())
        # Only the frame's own finds are remembered, not what the memory marked.
        assert np.array_equal(on.memory.points()[-int(b.curb.sum()):], scan.xyz[b.curb].astype(np.float64))
    assert seen > 0


def test_the_memory_can_remember_what_was_found_without_the_strip():
    """memory_remembers="found": this frame's crossings, face runs and fit band go into the memory,
    not the cells only the strip marked; "fitted": those and the strip's marks beside a fit;
    "curb" (the default) remembers every curb cell."""
    from dataclasses import replace
    from curbnet import config as config_mod
    from curbnet.errors import CurbnetInputError

    def memories(cfg):
        dets = {k: CurbDetector(replace(cfg, memory_remembers=k)) for k in ("curb", "found", "fitted")}
        for scan in straight_sequence(3, noise=0.01):
            res = {k: d.process(scan) for k, d in dets.items()}
            yield scan, res, {k: d.memory.points() for k, d in dets.items()}

    for k, (scan, res, mem) in enumerate(memories(DetectorConfig(memory_frames=3))):
        if k == 0:   # nothing remembered yet: the same curb; the found cells are some of it
            assert np.array_equal(res["curb"].curb, res["found"].curb)
            assert np.array_equal(mem["curb"], scan.xyz[res["curb"].curb].astype(np.float64))
            assert 0 < len(mem["found"]) < len(mem["curb"])          # the strip's marks are not in it
            assert np.isin(mem["found"].view("f8,f8,f8"), mem["curb"].view("f8,f8,f8")).all()
            # "fitted" adds the strip's marks beside a fit: more than "found", within "curb".
            assert len(mem["found"]) < len(mem["fitted"]) <= len(mem["curb"])
            assert np.isin(mem["found"].view("f8,f8,f8"), mem["fitted"].view("f8,f8,f8")).all()
            assert np.isin(mem["fitted"].view("f8,f8,f8"), mem["curb"].view("f8,f8,f8")).all()
    no_strip = DetectorConfig(memory_frames=3, features=replace(DetectorConfig().features, spread_m=0.0))
    for scan, res, mem in memories(no_strip):    # without the strip both remember the same
        assert np.array_equal(mem["curb"], mem["found"]) and np.array_equal(mem["curb"], mem["fitted"])
    try:
        config_mod.from_dict(DetectorConfig, {"memory_remembers": "all"}, "test")
    except CurbnetInputError as err:
        assert "memory_remembers" in str(err)
    else:
        raise AssertionError("memory_remembers 'all' was accepted")
