"""The synthetic Pandar64 generator: determinism, exact curb truth, occlusion, gaps, files, labels."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.spatial import cKDTree

from curbnet import classes as C
from curbnet.io.organized import OrganizedSequence
from curbnet.sim import SCENARIOS, SimTruth, build_scene, read_truth, render, simulate, write_sequence
from curbnet.sim.scene import JUNCTION


def _world(scan) -> np.ndarray:
    """(N, 3) world xyz of the scan's valid points."""
    p = scan.xyz[scan.valid].astype(np.float64)
    return p @ scan.pose[:3, :3].T + scan.pose[:3, 3]


def _curb_surface(scene, s_mid: float, reach: float = 45.0, ds: float = 0.02) -> np.ndarray:
    """(M, 3) world points densely sampled on every curb face, built forward from the scene's parameters."""
    out = []
    for side, sgn in ((0, -1.0), (1, 1.0)):
        hw, crown, hc, run = scene.sides[side, :4]
        u = np.linspace(0.0, 1.0, max(int(np.hypot(run, hc) / 0.005), 2))  # across the face, <= 5 mm
        gaps = [g for g in scene.gaps if g.side == side]
        s = np.arange(s_mid - reach, s_mid + reach, ds)
        s = s[~np.any([np.abs(s - g.centre) < g.half for g in gaps], axis=0)] if gaps else s
        ss, uu = np.meshgrid(s, u)
        out.append(np.column_stack([scene.road.to_world(ss.ravel(), sgn * (hw + uu.ravel() * run)), -crown + uu.ravel() * hc]))
        for g in gaps:
            if g.kind != JUNCTION:
                continue
            d = sgn * np.arange(hw, hw + reach, ds)
            for end in (-1.0, 1.0):  # the side road's two curbs, facing into the opening
                dd, uu = np.meshgrid(d, u)
                s_face = g.centre + end * (g.half + uu.ravel() * run)
                out.append(np.column_stack([scene.road.to_world(s_face, dd.ravel()), -crown + uu.ravel() * hc]))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def straight():
    return list(simulate("straight", 2, 3))


@pytest.fixture(scope="module")
def junction():
    scene = build_scene("intersection", 0, 1)
    scan, truth = render(scene, 0, np.random.default_rng(0))
    return scene, scan, truth


def test_scenarios_are_documented():
    assert {"straight", "curve", "s-curve", "intersection", "parked-cars", "driveways", "random"} <= set(SCENARIOS)
    assert all(len(v) > 20 for v in SCENARIOS.values())


def test_same_seed_same_scans_other_seed_differs(straight):
    again = list(simulate("straight", 2, 3))
    for (a, ta), (b, tb) in zip(straight, again):
        assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.labels, b.labels)
        assert np.array_equal(a.intensity, b.intensity) and np.array_equal(a.pose, b.pose)
        assert np.array_equal(ta.curb, tb.curb) and np.array_equal(ta.left, tb.left)
    other, _ = next(iter(simulate("straight", 1, 4)))
    assert not np.array_equal(other.xyz, straight[0][0].xyz)


def test_scan_fields(straight):
    scan, truth = straight[1]
    assert scan.xyz.dtype == np.float32 and scan.shape == (64, 1856) and scan.name == "001"
    assert scan.timestamp == pytest.approx(0.1)
    r = scan.range[scan.valid]
    assert 0.5 < r.min() and r.max() <= 200.05
    assert not scan.valid[:3].all()  # the sky gives no return
    assert 1.65 < scan.pose[2, 3] < 2.0  # mounted 1.8-2.0 m above a road whose crown peaks at z = 0
    for side in (truth.left, truth.right):
        assert side.ndim == 2 and side.shape[1] == 2 and np.isfinite(side).all()
    assert truth.left[:, 1].min() > 0 > truth.right[:, 1].max()  # left curb to the left, right to the right
    assert truth.left[:, 0].min() < -9 and truth.left[:, 0].max() > 39  # from 10 m behind to 40 m ahead


def test_mask_points_lie_on_the_curb_surface(junction):
    scene, scan, truth = junction
    assert truth.curb.sum() > 200
    assert not (truth.curb & ~scan.valid).any()
    surf = _curb_surface(scene, float(scene.ego_s[0]))
    pts = (truth.curb[scan.valid])
    world = _world(scan)[pts]
    near = np.linalg.norm(scan.xyz[truth.curb][:, :2], axis=1) < 40
    dist, _ = cKDTree(surf).query(world[near])
    assert dist.max() <= 0.1 + 0.01  # 0.1 m, plus the sampling of the reference surface


def test_car_in_front_of_the_curb_hides_it():
    scene = build_scene("straight", 5, 1)
    keep = ~np.isin(scene.static.boxes["label"], (C.CAR, C.TRUCK))
    scene.static.boxes = {k: v[keep] for k, v in scene.static.boxes.items()}
    scene.movers = []
    hw = scene.sides[0, 0]
    s_car, d_car = float(scene.ego_s[0]) + 8.0, -(hw - 0.3 - 0.9)
    gap_free = all(abs(s_car - g.centre) > g.half + g.margin + 3 for g in scene.gaps if g.side == 0)
    assert gap_free, "the test car must stand at a real curb"
    bare, bare_truth = render(scene, 0, np.random.default_rng(1))

    with_car = copy.copy(scene)
    b = scene.static.boxes
    xy = scene.road.to_world(np.array([s_car]), np.array([d_car]))
    with_car.static = copy.copy(scene.static)
    with_car.static.boxes = {
        "centre": np.vstack([b["centre"], [[xy[0, 0], xy[0, 1], 0.25 + 0.7]]]),
        "half": np.vstack([b["half"], [[2.3, 0.9, 0.7]]]), "yaw": np.append(b["yaw"], scene.road.frame(np.array(s_car))[1]),
        "label": np.append(b["label"], C.CAR).astype(np.uint8), "intensity": np.append(b["intensity"], 30.0)}
    scan, truth = render(with_car, 0, np.random.default_rng(1))
    on_car = scan.labels == C.CAR
    shadow = on_car & bare_truth.curb
    assert shadow.sum() > 10, "the car must stand between the sensor and some curb points"
    assert not truth.curb[shadow].any()
    assert not np.isin(scan.labels[shadow], (C.ROAD, C.SIDEWALK)).any()  # no curb returns through the car
    assert truth.curb.sum() < bare_truth.curb.sum()


def test_intersection_gap_has_no_curb_truth(junction):
    scene, scan, truth = junction
    pose = scan.pose
    for side, pts, seg in ((1, truth.left, truth.left_segment), (0, truth.right, truth.right_segment)):
        gaps = [g for g in scene.gaps if g.side == side and g.kind == JUNCTION
                and -10 < g.centre - scene.ego_s[0] < 35]
        assert gaps, "the intersection scenario has an opening ahead on both sides"
        z = np.full(len(pts), -scene.mount_m)  # curb bottoms lie about a mount height below the sensor
        world = np.column_stack([pts, z]) @ pose[:3, :3].T + pose[:3, 3]
        s, _ = scene.road.lookup(world[:, 0], world[:, 1])
        for g in gaps:
            assert not (np.abs(s - g.centre) < g.half - 0.1).any()
            assert (s < g.centre).any() and (s > g.centre).any()  # the curb ends and resumes
        assert len(truth.segments("left" if side else "right")) >= 2
        assert np.all(np.diff(seg) >= 0)
    # no mask point on the main curb line inside an opening
    w = _world(scan)[truth.curb[scan.valid]]
    s, d = scene.road.lookup(w[:, 0], w[:, 1])
    for g in scene.gaps:
        if g.kind == JUNCTION:
            sgn = 1 if g.side else -1
            inside = (np.abs(s - g.centre) < g.half - 0.2) & (np.abs(sgn * d - scene.sides[g.side, 0]) < 0.3)
            assert not inside.any()


def test_organized_files_round_trip(tmp_path):
    out = write_sequence(tmp_path / "seq", "driveways", 2, 11)
    seq = OrganizedSequence(out)
    assert seq.names == ["000", "001"]
    for (scan, truth), back in zip(simulate("driveways", 2, 11), seq):
        assert np.array_equal(scan.valid, back.valid)
        assert np.array_equal(scan.xyz, back.xyz)
        assert np.array_equal(scan.intensity, back.intensity)
        assert np.array_equal(scan.labels, back.labels)
        assert np.array_equal(scan.pose, back.pose) and scan.timestamp == back.timestamp
        t2 = read_truth(out, scan.name)
        assert isinstance(t2, SimTruth)
        for f in ("curb", "left", "right", "left_segment", "right_segment"):
            assert np.array_equal(getattr(truth, f), getattr(t2, f))


def test_labels_sanity(junction):
    scene, scan, truth = junction
    lab = scan.labels
    assert ((lab == 0) == ~scan.valid).all()
    for cls in (C.ROAD, C.ROAD_MARKING, C.SIDEWALK, C.GROUND, C.BUILDINGS, C.VEGETATION):
        assert (lab == cls).sum() > 100, C.NAMES[cls]
    inten = scan.intensity
    assert np.median(inten[lab == C.ROAD_MARKING]) > 3 * np.median(inten[lab == C.ROAD])
    # mask points halfway up a curb face are face returns: labelled Sidewalk, as annotators do
    w = _world(scan)
    m = truth.curb[scan.valid]
    s, d = scene.road.lookup(w[m, 0], w[m, 1])
    side = (d >= 0).astype(int)
    e, hc = -scene.sides[side, 1], scene.sides[side, 2]
    mid_face = (w[m, 2] > e + 0.35 * hc) & (w[m, 2] < e + 0.65 * hc)
    assert mid_face.sum() > 5
    assert (lab[scan.valid][m][mid_face] == C.SIDEWALK).all()
    assert np.isin(lab[truth.curb], (C.ROAD, C.ROAD_MARKING, C.SIDEWALK)).all()


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["curve", "s-curve", "parked-cars", "random"])
def test_every_scenario_renders_with_exact_mask(scenario):
    scene = build_scene(scenario, 2, 1)
    scan, truth = render(scene, 0, np.random.default_rng(2))
    assert (scan.labels == C.ROAD).sum() > 1000
    world = _world(scan)[truth.curb[scan.valid]]
    near = np.linalg.norm(scan.xyz[truth.curb][:, :2], axis=1) < 40
    if near.any():
        dist, _ = cKDTree(_curb_surface(scene, float(scene.ego_s[0]))).query(world[near])
        assert dist.max() <= 0.11


def test_variations_draw_inside_their_ranges_and_unseen_lies_outside_train():
    from curbnet.errors import CurbnetInputError
    from curbnet.sim.scenarios import VARIATIONS
    train, unseen = VARIATIONS["train"], VARIATIONS["unseen"]
    for name in ("curb_h", "crown", "cross_slope", "mount_m", "tilt_deg", "range_noise", "row_drop_p", "intensity_gain"):
        lo, hi = getattr(train, name)
        ulo, uhi = getattr(unseen, name)
        assert ulo >= hi or uhi <= lo, name                       # every generalization parameter is outside training
                                                                  # (a shared end point has probability 0)
    plain = build_scene("curve", 4, 3)
    for seed in range(2):   # building a scene takes seconds: two draws per variation
        s = build_scene("curve", seed, 3, "train")
        assert np.all((s.sides[:, 2] >= 0.04) & (s.sides[:, 2] <= 0.25)) and 1.5 <= s.mount_m <= 2.2
        assert abs(s.cross_slope) <= 0.04 and max(map(abs, s.mount_tilt)) <= np.deg2rad(2.0) + 1e-9
        u = build_scene("curve", seed, 3, "unseen")
        assert np.all(u.sides[:, 2] > 0.25) and u.mount_m > 2.2 and abs(u.cross_slope) > 0.04
    again = build_scene("curve", 4, 3)
    assert np.array_equal(plain.sides, again.sides) and plain.cross_slope == 0.0 and plain.mount_tilt == (0.0, 0.0)
    with pytest.raises(CurbnetInputError, match="variation"):
        build_scene("curve", 0, 3, "nope")


def test_randomized_street_keeps_exact_truth():
    """Cross-slope, mount tilt and height: the curb mask still lies on the curb lines, the road under the sensor."""
    scene = build_scene("straight", 2, 2, "train")
    scan, truth = render(scene, 0, np.random.default_rng(0))
    near = truth.curb & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) < 20)
    lines = np.concatenate([truth.left, truth.right])
    d, _ = cKDTree(lines).query(scan.xyz[near][:, :2].astype(np.float64))
    # a sloped face spreads the curb over its horizontal run (sides[:, 3], up to ~0.7 m at 20 deg)
    assert near.sum() > 50 and np.median(d) < 0.15 + scene.sides[:, 3].max()
    road = scan.valid & (scan.labels == C.ROAD) & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) < 6)
    assert abs(-np.median(scan.xyz[..., 2][road]) - scene.mount_m) < 0.15
    assert scan.valid.mean() > 0.5


def test_road_patches_raise_only_the_road_and_change_nothing_else():
    # The "patched" variation is the plain street plus raised stretches of road: inside a patch the
    # ground stands its height higher (ramped at its edges), labels stay Road, and everything else
    # (curbs, objects, the ego's track) is the plain scene's.
    from curbnet.sim.scenarios import build_scene
    plain, patched = build_scene("straight", 100, 20), build_scene("straight", 100, 20, "patched")
    assert len(plain.patches) == 0 and len(patched.patches) >= 1
    assert np.array_equal(plain.sides, patched.sides) and np.array_equal(plain.ego_s, patched.ego_s)
    assert np.array_equal(plain.static.boxes["centre"], patched.static.boxes["centre"])
    s0, s1, d0, d1, height, ramp = patched.patches[0]
    rng = np.random.default_rng(0)
    s = rng.uniform(s0 - 5, s1 + 5, 4000)
    d = rng.uniform(-15, 15, 4000)
    h0, lab0, _ = plain.ground(s, d, with_labels=True)
    h1, lab1, _ = patched.ground(s, d, with_labels=True)
    assert np.array_equal(lab0, lab1)
    inner = (s > s0 + ramp) & (s < s1 - ramp) & (d > d0 + ramp) & (d < d1 - ramp)
    others = patched.patch_height(s, d) - height * inner            # other patches overlapping this one
    assert np.allclose((h1 - h0)[inner & (others == 0)], height)
    off = patched.patch_height(s, d) == 0
    assert off.any() and np.array_equal(h1[off], h0[off])
    assert np.all(h1 >= h0 - 1e-12) and patched.z_bounds[1] >= plain.z_bounds[1]
