"""A simulated street: the ground height field h(s, d) around a centreline, and solid objects.

Cross-section on each side (q = distance from the curb's bottom edge, away from the road):

    q < 0              road, crowned: h = -crown * (d / hw)^2                 -> Road / Road Marking
    0 <= q < run       curb face rising curb_h over `run` (vertical ~2 cm, sloped up to ~30 cm) -> Sidewalk
    run <= q < run+sw  sidewalk, 2 % cross slope                              -> Sidewalk
    q >= run+sw        ground / grass, `drop` below the sidewalk              -> Ground

Road patches (a variation's, off on the plain streets) raise rectangles of the road surface by a
few cm, each edge a ramp of its own length: patched or raised stretches of asphalt, still Road, no
curb (real roads have them: 002 frame 10 shows a 5-7 cm rise over about 1 m, 8 m long, behind the car).

Gaps interrupt a side's curb over an interval of s: a driveway cut (curb lowered to a 2 cm lip,
a 1 m ramp labelled Road, as PandaSet's Driveway maps to Road) or an intersection (a side road
perpendicular to the centreline; its own curbs follow from q = min(|d| - hw, |s - c| - half)).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import classes as C
from .road import Centreline

CUT, JUNCTION = 1, 2   # gap kinds
LIP_M = 0.02           # what is left of the curb at a driveway cut
RAMP_M = 1.0           # driveway ramp across the sidewalk
SIDEWALK_SLOPE = 0.02
BIG_S = 1.0e5          # offsets left-side gap keys so both sides share one sorted array
# (7,) per side: hw, crown, curb_h, run, sidewalk, drop, (unused pad)
SIDE_FIELDS = ("hw", "crown", "curb_h", "run", "sidewalk", "drop")


@dataclass
class Gap:
    side: int       # 0 right (d < 0), 1 left (d > 0)
    centre: float   # metres of s
    half: float     # metres, half the opening along s
    kind: int       # CUT or JUNCTION
    margin: float = 0.0  # metres of s beyond the opening where the side road's curbs still matter


@dataclass
class Objects:
    """Solid things, world frame. Each kind is a dict of equal-length arrays."""
    boxes: dict = field(default_factory=dict)      # centre (n,3), half (n,3), yaw (n,), label, intensity
    cylinders: dict = field(default_factory=dict)  # centre (n,2), z0, z1, radius (n,), label, intensity
    spheres: dict = field(default_factory=dict)    # centre (n,3), radius (n,), label, intensity


@dataclass
class Mover:
    """A box that drives along the road at constant speed: s(t) = s0 + speed * t."""
    s0: float
    d: float
    speed: float     # m/s along +s (negative for oncoming traffic)
    half: tuple      # (3,) metres, half length, width, height
    label: int
    intensity: float


@dataclass
class Scene:
    road: Centreline
    sides: np.ndarray            # (2, 6) float64, SIDE_FIELDS for right (0) and left (1)
    gaps: list[Gap]
    markings: list[tuple[float, bool]]  # (d offset metres, dashed) painted lines, 0.15 m wide
    static: Objects
    movers: list[Mover]
    ego_s: np.ndarray            # (F,) metres, ego arc length per frame
    ego_d: np.ndarray            # (F,) metres, ego lateral offset per frame
    mount_m: float               # sensor height above the road
    name: str = ""
    # domain randomization (curbnet.sim.scenarios.VARIATIONS); the defaults are the plain streets
    cross_slope: float = 0.0     # 1, the road surface rises this much per metre to the left (+d)
    mount_tilt: tuple = (0.0, 0.0)  # rad, (pitch, roll) of the sensor on the vehicle
    range_noise: float = 0.02    # m, std of the range noise
    row_drop_p: float = 0.0      # probability that a beam (row) returns nothing in a frame
    ground_gain: np.ndarray | None = None  # (14,) factor on the sensor's ground reflectivity per class id; None: 1
    object_gain: float = 1.0     # reflectivity scale of the objects (drawn with ground_gain)
    patches: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))  # (P, 6) road patches: s0, s1,
                                 # d0, d1 (m, road coordinates), height (m) above the road surface and
                                 # ramp (m, over which its edges rise)

    def patch_height(self, s: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Metres the road patches raise the road at (s, d): each one's height inside it, ramped
        at its edges; 0 off every patch."""
        out = np.zeros(np.shape(s), dtype=np.result_type(s, np.float32))
        for s0, s1, d0, d1, height, ramp in self.patches:
            inside = np.minimum(np.minimum(s - s0, s1 - s), np.minimum(d - d0, d1 - d))   # m, to the nearest edge
            out += np.asarray(height * np.clip(inside / ramp, 0.0, 1.0), dtype=out.dtype)
        return out

    def __post_init__(self) -> None:
        self.index_gaps()

    def index_gaps(self) -> None:
        """Sort gap intervals (with margins) into one searchable array; call after editing gaps."""
        g = sorted(self.gaps, key=lambda g: g.side * BIG_S + g.centre)
        self._lo = np.array([x.side * BIG_S + x.centre - x.half - x.margin for x in g] + [np.inf])
        self._hi = np.array([x.side * BIG_S + x.centre + x.half + x.margin for x in g] + [np.inf])
        self._centre = np.array([x.centre for x in g] + [0.0])
        self._half = np.array([x.half for x in g] + [0.0])
        self._kind = np.array([x.kind for x in g] + [0], dtype=np.int8)

    @property
    def z_bounds(self) -> tuple[float, float]:
        """(lowest, highest) ground height anywhere, metres: the band the ground march searches."""
        tilt = abs(self.cross_slope) * self.sides[:, 0]           # (2,) m, cross-slope rise over a half width
        lo = (-self.sides[:, 1] - tilt).min() - 0.01
        hi = (-self.sides[:, 1] + tilt + self.sides[:, 2] + SIDEWALK_SLOPE * self.sides[:, 4]).max() + 0.01
        hi = max(hi, float(tilt.max()) + float(self.patches[:, 4].sum(initial=0.0)) + 0.01)   # the road, patched
        return float(lo), float(hi)

    def edge_height(self, left: np.ndarray, hw: np.ndarray, crown: np.ndarray) -> np.ndarray:
        """Height (metres) of the road at its edge, the curb's bottom: crown and cross-slope."""
        return -crown + self.cross_slope * np.where(left, hw, -hw)

    def gap_kind(self, s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gap kind (int8, 0 none), its centre and half-opening (metres) at each (s, d)."""
        key = s + (d >= 0) * BIG_S
        i = np.maximum(np.searchsorted(self._lo, key, "right") - 1, 0)
        inside = (key >= self._lo[i]) & (key < self._hi[i])
        return np.where(inside, self._kind[i], 0), self._centre[i], self._half[i]

    def ground(self, s: np.ndarray, d: np.ndarray, with_labels: bool = False):
        """Ground height (metres, world z) at road coordinates; with labels also class ids and q.

        Returns h, or (h, labels uint8, q metres from the nearest curb bottom edge).
        """
        left = d >= 0
        sides = self.sides.astype(d.dtype)  # float32 in the march, float64 elsewhere
        hw, crown, hc, run, sw, drop = (np.where(left, sides[1, k], sides[0, k]) for k in range(6))
        ad = np.abs(d)
        q = ad - hw
        kind, centre, half = self.gap_kind(s, d)
        junction = kind == JUNCTION
        cut = (kind == CUT) & (np.abs(s - centre) < half)
        q = np.where(junction, np.minimum(q, np.abs(s - centre) - half), q)
        e = self.edge_height(left, hw, crown)  # road edge height
        h_road = -crown * np.square(np.minimum(ad, hw) / hw) + self.cross_slope * np.clip(d, -hw, hw)
        h = e + hc * np.clip(q / run, 0.0, 1.0) + SIDEWALK_SLOPE * np.clip(q - run, 0.0, sw)
        h = np.where(q >= run + sw, h - drop, h)
        ramp = cut & (q >= 0) & (q < RAMP_M)
        h = np.where(ramp, e + LIP_M + (hc - LIP_M) * q / RAMP_M, h)
        if len(self.patches):
            h_road = h_road + self.patch_height(s, d)
        h = np.where(q < 0, h_road, h)
        if not with_labels:
            return h
        lab = np.where(q < run + sw, C.SIDEWALK, C.GROUND).astype(np.uint8)
        lab[(q < 0) | ramp] = C.ROAD
        on_paint = np.zeros(np.shape(s), dtype=bool)
        for off, dashed in self.markings:
            line = np.abs(d - off) < 0.075
            if dashed:
                line &= np.mod(s, 12.0) < 4.0
            on_paint |= line
        lab[on_paint & (q < 0) & ~junction & (ad < hw)] = C.ROAD_MARKING
        return h, lab, q

    def curb_distance(self, s: np.ndarray, d: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Metres from points (s, d, z) to the nearest curb face (inf if none is near).

        A face is a segment in the cross-section, extruded along its curb line; where the line
        stops (a gap) the distance grows with the offset past its end. Junction openings add the
        side road's two faces; driveway cuts have no face.
        """
        left = d >= 0
        hw, crown, hc, run = (np.where(left, self.sides[1, k], self.sides[0, k]) for k in range(4))
        e, ad = self.edge_height(left, hw, crown), np.abs(d)
        kind, centre, half = self.gap_kind(s, d)
        kappa = np.interp(s, self.road.s, np.gradient(self.road.heading, self.road.s))  # 1/m
        scale = np.abs(1.0 - kappa * d)  # metres of curb line per metre of s at offset d
        into_gap = np.where(kind > 0, np.maximum(half - np.abs(s - centre), 0.0) * scale, 0.0)

        def to_face(q: np.ndarray) -> np.ndarray:  # distance in the cross-section to (0, e) -> (run, e + hc)
            tt = np.clip((q * run + (z - e) * hc) / (run * run + hc * hc), 0.0, 1.0)
            return np.hypot(q - tt * run, z - e - tt * hc)

        dist = np.hypot(to_face(ad - hw), into_gap)
        junction = kind == JUNCTION
        side_face = np.hypot(to_face(np.abs(s - centre) - half), np.maximum(hw - ad, 0.0))
        return np.where(junction, np.minimum(dist, side_face), dist)

    def objects_at(self, t: float) -> Objects:
        """Static objects plus the movers at time `t` seconds, as one Objects."""
        if not self.movers:
            return self.static
        s = np.array([m.s0 + m.speed * t for m in self.movers])
        d = np.array([m.d for m in self.movers])
        xy = self.road.to_world(s, d)
        _, th = self.road.frame(s)
        half = np.array([m.half for m in self.movers], dtype=np.float64)
        z = self.ground(s, d) + half[:, 2]
        b = self.static.boxes
        boxes = {
            "centre": np.concatenate([b["centre"], np.column_stack([xy, z])]),
            "half": np.concatenate([b["half"], half]),
            "yaw": np.concatenate([b["yaw"], th + np.where(np.array([m.speed for m in self.movers]) < 0, np.pi, 0.0)]),
            "label": np.concatenate([b["label"], [m.label for m in self.movers]]).astype(np.uint8),
            "intensity": np.concatenate([b["intensity"], [m.intensity for m in self.movers]]),
        }
        return Objects(boxes, self.static.cylinders, self.static.spheres)
