"""Named street scenarios. Each is a recipe of distributions; the seed fixes every draw.

The ego drives along +s in the right-hand lanes (d < 0), starting START_S metres into the
road so 200 m of street lie behind it as well as ahead.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from .. import classes as C
from .. import pandar64
from .road import build_centreline
from .scene import CUT, JUNCTION, Gap, Mover, Objects, Scene

START_S = 220.0
TAIL_M = 240.0

SCENARIOS: dict[str, str] = {
    "straight": "Straight two-way street, curbs 8-25 cm on both sides, sparse parking and traffic, "
                "trees, poles and building facades.",
    "curve": "One bend of radius 30-300 m (left or right) between straights, the ego mid-curve.",
    "s-curve": "Two opposite bends of radius 60-200 m back to back.",
    "intersection": "Straight street with a 4-way intersection 25 m ahead and a T junction 90 m "
                    "ahead: curbs end at the openings, turn into the side roads and resume.",
    "parked-cars": "Parking lanes on both sides densely filled with cars and trucks that hide "
                   "most of the curb, plus moving traffic.",
    "driveways": "Frequent curb cuts at driveways (curb lowered to a 2 cm lip, a ramp labelled Road).",
    "parked-driveways": "Parking lanes densely filled with cars, between frequent driveway cuts: the curb "
                        "shows in short stretches between cars and dips at every driveway.",
    "random": "Everything drawn from distributions: road shape, widths, curb heights and faces, "
              "gaps, objects, traffic, lane changes; for training.",
}


@dataclass(frozen=True)
class Variation:
    """Ranges of the scene and sensor parameters a variation draws from (each (lo, hi), uniform).

    "default" is the plain street every scenario had before (its draws come from the scenario's
    own generator, so those scenes are unchanged); the others redraw what they set from a second
    generator of the same seed. "train" is the domain randomization the CNN trains on; "unseen"
    lies outside the training ranges on every parameter (the generalization set: higher curbs,
    steeper crowns and cross-slopes, a higher and more tilted mount, noisier ranges). "patched" is
    the plain street with raised stretches of road (`road_patches`), which no other variation has.
    """

    curb_h: tuple = (0.08, 0.25)        # m, curb height
    sloped_p: float = 0.3               # probability that a curb face is sloped...
    face_deg: tuple = (25.0, 50.0)      # deg, ...at this angle (else vertical, 1-3 cm run)
    crown: tuple = (0.03, 0.10)         # m, road centre above its edges
    cross_slope: tuple = (0.0, 0.0)     # 1, |grade| of the road across, toward a random side
    mount_m: tuple = (1.8, 2.0)         # m, sensor above the road
    tilt_deg: tuple = (0.0, 0.0)        # deg, |pitch| and |roll| of the mount, random signs
    range_noise: tuple = (0.02, 0.02)   # m, range noise std
    row_drop_p: tuple = (0.0, 0.0)      # probability a beam misses a frame
    intensity_gain: tuple = (1.0, 1.0)  # reflectivity scale of the whole scene (another sensor's unit)...
    material_gain: tuple = (1.0, 1.0)   # ...and of each material on top of it
    parking_p: float = -1.0             # probability of parking lanes (-1: the scenario's own choice)
    default: bool = False               # the plain street: nothing redrawn
    road_patches: float = 0.0           # road patches per 100 m of road (0: none; drawn from a generator
                                        # of their own, so the rest of the scene is as without them)...
    patch_h: tuple = (0.03, 0.10)       # m, ...each this much above the road...
    patch_ramp: tuple = (0.3, 1.5)      # m, ...rising over this at its edges (a repair: sharp; a speed table: long)...
    patch_len: tuple = (3.0, 12.0)      # m, ...this long along the road...
    patch_width: tuple = (1.5, 7.0)     # m, ...and this wide, anywhere across the road


VARIATIONS: dict[str, Variation] = {
    "default": Variation(default=True),
    "train": Variation(curb_h=(0.04, 0.25), sloped_p=0.4, face_deg=(20.0, 60.0), crown=(0.0, 0.12),
                       cross_slope=(0.0, 0.04), mount_m=(1.5, 2.2), tilt_deg=(0.0, 2.0), range_noise=(0.01, 0.035),
                       row_drop_p=(0.0, 0.05), intensity_gain=(0.3, 3.0), material_gain=(0.6, 1.6), parking_p=0.5),
    "unseen": Variation(curb_h=(0.26, 0.32), sloped_p=0.3, face_deg=(60.0, 70.0), crown=(0.13, 0.16),
                        cross_slope=(0.045, 0.06), mount_m=(2.25, 2.4), tilt_deg=(2.0, 2.5), range_noise=(0.035, 0.045),
                        row_drop_p=(0.05, 0.08), intensity_gain=(3.5, 5.0), material_gain=(0.5, 1.8)),
    # The plain street with patched and raised stretches of road (Scene.patches): real roads rise and
    # fall by a few cm where the simulator's are planes, and a label-free step test must not call that a curb.
    "patched": Variation(default=True, road_patches=4.0),
}


def _rng(scenario: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(scenario.encode()), int(seed)])


def _vary(scene: Scene, var: Variation, rng: np.random.Generator) -> None:
    """Redraw the scene parameters a variation sets (in place, before objects are placed)."""
    u = lambda r: float(rng.uniform(*r))   # noqa: E731
    for k in range(2):
        hc = u(var.curb_h)
        run = hc / np.tan(np.deg2rad(u(var.face_deg))) if rng.random() < var.sloped_p else float(rng.uniform(0.01, 0.03))
        scene.sides[k, 1:4] = [u(var.crown), hc, run]
    scene.cross_slope = u(var.cross_slope) * float(rng.choice([-1.0, 1.0]))
    scene.mount_m = u(var.mount_m)
    scene.mount_tilt = tuple(float(np.deg2rad(u(var.tilt_deg)) * rng.choice([-1.0, 1.0])) for _ in range(2))
    scene.range_noise = u(var.range_noise)
    scene.row_drop_p = u(var.row_drop_p)
    gain = u(var.intensity_gain)
    scene.ground_gain = (gain * rng.uniform(*var.material_gain, 14)).astype(np.float32)   # (14,) by class id
    scene.object_gain = gain


def _vary_objects(objs: Objects, gain: float, var: Variation, rng: np.random.Generator) -> None:
    """Object reflectivities in the variation's unit: a scene gain and a per-class factor."""
    per_class = rng.uniform(*var.material_gain, 14)                     # (14,) by class id
    for kind in (objs.boxes, objs.cylinders, objs.spheres):
        if len(kind.get("label", [])):
            kind["intensity"] = np.clip(kind["intensity"] * gain * per_class[kind["label"]], 0.0, None)


def _road_patches(half_widths: np.ndarray, s0: float, s1: float, var: Variation,
                  rng: np.random.Generator) -> np.ndarray:
    """(P, 6) road patches (Scene.patches) along s0..s1 (m): var.road_patches per 100 m, each inside
    the road (half widths (2,) m, right and left) with its length, width, height and ramp from var."""
    n = int(rng.poisson(var.road_patches * (s1 - s0) / 100.0))
    out = np.zeros((n, 6))
    for i in range(n):
        length, width = rng.uniform(*var.patch_len), rng.uniform(*var.patch_width)
        lo, hi = -half_widths[0] + 0.3, half_widths[1] - 0.3 - width      # m of d, clear of the gutters
        d0 = rng.uniform(lo, max(lo, hi))
        a = rng.uniform(s0, s1 - length)
        out[i] = [a, a + length, d0, min(d0 + width, half_widths[1] - 0.3), rng.uniform(*var.patch_h),
                  rng.uniform(*var.patch_ramp)]
    return out


def _pieces(kind: str, rng: np.random.Generator, travel: float) -> list[tuple[float, float]]:
    """(length, curvature) pieces of the centreline for a road shape."""
    head = START_S - 20.0
    if kind == "straight":
        return [(START_S + travel + TAIL_M, 0.0)]
    if kind == "curve":
        r = float(np.exp(rng.uniform(np.log(30.0), np.log(300.0))))
        turn = np.deg2rad(rng.uniform(50, 90)) if r < 80 else min(np.deg2rad(rng.uniform(30, 60)), 150.0 / r)
        sign = rng.choice([-1.0, 1.0])
        return [(head, 0.0), (r * turn, sign / r), (TAIL_M + travel, 0.0)]
    if kind == "s-curve":
        r1, r2 = rng.uniform(60, 200, size=2)
        sign = rng.choice([-1.0, 1.0])
        return [(head, 0.0), (0.5 * r1, sign / r1), (0.5 * r2, -sign / r2), (TAIL_M + travel, 0.0)]
    # random: a few pieces, each turn below 60 deg so the road never folds back on itself
    pieces, total = [(head - 40.0, 0.0)], head - 40.0
    while total < START_S + travel + TAIL_M:
        if rng.random() < 0.5:
            ln, k = rng.uniform(30, 120), 0.0
        else:
            r = float(np.exp(rng.uniform(np.log(30.0), np.log(300.0))))
            ln, k = r * np.deg2rad(rng.uniform(15, 60)), rng.choice([-1.0, 1.0]) / r
        pieces.append((ln, k))
        total += ln
    return pieces


def build_scene(scenario: str, seed: int, frames: int, variation: str = "default") -> Scene:
    """The Scene for a named scenario (see SCENARIOS), seed and variation (VARIATIONS), long
    enough for `frames` frames."""
    from ..errors import CurbnetInputError
    if scenario not in SCENARIOS:
        raise CurbnetInputError("--scenario", f"unknown scenario {scenario!r}; choose from {', '.join(SCENARIOS)}")
    if variation not in VARIATIONS:
        raise CurbnetInputError("--variation", f"unknown variation {variation!r}; choose from {', '.join(VARIATIONS)}")
    var = VARIATIONS[variation]
    vrng = np.random.default_rng([zlib.crc32(scenario.encode()), int(seed), zlib.crc32(variation.encode())])
    rng = _rng(scenario, seed)
    rnd = scenario == "random"
    speed = rng.uniform(5.0, 13.0)            # m/s
    travel = speed * pandar64.FRAME_PERIOD_S * frames
    shape = scenario if scenario in ("straight", "curve", "s-curve") else ("random" if rnd else "straight")
    if rnd:
        shape = rng.choice(["straight", "curve", "s-curve", "random"])
    road = build_centreline(_pieces(shape, rng, travel), heading0=rng.uniform(-np.pi, np.pi))

    lane = rng.uniform(3.0, 3.7)
    dense = scenario in ("parked-cars", "parked-driveways")
    lanes = 2 if scenario in ("straight", "parked-cars") or (rnd and rng.random() < 0.5) else 1  # per direction
    parking = dense or (rnd and rng.random() < 0.5) or rng.random() < 0.3
    if not var.default and var.parking_p >= 0 and not dense:
        parking = bool(vrng.random() < var.parking_p)
    sides = np.zeros((2, 6))
    for k in range(2):
        curb_h = rng.uniform(0.08, 0.25)
        sloped = rng.random() < 0.3
        run = curb_h / np.tan(np.deg2rad(rng.uniform(25, 50))) if sloped else rng.uniform(0.01, 0.03)
        sides[k] = [lanes * lane + (2.4 if parking else rng.uniform(0.3, 0.8)), rng.uniform(0.03, 0.10),
                    curb_h, run, rng.uniform(1.5, 4.0), rng.uniform(0.0, 0.08)]
    markings = [(0.1, False), (-0.1, False)]
    if lanes == 2:
        markings += [(-lane, True), (lane, True)]
    if parking:
        markings += [(-lanes * lane, False), (lanes * lane, False)]

    gaps: list[Gap] = []
    s_end = START_S + travel
    if scenario == "intersection" or (rnd and rng.random() < 0.4):
        c1 = START_S + rng.uniform(20, 30) if not rnd else START_S + rng.uniform(-10, travel + 40)
        for side in (0, 1):
            gaps.append(Gap(side, c1, rng.uniform(4.5, 7.5), JUNCTION, margin=8.0))
        c2 = c1 + rng.uniform(60, 90)
        gaps.append(Gap(int(rng.integers(2)), c2, rng.uniform(4.5, 7.0), JUNCTION, margin=8.0))
    n_cut = {"driveways": 12, "parked-driveways": 8, "random": int(rng.integers(0, 8))}.get(scenario, int(rng.integers(0, 3)))
    for _ in range(n_cut):
        c = START_S + rng.uniform(-10, travel + 50)
        if all(abs(c - g.centre) > g.half + g.margin + 4 for g in gaps):
            gaps.append(Gap(int(rng.integers(2)), c, rng.uniform(1.5, 3.0), CUT))

    scene = Scene(road, sides, gaps, markings, Objects(), [], np.zeros(0), np.zeros(0), rng.uniform(1.8, 2.0), scenario)
    if not var.default:
        _vary(scene, var, vrng)
    if var.road_patches > 0:
        prng = np.random.default_rng([zlib.crc32(scenario.encode()), int(seed), zlib.crc32(b"road patches")])
        scene.patches = _road_patches(scene.sides[:, 0], START_S - 40.0, s_end + 60.0, var, prng)
    scene.static = _objects(scene, rng, s_end, parking, dense=dense)
    scene.movers = _traffic(scene, rng, lane, speed, frames)
    if not var.default:
        _vary_objects(scene.static, scene.object_gain, var, vrng)
        for m in scene.movers:
            m.intensity *= scene.object_gain
    scene.ego_s, scene.ego_d = _ego_track(rng, lane, speed, frames, lane_change=lanes == 2)
    lo = road.xy[np.searchsorted(road.s, scene.ego_s)].min(axis=0) - MAX_LOOK
    hi = road.xy[np.searchsorted(road.s, scene.ego_s)].max(axis=0) + MAX_LOOK
    road.build_grid(lo, hi)
    return scene


MAX_LOOK = 205.0


def _in_gap(scene: Scene, s: float, side: int, pad: float) -> bool:
    return any(g.side == side and abs(s - g.centre) < g.half + g.margin + pad for g in scene.gaps)


def _objects(scene: Scene, rng, s_end: float, parking: bool, dense: bool) -> Objects:
    """Buildings, trees, bushes, poles, signs, barriers, parked vehicles and pedestrians."""
    boxes, cyls, sphs = [], [], []  # rows: (s, d, half(3) | r, ..., label, intensity)
    s_lo, s_hi = START_S - 200.0, s_end + 200.0
    for side, sgn in ((0, -1.0), (1, 1.0)):
        hw, crown, hc, run, sw, _ = scene.sides[side]
        kerb_out = hw + run + sw  # sidewalk's outer edge
        s = s_lo
        while s < s_hi:  # facades, a row of boxes with alleys between them
            ln = rng.uniform(8, 30)
            depth, height = rng.uniform(8, 20), rng.uniform(4, 20)
            setback = rng.uniform(0.5, 8.0)
            if not _in_gap(scene, s + ln / 2, side, ln / 2 + 2) and rng.random() < 0.85:
                boxes.append((s + ln / 2, sgn * (kerb_out + setback + depth / 2), ln / 2, depth / 2, height / 2, C.BUILDINGS, rng.uniform(10, 40)))
            s += ln + rng.uniform(0, 6)
        for s in np.arange(s_lo, s_hi, rng.uniform(8, 20)):  # street trees and poles on the sidewalk
            s = s + rng.uniform(-2, 2)
            if _in_gap(scene, s, side, 1.5):
                continue
            d = sgn * (hw + run + rng.uniform(0.6, max(0.8, sw - 0.4)))
            u = rng.random()
            if u < 0.45:
                trunk_h = rng.uniform(2.0, 3.5)
                cyls.append((s, d, 0.0, trunk_h, rng.uniform(0.12, 0.25), C.VEGETATION, rng.uniform(10, 30)))
                r = rng.uniform(1.5, 3.0)
                sphs.append((s, d, trunk_h + r * 0.8, r, C.VEGETATION, rng.uniform(5, 25)))
            elif u < 0.75:
                pole_h = rng.uniform(3.0, 8.0)
                cyls.append((s, d, 0.0, pole_h, rng.uniform(0.06, 0.15), C.SIGNS, rng.uniform(20, 60)))
                if rng.random() < 0.5:  # a sign plate: retro-reflective, bright
                    boxes.append((s, d, 0.03, 0.35, 0.35, C.SIGNS, rng.uniform(150, 255), pole_h - 0.7))
        for s in np.arange(s_lo, s_hi, rng.uniform(15, 40)):  # hedges and bushes behind the sidewalk
            if not _in_gap(scene, s, side, 3.0) and rng.random() < 0.5:
                boxes.append((s, sgn * (kerb_out + rng.uniform(0.3, 1.5)), rng.uniform(1, 4), rng.uniform(0.3, 0.8), rng.uniform(0.3, 0.9), C.VEGETATION, rng.uniform(5, 20)))
        if rng.random() < 0.25:  # a stretch of jersey barrier on the road edge
            s0 = START_S + rng.uniform(-30, 60)
            for s in np.arange(s0, s0 + rng.uniform(10, 40), 4.0):
                if not _in_gap(scene, s, side, 2.0):
                    boxes.append((s, sgn * (hw - 0.45), 1.95, 0.3, 0.41, C.ROAD_BARRIER, rng.uniform(20, 50)))
        gap_p = 0.15 if dense else 0.6
        if parking:
            s = s_lo + rng.uniform(0, 8)
            while s < s_hi:  # parked cars and the odd truck along the curb
                truck = rng.random() < 0.12
                ln = rng.uniform(6, 9) if truck else rng.uniform(4.0, 5.0)
                if not _in_gap(scene, s, side, ln / 2 + 1) and rng.random() > gap_p:
                    w, ht = (rng.uniform(2.2, 2.5), rng.uniform(2.8, 3.5)) if truck else (rng.uniform(1.7, 1.9), rng.uniform(1.4, 1.7))
                    boxes.append((s, sgn * (hw - rng.uniform(0.15, 0.4) - w / 2), ln / 2, w / 2, ht / 2,
                                  C.TRUCK if truck else C.CAR, rng.uniform(1, 20), 0.0, 0.25))
                s += ln + rng.uniform(0.8, 4.0)
        for _ in range(int(rng.integers(2, 10))):  # pedestrians on the sidewalk
            s = START_S + rng.uniform(-40, s_end - START_S + 60)
            cyls.append((s, sgn * (hw + run + rng.uniform(0.3, sw)), 0.0, rng.uniform(1.5, 1.9), rng.uniform(0.2, 0.3), C.PEDESTRIAN, rng.uniform(10, 40)))
    return _to_world(scene, boxes, cyls, sphs)


def _to_world(scene: Scene, boxes, cyls, sphs) -> Objects:
    """Road-frame object rows -> world-frame arrays standing on the ground."""
    road = scene.road

    def base(s, d):
        s, d = np.asarray(s, float), np.asarray(d, float)
        return road.to_world(s, d), road.frame(s)[1], scene.ground(s, d)

    out = Objects()
    s = [b[0] for b in boxes]
    xy, th, g = base(s, [b[1] for b in boxes])
    half = np.array([b[2:5] for b in boxes], float).reshape(-1, 3)
    z_bottom = g + np.array([b[7] if len(b) > 7 else 0.0 for b in boxes], float)  # rows may lift off the ground
    lift = np.array([b[8] if len(b) > 8 else 0.0 for b in boxes], float)  # vehicles' ground clearance
    half[:, 2] -= lift / 2
    out.boxes = {"centre": np.column_stack([xy, z_bottom + lift + half[:, 2]]).reshape(-1, 3), "half": half,
                 "yaw": th, "label": np.array([b[5] for b in boxes], np.uint8), "intensity": np.array([b[6] for b in boxes], float)}
    xy, _, g = base([c[0] for c in cyls], [c[1] for c in cyls])
    out.cylinders = {"centre": xy.reshape(-1, 2), "z0": g + np.array([c[2] for c in cyls]), "z1": g + np.array([c[3] for c in cyls]),
                     "radius": np.array([c[4] for c in cyls], float), "label": np.array([c[5] for c in cyls], np.uint8),
                     "intensity": np.array([c[6] for c in cyls], float)}
    xy, _, g = base([p[0] for p in sphs], [p[1] for p in sphs])
    out.spheres = {"centre": np.column_stack([xy, g + np.array([p[2] for p in sphs])]).reshape(-1, 3),
                   "radius": np.array([p[3] for p in sphs], float), "label": np.array([p[4] for p in sphs], np.uint8),
                   "intensity": np.array([p[5] for p in sphs], float)}
    return out


def _traffic(scene: Scene, rng, lane: float, ego_speed: float, frames: int) -> list[Mover]:
    """Cars and trucks in the lanes, both directions; none in the ego's path at frame 0."""
    movers = []
    for _ in range(int(rng.integers(2, 9))):
        oncoming = rng.random() < 0.5
        truck = rng.random() < 0.15
        half = (rng.uniform(3.5, 5), rng.uniform(1.15, 1.25), rng.uniform(1.4, 1.7)) if truck else (rng.uniform(2.0, 2.5), rng.uniform(0.85, 0.95), rng.uniform(0.7, 0.8))
        s0 = START_S + rng.uniform(-80, 120)
        if not oncoming and abs(s0 - START_S) < 15:
            s0 += 30.0
        # same-direction traffic ahead is faster and behind is slower, so nobody drives through the ego
        v = ego_speed * (rng.uniform(0.6, 1.3) if oncoming else rng.uniform(1.05, 1.3) if s0 > START_S else rng.uniform(0.6, 0.95))
        movers.append(Mover(s0, lane / 2 if oncoming else -lane / 2, -v if oncoming else v, half,
                            C.TRUCK if truck else C.CAR, rng.uniform(1, 20)))
    return movers


def _ego_track(rng, lane: float, speed: float, frames: int, lane_change: bool):
    """(F,) arc lengths and (F,) lateral offsets: a gentle weave, and maybe one lane change."""
    t = np.arange(frames) * pandar64.FRAME_PERIOD_S
    s = START_S + speed * t
    d = -lane / 2 + rng.uniform(0.1, 0.35) * np.sin(2 * np.pi * t / rng.uniform(4, 9) + rng.uniform(0, 6.3))
    if lane_change and frames > 10:
        t0, dur = rng.uniform(0, t[-1]), rng.uniform(2.5, 4.5)
        step = np.clip((t - t0) / dur, 0, 1)
        d = d - lane * (3 * step**2 - 2 * step**3)  # smooth move from the inner to the outer lane
    return s, d
