"""Vectorised ray casting of all of a sensor's rays (Pandar64: 64 x 1856) against a Scene.

The rays come from the sensor profile (`RayGrid`): one per beam and column centre (Pandar64), or
per beam and firing, at the azimuths the sensor really fires (HDL-64E on KITTI: ~2165 firings a
revolution, 0.18 deg apart with a half step every ~6.6). Ground: every downward ray is marched in
equal steps through the height band the ground can occupy (a few decimetres, so a handful of
steps), the first step that ends below h(s, d) is refined by bisection. Objects: per object, only
the block of rows and columns its bounding volume subtends is tested (slab test for yawed boxes,
quadratics for cylinders and spheres).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .. import pandar64
from ..sensors import SensorProfile, azimuth_to_column, column_azimuth_deg
from .scene import Objects, Scene

MAX_RANGE_M = 200.0
MARCH_STEPS = 16
BISECT_STEPS = 6


@dataclass(frozen=True, eq=False)
class RayGrid:
    """The rays of one revolution: row = beam (highest first), column = firing, clockwise from behind."""

    dirs: np.ndarray            # (H, F, 3) float64 unit directions, sensor frame (x fwd, y left, z up)
    elevation_deg: np.ndarray   # (H,) deg, each beam's elevation
    azimuth_deg: np.ndarray     # (H, F) deg CCW from forward of every ray
    col_margin: int             # columns a block adds each side: a ray's column is its azimuth bin within this

    @property
    def width(self) -> int:
        return self.dirs.shape[1]

    @property
    def on_columns(self) -> bool:
        """True when the rays are the range image's cells (one per column centre)."""
        return self.col_margin == 0

    def azimuth_to_column(self, azimuth_deg):
        return azimuth_to_column(azimuth_deg, self.width)


def _directions(el_deg: np.ndarray, az_deg: np.ndarray) -> np.ndarray:
    el = np.deg2rad(el_deg)[:, None]
    az = np.deg2rad(az_deg)
    az = az[None, :] if az.ndim == 1 else az
    return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1)


def firing_azimuth_deg(profile: SensorProfile, seed: int = 0) -> np.ndarray:
    """(H, F) deg CCW from forward of every firing of a profile with `sim.firings` > 0.

    Firing k of a beam has swept travel(k) = k (360 / F + slip / P) - slip floor(k / P + psi)
    from its start: steps of 360 / F + slip / P, one of them a slip shorter every P firings. Each
    beam starts at its own phase (psi and a fraction of a step), fixed for the sensor.
    """
    sim = profile.sim
    f = sim.firings
    k = np.arange(f, dtype=np.float64)
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0.0, 360.0 / f, profile.beams)                   # (H,) deg
    travel = np.tile(k * 360.0 / f, (profile.beams, 1))                   # (H, F) deg
    if sim.azimuth_slip_deg > 0:
        psi = rng.uniform(0.0, 1.0, profile.beams)[:, None]               # (H, 1) slip phase
        travel = k * (360.0 / f + sim.azimuth_slip_deg / sim.slip_period) \
            - sim.azimuth_slip_deg * np.floor(k / sim.slip_period + psi)
    return 180.0 - 0.5 * 360.0 / f - travel + phase[:, None]


@lru_cache(maxsize=8)
def ray_grid(profile: SensorProfile = pandar64.PROFILE) -> RayGrid:
    """The profile's rays (cached per profile)."""
    el = profile.elevation
    if profile.sim.firings == 0:
        az = column_azimuth_deg(profile.columns)
        return RayGrid(_directions(el, az), el, np.broadcast_to(az, (profile.beams, profile.columns)), 0)
    az = firing_azimuth_deg(profile)
    step = 360.0 / profile.sim.firings
    margin = int(np.ceil((profile.sim.azimuth_slip_deg + step) / step)) + 1
    return RayGrid(_directions(el, az), el, az, margin)


def sensor_directions() -> np.ndarray:
    """(H, W, 3) float64 unit ray directions of the Pandar64, sensor frame (x fwd, y left, z up)."""
    return ray_grid().dirs


DIRS = sensor_directions()  # (H, W, 3) unit vectors, sensor frame (Pandar64)


def cast_ground(scene: Scene, origin: np.ndarray, dirs: np.ndarray, t_max: np.ndarray,
                max_range: float = MAX_RANGE_M) -> np.ndarray:
    """(H, W) metres along each ray to the ground, inf where it misses the ground before `t_max`.

    `t_max` (H, W) metres is where something else (an object, the range limit) stops the ray, so
    rays blocked before they reach the ground band are never marched.
    """
    z_lo, z_hi = scene.z_bounds
    dz = dirs[..., 2]
    t_hit = np.full(dz.shape, np.inf)  # (H, W) metres along the ray
    with np.errstate(divide="ignore"):
        t_a = np.where(dz < -1e-4, (origin[2] - z_hi) / -dz, np.inf)  # (H, W) ray enters the band
    t_stop = np.minimum(t_max, max_range)
    idx = np.flatnonzero(np.maximum(t_a, 0.0) < t_stop)
    if idx.size == 0:
        return t_hit
    d = dirs.reshape(-1, 3)[idx].astype(np.float32)  # (R, 3) world directions of candidate rays
    o = origin.astype(np.float32)
    t_a = np.maximum(t_a.reshape(-1)[idx], 0.0).astype(np.float32)
    t_b = np.minimum((origin[2] - z_lo) / -d[:, 2], t_stop.reshape(-1)[idx]).astype(np.float32)

    def height_gap(t: np.ndarray, dd: np.ndarray) -> np.ndarray:
        """Ray height above the ground (metres) at distances t along the rays."""
        s, off = scene.road.lookup(o[0] + t * dd[..., 0], o[1] + t * dd[..., 1])
        return o[2] + t * dd[..., 2] - scene.ground(s, off)

    frac = np.linspace(0.0, 1.0, MARCH_STEPS + 1, dtype=np.float32)[1:]
    ts = t_a[:, None] + (t_b - t_a)[:, None] * frac[None, :]  # (R, K) metres
    under = height_gap(ts, d[:, None, :]) < 0
    hit = under.any(axis=1)
    k = np.argmax(under, axis=1)
    rows = np.flatnonzero(hit)
    d, k = d[rows], k[rows]
    hi = ts[rows, k]
    lo = np.where(k > 0, ts[rows, np.maximum(k - 1, 0)], t_a[rows])
    for _ in range(BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        u = height_gap(mid, d) < 0
        hi = np.where(u, mid, hi)
        lo = np.where(u, lo, mid)
    # a last secant step: exact on planar ground, never outside [lo, hi] at a curb face
    g_lo, g_hi = height_gap(lo, d), height_gap(hi, d)
    w = np.clip(g_lo / np.maximum(g_lo - g_hi, 1e-9), 0.0, 1.0)
    t_hit.reshape(-1)[idx[rows]] = lo + w * (hi - lo)
    return t_hit


def _block(origin: np.ndarray, centre_xy: np.ndarray, r_xy: float, z0: float, z1: float, yaw0: float,
           grid: RayGrid, max_range: float = MAX_RANGE_M):
    """Rows (slice) and columns (index array) of rays that can meet a vertical bounding cylinder."""
    h, w = grid.dirs.shape[:2]
    rel = centre_xy - origin[:2]
    dist = float(np.hypot(rel[0], rel[1]))
    if dist - r_xy > max_range:
        return None
    if dist <= r_xy + 0.05:
        return slice(0, h), np.arange(w)
    half = np.rad2deg(np.arcsin(r_xy / dist)) + 0.2
    az = np.rad2deg(np.arctan2(rel[1], rel[0]) - yaw0)
    c_lo = grid.azimuth_to_column(az + half) - grid.col_margin
    n = int(np.ceil(2 * half * w / 360.0)) + 2 + 2 * grid.col_margin
    cols = (c_lo + np.arange(n)) % w
    near, far = max(dist - r_xy, 0.05), dist + r_xy
    els = np.rad2deg(np.arctan2(np.array([z0, z0, z1, z1]) - origin[2], np.array([near, far, near, far])))
    el = grid.elevation_deg
    rows = np.flatnonzero((el >= els.min() - 1.0) & (el <= els.max() + 1.0))  # 1 deg covers sensor tilt
    if rows.size == 0:
        return None
    return slice(rows[0], rows[-1] + 1), cols


def cast_objects(objs: Objects, origin: np.ndarray, dirs: np.ndarray, yaw0: float, grid: RayGrid | None = None,
                 max_range: float = MAX_RANGE_M):
    """(H, W) metres to the nearest object (inf if none), (H, W) int32 label and float32 intensity.

    dirs : (H, W, 3) world ray directions of `grid`'s rays (default: the Pandar64's)."""
    grid = ray_grid() if grid is None else grid
    shape = dirs.shape[:2]
    best = np.full(shape, np.inf)             # (H, W) metres along the ray
    label = np.zeros(shape, dtype=np.uint8)   # (H, W) class id of the object hit
    inten = np.zeros(shape, dtype=np.float32)  # (H, W) object reflectivity

    def update(rs, cols, t, lab, val):
        sub = best[rs][:, cols]
        better = t < sub
        if not better.any():
            return
        r_idx = np.arange(rs.start, rs.stop)[:, None]
        rr, cc = np.broadcast_arrays(r_idx, cols[None, :])
        rr, cc = rr[better], cc[better]
        best[rr, cc] = t[better]
        label[rr, cc] = lab
        inten[rr, cc] = val

    b = objs.boxes
    for i in range(len(b.get("yaw", []))):
        c, hs, yaw = b["centre"][i], b["half"][i], b["yaw"][i]
        blk = _block(origin, c[:2], float(np.hypot(hs[0], hs[1])), c[2] - hs[2], c[2] + hs[2], yaw0, grid, max_range)
        if blk is None:
            continue
        rs, cols = blk
        dd = dirs[rs][:, cols]  # (h, w, 3) world directions
        cy, sy = np.cos(yaw), np.sin(yaw)
        rot = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])  # world -> box
        o = rot @ (origin - c)
        dl = dd @ rot.T
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dl
            t1 = (-hs - o) * inv
            t2 = (hs - o) * inv
        tmin = np.minimum(t1, t2).max(axis=-1)
        tmax = np.maximum(t1, t2).min(axis=-1)
        ok = (tmax >= tmin) & (tmin > 0)
        update(rs, cols, np.where(ok, tmin, np.inf), b["label"][i], b["intensity"][i])

    cy_ = objs.cylinders
    for i in range(len(cy_.get("radius", []))):
        c, r, z0, z1 = cy_["centre"][i], cy_["radius"][i], cy_["z0"][i], cy_["z1"][i]
        blk = _block(origin, c, float(r), z0, z1, yaw0, grid, max_range)
        if blk is None:
            continue
        rs, cols = blk
        dd = dirs[rs][:, cols]
        ox, oy = origin[0] - c[0], origin[1] - c[1]
        a = dd[..., 0] ** 2 + dd[..., 1] ** 2
        bq = 2 * (ox * dd[..., 0] + oy * dd[..., 1])
        cq = ox * ox + oy * oy - r * r
        disc = bq * bq - 4 * a * cq
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-bq - np.sqrt(disc)) / (2 * a)
            z = origin[2] + t * dd[..., 2]
            side = (disc > 0) & (t > 0) & (z >= z0) & (z <= z1)
            tc = (z1 - origin[2]) / dd[..., 2]  # the top cap, seen from above
            xc, yc = ox + tc * dd[..., 0], oy + tc * dd[..., 1]
            cap = (tc > 0) & (xc * xc + yc * yc <= r * r)
        t = np.minimum(np.where(side, t, np.inf), np.where(cap, tc, np.inf))
        update(rs, cols, t, cy_["label"][i], cy_["intensity"][i])

    sp = objs.spheres
    for i in range(len(sp.get("radius", []))):
        c, r = sp["centre"][i], sp["radius"][i]
        blk = _block(origin, c[:2], float(r), c[2] - r, c[2] + r, yaw0, grid, max_range)
        if blk is None:
            continue
        rs, cols = blk
        dd = dirs[rs][:, cols]
        oc = origin - c
        bq = dd @ oc
        disc = bq * bq - (oc @ oc - r * r)
        with np.errstate(invalid="ignore"):
            t = -bq - np.sqrt(disc)
        update(rs, cols, np.where((disc > 0) & (t > 0), t, np.inf), sp["label"][i], sp["intensity"][i])
    return best, label, inten
