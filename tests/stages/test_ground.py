"""The ground model (the label-free split): columns of known profiles, a simulated street, Patchwork++,
and the CNN's refinement of the split."""
from __future__ import annotations

import numpy as np
import pytest

from curbnet import classes as C
from curbnet.metrics import scored_cells
from curbnet.stages.ground import GroundConfig, GroundModeller, column_ground, sensor_height
from curbnet.stages.roi import SplitConfig, split_from_ground


def profile_scan(points: list[tuple[float, float]], w: int = 8):
    """(H, W, 3) xyz and valid of W identical columns through (r, z) points, nearest first (rows
    bottom-up), looking along +x; rows highest first as in a Scan."""
    p = np.array(points, np.float32)[::-1]                              # highest row first
    h = len(p)
    xyz = np.zeros((h, w, 3), np.float32)
    az = np.deg2rad(np.linspace(-2, 2, w))
    xyz[..., 0] = p[:, :1] * np.cos(az)
    xyz[..., 1] = p[:, :1] * np.sin(az)
    xyz[..., 2] = p[:, 1:2]
    return xyz, np.ones((h, w), bool)


def road(r0: float, r1: float, step: float, z: float = -1.8) -> list[tuple[float, float]]:
    return [(r, z) for r in np.arange(r0, r1, step)]


def test_curb_and_sidewalk_are_ground_the_face_weak():
    pts = road(4, 10, 0.5) + [(10.0, -1.72), (10.05, -1.65)] + road(10.5, 14, 0.5, -1.65)
    xyz, valid = profile_scan(pts)
    g = column_ground(xyz, valid, GroundConfig(sensor_height=1.8))
    col = g.ground[::-1, 0]                                             # nearest first
    assert col.all()
    weak = g.weak[::-1, 0]
    assert weak[12:14].any() and not weak[:12].any()                    # only the face (and its top) is weak
    assert g.height[::-1, 0][12:14].max() > 0.1                         # the face stands above the road


def test_a_sensor_height_read_low_keeps_the_road_a_sidewalk_first_ends_it():
    """The first link starts at the virtual cell under the sensor: with first_road_step 0.2 a height
    estimate 10 cm too low (002 past a crown) does not end the road there, a sidewalk 25 cm up
    does; later links keep road_step. By default (first_road_step = road_step) the road ends at
    the first cell."""
    keep = dict(first_road_step=0.2)
    plain = column_ground(*profile_scan(road(4, 14, 0.5, -1.8)), GroundConfig(sensor_height=1.9, **keep))
    assert plain.road[::-1, 0].all()
    default = column_ground(*profile_scan(road(4, 14, 0.5, -1.8)), GroundConfig(sensor_height=1.9))
    assert default.road[::-1, 0].sum() == 1                            # the first cell only
    side = column_ground(*profile_scan(road(4, 14, 0.5, -1.55)), GroundConfig(sensor_height=1.8, **keep))
    assert side.ground.all() and side.road[::-1, 0].sum() == 1          # ground, not the ego's road
    curb = road(4, 8, 0.5) + road(8.5, 14, 0.5, -1.7)                   # a 10 cm step at 8.25 m
    later = column_ground(*profile_scan(curb), GroundConfig(sensor_height=1.8, **keep))
    assert later.road[::-1, 0].tolist() == [True] * 8 + [False] * 11


def test_the_road_under_the_sensor_follows_the_first_cells_not_a_sidewalk_block():
    """A crowned road seen all round (the first ring at 4.3 m, 6 cm lower to the sides than ahead),
    with the sensor height read 10 cm low, and a sidewalk 15 cm up over a third of the azimuths
    (the ego beside the curb: the lowest ring lands on it there, as on the simulated curve). The
    virtual cell follows the road (road_under): every road column keeps its road beyond the first
    cell, no sidewalk column does; one plane at the estimated height loses the road."""
    w, rings = 720, np.array([4.3, 5.5, 7.0, 9.0, 12.0])                # m, nearest first
    az = np.linspace(-np.pi, np.pi, w, endpoint=False)
    side = (az > -2.2) & (az < -0.1)                                    # right of the ego, about 120 deg
    crown = -0.06 * np.abs(np.sin(az))                                  # m, lower to the sides
    z = -1.8 + crown[None, :] + np.where(side, 0.15, 0.0)[None, :] + 0 * rings[:, None]
    xyz = np.zeros((rings.size, w, 3), np.float32)                      # rows highest (farthest) first
    xyz[..., 0] = (rings[::-1, None] * np.cos(az))
    xyz[..., 1] = (rings[::-1, None] * np.sin(az))
    xyz[..., 2] = z[::-1]
    valid = np.ones((rings.size, w), bool)
    cfg = GroundConfig(sensor_height=1.9, min_range=2.0, max_elevation_deg=90.0, road_under_harmonics=4)
    g = column_ground(xyz, valid, cfg)
    beyond = g.road[:-1]                                                # rows past the first cell
    assert g.ground.all()
    assert beyond[:, ~side].all() and not beyond[:, side].any()
    plane = column_ground(xyz, valid, GroundConfig(sensor_height=1.9, min_range=2.0, max_elevation_deg=90.0))
    assert plane.road[:-1][:, ~side].mean() < 0.5


def test_a_car_is_not_ground_its_foot_neither_the_road_beyond_is():
    car = [(8.0, -1.8 + dz) for dz in (0.1, 0.25, 0.4, 0.55, 0.7, 0.9, 1.1, 1.3)]
    pts = road(4, 8, 0.5) + car + road(14, 20, 1.0)
    xyz, valid = profile_scan(pts)
    g = column_ground(xyz, valid, GroundConfig(sensor_height=1.8))
    col = g.ground[::-1, 0]
    n_road = len(road(4, 8, 0.5))
    assert col[:n_road].all()
    assert not col[n_road:n_road + len(car)].any()                      # the car and its lowest returns
    assert col[n_road + len(car):].all()                                # the road seen beyond it


def test_a_wall_right_behind_the_first_returns():
    """A column whose first return is already a car's side (a car beside the ego) has no ground."""
    pts = [(3.0, -1.8 + dz) for dz in (0.3, 0.5, 0.7, 0.9)]
    xyz, valid = profile_scan(pts)
    g = column_ground(xyz, valid, GroundConfig(sensor_height=1.8))
    assert not g.ground.any()


def wall_climb() -> tuple[list[tuple[float, float]], int]:
    """A road up to a wall at 4 m, then the wall sampled every 2.5-4 cm up to 0.5 m, at ranges
    2 cm apart (rows 2-4 cm apart at one range, as an HDL-64E's lowest rows hit a barrier):
    the points, and how many are road."""
    rng = np.random.default_rng(5)
    base = road(2.5, 4.0, 0.25)
    dz = np.cumsum(rng.uniform(0.025, 0.04, 16))
    wall = [(4.0 + float(rng.uniform(-0.02, 0.02)), -1.8 + float(h)) for h in dz]
    return base + wall, len(base)


def test_a_wall_climbed_in_small_steps_is_not_ground_with_stack_faces():
    pts, n_road = wall_climb()
    xyz, valid = profile_scan(pts)
    plain = column_ground(xyz, valid, GroundConfig(sensor_height=1.8)).ground[::-1, 0]
    assert plain[n_road + 4:].sum() >= 4                               # the walk alone climbs part of it
    g = column_ground(xyz, valid, GroundConfig(sensor_height=1.8, stack_faces=True))
    col = g.ground[::-1, 0]
    assert col[:n_road].all()                                           # the road stays
    assert not col[n_road + 1:].any()                                   # of the wall only its lowest cell (its foot)
    assert not g.road[::-1, 0][n_road + 1:].any() and not g.weak[::-1, 0][n_road + 1:].any()


def test_stack_faces_keeps_a_curb_and_its_sidewalk():
    pts = road(4, 10, 0.5) + [(10.0, -1.72), (10.01, -1.65), (10.02, -1.58)] + road(10.5, 14, 0.5, -1.58)
    xyz, valid = profile_scan(pts)
    a = column_ground(xyz, valid, GroundConfig(sensor_height=1.8))
    b = column_ground(xyz, valid, GroundConfig(sensor_height=1.8, stack_faces=True))
    assert a.ground.all() and np.array_equal(a.ground, b.ground) and np.array_equal(a.weak, b.weak)


def test_sensor_height_is_estimated_on_any_mounting():
    for h in (1.5, 1.73, 2.2):
        xyz, valid = profile_scan(road(3, 12, 0.4, -h), w=64)
        r = np.hypot(xyz[..., 0], xyz[..., 1])
        assert abs(sensor_height(xyz[..., 2], r, valid, GroundConfig()) - h) <= 0.05
        assert column_ground(xyz, valid, GroundConfig()).ground.all()


@pytest.fixture(scope="module")
def street():
    from curbnet.sim import simulate
    return next(iter(simulate("straight", 1, 7)))


def test_simulated_street_ground_matches_the_labels(street):
    scan, truth = street
    near = scored_cells(scan.xyz, scan.valid)
    g = column_ground(scan.xyz, scan.valid, GroundConfig())
    on = np.isin(scan.labels, C.ON_ROAD_IDS) & near
    gm = g.ground & near
    assert (gm & on).sum() / gm.sum() > 0.95                            # precision against the labels
    assert (gm & on).sum() / on.sum() > 0.97                            # recall
    assert g.ground[truth.curb].mean() > 0.95                           # the curb itself is on-road
    assert abs(g.sensor_height - scan.pose[2, 3] + 0.0) < 1.0          # (world z of a flat street ~ mount)


def test_patchwork_runs_silently_and_resets(street, capfd):
    pytest.importorskip("pypatchworkpp")
    scan, _ = street
    gm = GroundModeller(GroundConfig(method="patchwork"))
    a = gm(scan.xyz, scan.valid)
    gm.reset()
    b = gm(scan.xyz, scan.valid)
    out = capfd.readouterr()
    assert out.out == ""                                               # its construction message is swallowed
    on = np.isin(scan.labels, C.ON_ROAD_IDS) & scan.valid
    assert (a.ground & on).sum() / max(a.ground.sum(), 1) > 0.8 and (a.ground == b.ground).all()


def test_cnn_refines_only_weak_ground():
    from curbnet.stages.ground import GroundModel
    h, w = 4, 6
    ground = np.ones((h, w), bool)
    weak = np.zeros((h, w), bool)
    weak[1] = True
    gm = GroundModel(ground, weak, np.zeros((h, w), np.float32), 1.8)
    valid = np.ones((h, w), bool)
    labels = np.full((h, w), C.CAR, np.uint8)                            # the CNN calls everything a car...
    sure = np.ones((h, w), np.float32)
    s = split_from_ground(gm, valid, valid, labels, sure, SplitConfig())
    assert (s.on_road == ~weak).all()                                   # ...it takes back the weak row only
    unsure = np.full((h, w), 0.9 * SplitConfig().veto_confidence, np.float32)
    assert split_from_ground(gm, valid, valid, labels, unsure, SplitConfig()).on_road.all()
    side = np.full((h, w), C.SIDEWALK, np.uint8)
    s = split_from_ground(gm, valid, valid, side, sure, SplitConfig())
    assert s.on_road.all() and not s.drivable.any()                     # sidewalk: on-road, not drivable
    plain = split_from_ground(gm, valid, valid)
    assert plain.on_road.all() and plain.drivable.all() and not plain.off_road.any()   # (no road given: all)
