"""Stage 2 without labels: a ground model over the range image, the label-free on/off-road split.

Each column of an organized scan looks out along one azimuth, its rows from the lowest beam (the
nearest ground) up to the horizon. `column_ground` walks every column outward, all columns at
once, one row per step, and keeps per column the last ground cell it accepted, the ground's grade
there, and the last *flat* cell (the base of the current run of steps):

    flat    |z - (z_prev + grade * dr)| <= min(flat_tol + slope_tol * dr, max_dev), dr = r - r_prev
            (r horizontal range, z height, sensor frame), and no steeper than flat_max_grade
            (+1 cm, so a face's rows never pass): the ground goes on as it went; the
            cell becomes the base, and the grade is re-measured over dr >= grade_min_dr
    step    any other cell within obstacle_height above the base is ground too, but *weak*: a
            curb face and the sidewalk edge just beyond it, or the lowest centimetres of a car
    burst   a cell more than obstacle_height above the base, within burst_m of the run's last
            cell, means the run was an obstacle's foot: its weak cells are not ground; a cell flat against the base (the same test
            from the base) is ground again, so ground seen beyond or under an obstacle is found
    under   the base right under a vertical face (one rising within foot_m of it) is weak ground
            if it lies within foot_lift of the ground before it (a wall's foot on the sidewalk),
            not ground if higher (a car's lowest return)

Ground reached from the sensor without a step up is the ego's *road* (`GroundModel.road`: the
road surface for the road angles, sidewalks and verges excluded). The first cell of a column is compared with a virtual ground cell under the sensor at the
estimated sensor height (`sensor_height`: the most common lowest near return of a column, so any
sensor on any mounting finds its road), extended along the road plane's grade in that column's
direction (`ground_tilt`: a hill, a cross-slope, a tilted mount), within
min(init_tol + init_slope * r, init_max). A rise of road_step above the ground's line ends the
road in a column; on the first link, from that virtual cell, first_road_step. The virtual cell
lies too low where the road falls away past a crown (002 frames 00-47: the first road cells stood
8-15 cm above it), so with the defaults (road_step there too) the road ends at the first cell in
most columns: 10 % of 002's road cells within 30 m are road (`tools/ground_cover.py`).
Two options repair that (off by default; measured on 002 frames 00-49 and the simulator's tuning
seeds, within 30 m: road cells called road / sidewalk and Ground called road):
- first_road_step 0.2: 002 42 % / 23 % (from 10 / 16 %); simulated 78-96 % (from 11-77 %), but
  the curve's sidewalk 25 % (from 3 %): there the lowest ring lands on the sidewalk over a third of
  the azimuths (the ego beside the curb), and those columns start their road on it.
- road_under_harmonics 4 (`road_under`): the virtual cell follows the columns' first cells, a
  trimmed azimuth series started from their low side, so a sidewalk block stays a curb's height
  above it: 002 38 % / 14 % (00-44) and 30 % / 8 % (45-49, from 10 / 21 %); simulated 78-96 %
  road with 2-5 % sidewalk. With features.road_both it lost recall on streets no tuning saw (see
  there), so neither is the default yet.

`face_grade` (off by default) asks a link that passes as flat from the last cell to be flat from
the run's base too (no higher above its ground line than face_grade times the distance from it,
plus flat_tol): a wall or a car beside an HDL-64E is hit by rows 2-4 cm apart at one range, and
pairs of those pass the flat test within the range noise, so the base creeps up the face. On the
simulated HDL-64E driveways street (tuning seed 100) it took Road Barrier called ground 52 % -> 4 %
and Car 17 % -> 1 %, with road and sidewalk unchanged; on Pandar64 streets and 002 no class moved
by more than 0.005. The detector without labels rose on the six HDL-64E tuning streets (mean F1
0.686 -> 0.718; the hybrid 0.693 -> 0.717), hardly moved on the Pandar64 ones (0.752 -> 0.753) and
on 002 (00-44 0.390 -> 0.370 through one false fit that came earlier, the hybrid 0.366 -> 0.367);
its one look at the generalization sets failed its rule (docs/results.md), so it stays off.

`stack_faces` (off by default: its one look at the generalization sets failed, docs/results.md) catches the same climb after the
walk, from what any ground cell may not do: a run of a column's consecutive ground cells (cells
without a return skipped) whose horizontal ranges all lie within `foot_m` of each other, but whose
heights span more than `obstacle_height`, stands on one spot, so it is an obstacle's face (a wall,
a car's side) and not ground; all its cells but the lowest are cleared (`clear_stacks_numpy`, and
its compiled twin `ground_kernels.clear_stacks`). A curb is lower than obstacle_height, so no curb
face or foot changes. Seen on the simulated HDL-64E curve street (tuning seed 101): the walk
called a 0.8 m barrier 4 m beside the road ground up to its top, rows 2-5 cm apart at 4.0 m.

Rows that look above `max_elevation_deg` are never ground. Cost: ~30 operations on 1,856-wide
rows per row below the horizon (47 on the Pandar64), a few ms a frame.

`PatchworkGround` runs Patchwork++ (`pypatchworkpp`, Lee et al. 2022) instead (`method:
patchwork`); measured against the walk on the tuning data it found fewer of the road and sidewalk
cells beside curbs on curves and at junctions, was less precise and took longer (docs/results.md), and it
has no notion of weak ground. `GroundModel` is what either returns: the ground mask, its weak
part, and each cell's height above the ground in front of it (a CNN input that means the same on
any sensor).
"""
from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import numpy as np

from ..config import require


@dataclass
class GroundConfig:
    method: str = "columns"           # "columns" (the per-column walk) or "patchwork" (Patchwork++)
    min_range: float = 2.0            # m, horizontal; closer returns (the ego vehicle) are never ground
    max_elevation_deg: float = 2.0    # deg, sensor frame: rows whose nominal elevation is higher are skipped
    sensor_height: float = 0.0        # m above the road; 0: estimated per scan (`sensor_height`)
    height_near_m: float = 10.0       # m, horizontal: the returns the sensor height is estimated from
    init_tol: float = 0.2             # m, a column's first ground cell lies within this of the
    init_slope: float = 0.04          # estimated road height, plus this per metre of range (1),
    init_max: float = 0.4             # m, up to this (a column that first sees the road far out)
    max_slope: float = 0.15           # 1, steepest ground grade followed (the grade is tracked per column)
    slope_tol: float = 0.04           # 1, change of grade allowed per metre between ground cells...
    max_dev: float = 0.2              # m, ...up to this much (ground beyond a long occlusion)
    grade_min_dr: float = 0.3         # m, the grade is measured between ground cells at least this far apart
    flat_tol: float = 0.03            # m, height noise allowed between neighbouring ground cells...
    flat_max_grade: float = 1.0       # 1, ...but a link steeper than this (+1 cm) is never flat (a face)
    foot_m: float = 0.3               # m, horizontal: an obstacle rising within this of its base stands on it;
    foot_lift: float = 0.1            # m, its base is ground (weak) only if this close to the ground before it
    obstacle_height: float = 0.4      # m, a run of steps rising more than this above its base is an obstacle...
    burst_m: float = 1.0              # m, horizontal: ...if it rises within this of the run's last cell
    back_tol: float = 0.1             # m, a cell closer than the previous ground cell by more than this is not ground
    road_step: float = 0.03           # m, a rise above the ground's line this high ends the ego's road in a column
    road_under_harmonics: int = 0     # the virtual cell's height follows the columns' first cells around the ego:
                                      # a trimmed fit of this many azimuth harmonics (`road_under`; 0: off, the plane
                                      # at the estimated sensor height; 4 measured in the module docstring)
    face_grade: float = 0.0           # 1, a link flat from the last cell is not flat when it lies higher above the
                                      # run's base than this times its distance from the base, plus flat_tol: it climbs
                                      # a face sampled every few cm (a wall beside the HDL-64E; 0: off)
    stack_faces: bool = False         # a run of a column's ground cells within foot_m of each other in range but
                                      # rising over obstacle_height stands on one spot: all but its lowest are not
                                      # ground (off: its look at the generalization sets failed, docs/results.md)
    first_road_step: float = 0.03     # m, road_step of a column's first link, from the virtual cell under the sensor
                                      # (placed 3-15 cm too low past a crown: 002 frames 00-47); 0.2 keeps
                                      # more road, with sidewalk too (measured in the module docstring)

    def check(self) -> None:
        require(self.method in ("columns", "patchwork"), "ground", "method must be 'columns' or 'patchwork'")
        require(self.min_range >= 0 and self.sensor_height >= 0 and self.height_near_m > self.min_range,
                "ground", "min_range >= 0 m, sensor_height >= 0 m, height_near_m > min_range")
        require(self.road_step > 0 and self.first_road_step >= self.road_step and 0 <= self.road_under_harmonics <= 16,
                "ground", "road_step > 0 m, first_road_step >= road_step, 0 <= road_under_harmonics <= 16")
        require(self.face_grade >= 0, "ground", f"face_grade >= 0, got {self.face_grade}")
        require(self.max_slope >= 0 and self.flat_tol > 0 and self.max_dev >= self.flat_tol and self.obstacle_height > 0,
                "ground", "max_slope >= 0, flat_tol > 0 m, max_dev >= flat_tol, obstacle_height > 0 m")


@dataclass
class GroundModel:
    ground: np.ndarray         # (H, W) bool, cells on the ground (road, sidewalk, terrain)
    weak: np.ndarray           # (H, W) bool, ground cells on a step (subset of ground): curb faces, obstacle feet
    height: np.ndarray         # (H, W) float32 m, height above the last ground cell in front (0 where invalid)
    sensor_height: float       # m, of the sensor above the road (estimated or configured)
    road: np.ndarray | None = None  # (H, W) bool, ground reached from the sensor without a step up (the
                                    # ego's road surface, for the road angles; subset of ground); None: all ground

    def __post_init__(self) -> None:
        if self.road is None:
            self.road = self.ground


def horizontal_range(xyz: np.ndarray) -> np.ndarray:
    """(H, W) float32 m, hypot(x, y) of (H, W, 3) points."""
    return np.hypot(xyz[..., 0], xyz[..., 1])


def lowest_near(z: np.ndarray, r: np.ndarray, usable: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """Row of each column's lowest usable return within `reach` m, and whether it has one: (W,) int, (W,) bool."""
    zz = np.where(usable & (r <= reach), z, np.inf)             # (h, W) m
    k = zz.argmin(axis=0)
    return k, np.isfinite(zz[k, np.arange(z.shape[1])])


def sensor_height(z: np.ndarray, r: np.ndarray, usable: np.ndarray, cfg: GroundConfig,
                  lowest: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Metres from the sensor down to the road: the most common lowest return of a column.

    Per column the lowest usable return within height_near_m is the road wherever the column
    sees any (a car beside the ego only lifts its own columns); the mode over columns (5 cm
    bins, 0.5-3.5 m below the sensor) ignores those. Falls back to 1.8 m without such returns.

    z, r : (h, W) m, sensor frame; usable : (h, W) bool; lowest : `lowest_near(..., height_near_m)`
    """
    if cfg.sensor_height > 0:
        return float(cfg.sensor_height)
    k, ok = lowest_near(z, r, usable, cfg.height_near_m) if lowest is None else lowest
    low = z[k, np.arange(z.shape[1])][ok]                        # (W',) m, lowest near return per column
    low = low[(low > -3.5) & (low < -0.5)]
    if low.size < 20:
        return 1.8
    hist = np.bincount(((-low - 0.5) / 0.05).astype(np.int64), minlength=60)   # (60,) 5 cm bins
    k = int(np.argmax(np.convolve(hist, np.ones(3), mode="same")))               # smoothed mode
    mode = 0.5 + 0.05 * (k + 0.5)
    return float(np.median(-low[np.abs(-low - mode) <= 0.075]))                  # refined within its bins


def road_under(z: np.ndarray, r: np.ndarray, usable: np.ndarray, h0: float, grade: np.ndarray, az: np.ndarray,
               harmonics: int, tol: float) -> np.ndarray:
    """(W,) float32 m, per column, where the virtual cell under the sensor goes, above -h0.

    Each column's nearest usable cell is the road under the sensor as that column sees it, or the
    sidewalk where the lowest ring lands beyond a curb. Their heights above -h0 vary with azimuth
    on a crown or a crest, and sit 3-15 cm above it on 002 frames 00-47 (the lowest near return,
    `sensor_height`, lies beyond the crown); a sidewalk block stands a curb's height above its
    neighbours. A least-squares series of `harmonics` azimuth harmonics follows the road: fitted
    first to the cells from 10 cm below to 5 cm above the 20th percentile (the road's side: a
    smooth series fitted to both would follow the block), then three times to the cells from 10 cm
    below to 3 cm above the fit. Each column's cell is then placed so that the fitted road lies on
    the line its first link follows (the column's grade over the first cell's range). Zeros with
    fewer than 8 cells within tol of -h0 per coefficient.

    z, r : (h, W) m, scan order (row 0 highest); usable : (h, W) bool; grade, az : (W,) dz / dr, rad
    """
    h, w = usable.shape
    cols = np.flatnonzero(usable.any(axis=0))                   # (W',) columns with a usable cell
    k = (h - 1 - np.argmax(usable[::-1], axis=0))[cols]         # (W',) row of each one's nearest
    rise = z[k, cols] + h0                                       # (W',) m above -h0 (no plane: a sidewalk tilts it)
    def basis(a: np.ndarray) -> np.ndarray:                     # (N, 2 harmonics + 1)
        terms = [f(m * a) for m in range(1, harmonics + 1) for f in (np.cos, np.sin)]
        return np.column_stack([np.ones(a.size)] + terms)
    a = basis(az[cols].astype(np.float64))
    near = np.abs(rise) <= tol
    if near.sum() < 8 * a.shape[1]:
        return np.zeros(w, np.float32)
    # Start from the low side: a sidewalk block stands above the road, and a smooth series fitted
    # to both would follow it.
    low = float(np.percentile(rise[near], 20))
    keep = near & (rise - low >= -0.1) & (rise - low <= 0.05)
    for _ in range(3):
        if keep.sum() < 8 * a.shape[1]:
            return np.zeros(w, np.float32)
        coef = np.linalg.lstsq(a[keep], rise[keep], rcond=None)[0]
        res = rise - a @ coef
        keep = near & (res >= -0.1) & (res <= 0.03)
    # the walk's first link runs from the virtual cell along the column's grade: place the cell so
    # that the road the fit follows lies on that line
    under = np.clip(basis(az.astype(np.float64)) @ coef, -tol, tol)            # (W,) m
    under[cols] -= grade[cols] * r[k, cols]
    return under.astype(np.float32)


def ground_tilt(x: np.ndarray, y: np.ndarray, z: np.ndarray, h0: float, cfg: GroundConfig,
                lowest: tuple[np.ndarray, np.ndarray]) -> tuple[float, float]:
    """(dz/dx, dz/dy) of the road plane around the sensor (a hill, a cross-slope, a tilted mount).

    A least-squares plane through the lowest usable return of each column within height_near_m
    (`lowest`, from `lowest_near`) that lies within 0.3 m of the road under the sensor, refitted
    once on the points within 8 cm of the first fit; each grade clipped to max_slope. (0, 0) with
    fewer than 30 such points.

    x, y, z : (h, W) m, sensor frame
    """
    k, ok = lowest
    cols = np.arange(z.shape[1])
    px, py, pz = (a[k, cols].astype(np.float64) for a in (x, y, z))   # (W,) m
    ok = ok & (np.abs(pz + h0) <= 0.3)
    g = np.zeros(2)
    for _ in range(2):
        if ok.sum() < 30:
            return 0.0, 0.0
        m = np.column_stack([px[ok], py[ok], np.ones(ok.sum())])   # (M, 3)
        sol = np.linalg.solve(m.T @ m + 1e-6 * np.eye(3), m.T @ pz[ok])   # normal equations: 3 x 3
        g = np.clip(sol[:2], -cfg.max_slope, cfg.max_slope)
        ok &= np.abs(pz - (g[0] * px + g[1] * py + sol[2])) <= 0.08
    return float(g[0]), float(g[1])


def first_row_below(xyz: np.ndarray, valid: np.ndarray, max_elevation_deg: float, col_step: int = 8,
                    compiled: bool = False) -> int:
    """Index of the first row whose returns mostly lie at or below `max_elevation_deg`.

    Rows are highest beam first, so every row before it looks above that elevation (or has no
    return at all). Measured on every `col_step`-th column of the scan itself, so it holds for any
    sensor and mounting; returns H when no row qualifies. compiled: the numba kernel
    (`ground_kernels.first_row_below`, same answer, stops at the row it finds; float32 xyz only).

    xyz : (H, W, 3) m, sensor frame; valid : (H, W) bool
    """
    if compiled:
        from .ground_kernels import first_row_below as first_row_kernel
        return int(first_row_kernel(xyz, valid, np.float32(np.tan(np.radians(max_elevation_deg))), col_step))
    p = xyz[:, ::col_step]                                             # (H, W / step, 3) m, sensor frame
    v = valid[:, ::col_step]                                           # (H, W / step) bool
    with np.errstate(invalid="ignore"):                                # invalid cells may hold anything
        up = p[..., 2] > np.float32(np.tan(np.radians(max_elevation_deg))) * np.hypot(p[..., 0], p[..., 1])
    n = v.sum(1)                                                       # (H,) returns per row
    low = (n > 0) & (2 * (up & v).sum(1) <= n)                         # (H,) bool, mostly at or below
    return int(np.argmax(low)) if low.any() else xyz.shape[0]


def column_ground(xyz: np.ndarray, valid: np.ndarray, cfg: GroundConfig, compiled: bool = True) -> GroundModel:
    """The per-column ground walk of the module docstring.

    Parameters
    ----------
    xyz : (H, W, 3) float32 m, sensor frame (x forward, z up); rows highest beam first
    valid : (H, W) bool
    compiled : run the walk as the numba kernels (`ground_kernels`: the walk ~1 ms on 002, the
        whole stage ~4.5 ms); False runs the NumPy reference (`_walk_numpy`, whole-row passes,
        ~20 ms). Both give identical results.

    Returns
    -------
    GroundModel
    """
    h, w = valid.shape
    top = first_row_below(xyz, valid, cfg.max_elevation_deg, compiled=compiled and xyz.dtype == np.float32)
    ground = np.zeros((h, w), bool)
    weak = np.zeros((h, w), bool)
    height = np.zeros((h, w), np.float32)
    if top >= h:
        return GroundModel(ground, weak, height, cfg.sensor_height or 1.8, ground.copy())
    n = h - top
    # rows below the horizon, and one more row (index n) for the virtual cell under the sensor
    z = np.empty((n + 1, w), np.float32)                        # (n + 1, W) m, sensor frame
    r = np.zeros((n + 1, w), np.float32)                        # (n + 1, W) m, horizontal range
    sub = xyz[top:]
    x, y = sub[..., 0], sub[..., 1]
    if compiled:
        from .ground_kernels import prepare_rows, walk_columns   # numba compiles (or loads its cache) on first use
        usable = np.empty((n, w), bool)                         # (n, W) bool
        k, ok, sx, sy = prepare_rows(xyz, valid, top, np.float32(cfg.min_range), np.float32(cfg.height_near_m),
                                     z, r, usable)
        lowest = (k, ok)
        # the kernels keep rows in walk order (nearest first); the NumPy helpers read scan order
        zs, rs, us = z[n - 1::-1], r[n - 1::-1], usable[::-1]   # (n, W) views, scan order
    else:
        z[:n] = sub[..., 2]
        np.sqrt(x * x + y * y, out=r[:n])
        usable = valid[top:] & (r[:n] >= cfg.min_range)        # (n, W) bool
        lowest = lowest_near(z[:n], r[:n], usable, cfg.height_near_m)
        sx, sy = np.where(usable, x, 0).sum(0), np.where(usable, y, 0).sum(0)   # (W,) m
        zs, rs, us = z[:n], r[:n], usable
    h0 = sensor_height(zs, rs, us, cfg, lowest)
    z[n] = -h0
    # each column starts on the road plane's grade along its azimuth (a hill seen past a parked car)
    gx, gy = ground_tilt(x, y, zs, h0, cfg, lowest)
    az = np.arctan2(sy, sx)                                     # (W,) rad, column azimuth
    grade = (gx * np.cos(az) + gy * np.sin(az)).astype(np.float32)   # (W,) 1, dz / dr of the road plane
    if cfg.road_under_harmonics > 0:
        z[n] = -h0 + road_under(zs, rs, us, h0, grade, az, cfg.road_under_harmonics, cfg.init_tol)
    road = np.zeros((h, w), bool)
    g, wk, rd, lift = ground[top:], weak[top:], road[top:], height[top:]   # (n, W) views, filled by the walk
    if compiled:
        f = np.float32
        walk_columns(z, r, usable, f(cfg.init_tol), f(cfg.init_slope), f(cfg.init_max), grade, f(cfg.flat_tol), f(cfg.slope_tol), f(cfg.max_dev),
                     f(cfg.flat_max_grade), f(0.01), f(-cfg.back_tol), f(cfg.obstacle_height), f(cfg.grade_min_dr),
                     f(cfg.max_slope), f(cfg.burst_m), f(cfg.road_step), f(cfg.first_road_step), f(cfg.foot_m), f(cfg.foot_lift),
                     f(cfg.face_grade), g, wk, rd, lift)
        if cfg.stack_faces:
            from .ground_kernels import clear_stacks
            clear_stacks(z, r, usable, g, wk, rd, f(cfg.foot_m), f(cfg.obstacle_height))
    else:
        init_slack = np.minimum(cfg.init_tol + cfg.init_slope * r[:n], cfg.init_max)   # (n, W) m, against the virtual cell
        _walk_numpy(z, r, usable, init_slack, grade, cfg, g, wk, rd, lift)
        if cfg.stack_faces:
            clear_stacks_numpy(z[:n], r[:n], usable, g, wk, rd, cfg.foot_m, cfg.obstacle_height)
    return GroundModel(ground, weak, height, h0, road)


def clear_stacks_numpy(z: np.ndarray, r: np.ndarray, usable: np.ndarray, ground: np.ndarray, weak: np.ndarray,
                       road: np.ndarray, foot_m: float, obstacle: float) -> None:
    """Clear the ground cells that stand on one spot (module docstring, `stack_faces`), in place.

    z, r : (n, W) float32 m, height and horizontal range of the rows below the horizon, scan order
    usable : (n, W) bool; ground, weak, road : (n, W) bool, the walk's masks (changed in place)

    Each column is read nearest row first (from the bottom); a run ends at a usable cell that is
    not ground, or one whose range would widen the run's beyond foot_m. The reference for
    `ground_kernels.clear_stacks` (the same float32 comparisons; tests cross-check them).
    """
    n, w = usable.shape
    foot, over = np.float32(foot_m), np.float32(obstacle)
    for c in range(w):
        run: list[int] = []                                     # scan rows of the open run, nearest first
        for i in list(range(n - 1, -1, -1)) + [-1]:             # -1: the column's end closes the last run
            if i >= 0 and not usable[i, c]:
                continue                                        # no return: the run goes on past it
            take = i >= 0 and bool(ground[i, c])
            if take and run and np.ptp(r[run + [i], c]) <= foot:
                run.append(i)
                continue
            if run and np.ptp(z[run, c]) > over:
                lowest = run[int(np.argmin(z[run, c]))]         # the first of equal lows, as the kernel
                for j in run:
                    if j != lowest:
                        ground[j, c] = weak[j, c] = road[j, c] = False
            run = [i] if take else []


def _walk_numpy(z: np.ndarray, r: np.ndarray, usable: np.ndarray, init_slack: np.ndarray, grade: np.ndarray,
                cfg: GroundConfig, g: np.ndarray, wk: np.ndarray, rd: np.ndarray, lift_out: np.ndarray) -> None:
    """The walk in whole-row NumPy passes, the reference of `ground_kernels.walk_columns`.

    z, r : (n + 1, W) float32 m, height and horizontal range, row n the virtual cell under the sensor;
    usable : (n, W) bool; init_slack : (n, W) float32 m; grade : (W,) float32, the road plane's grade
    (updated in place); g, wk, rd : (n, W) bool outputs (ground, weak, road), zeroed;
    lift_out : (n, W) float32 m output, height above the run's base
    """
    n, w = usable.shape
    over = np.zeros((n, w), bool)                               # (n, W) the cell rose too far above its run's base
    base_row = np.empty((n, w), np.int32)                       # (n, W) row of the base of the cell's run (n: virtual)

    # per column: the last accepted cell, the ground grade there, and the last flat cell (the run base)
    z_prev = z[n].copy()                                        # (W,) m, the virtual cells
    r_prev = np.zeros(w, np.float32)                            # (W,) m
    z_base = z_prev.copy()                                      # (W,) m
    r_base = r_prev.copy()                                      # (W,) m
    b_row = np.full(w, n, np.int32)                             # (W,)
    first = np.ones(w, bool)                                    # (W,) nothing accepted yet
    on_road = np.ones(w, bool)                                  # (W,) no step up taken yet: still the ego's road
    tol, spread, max_grade = np.float32(cfg.flat_tol), np.float32(cfg.slope_tol), np.float32(cfg.max_slope)
    cap, reach, road_step = np.float32(cfg.max_dev), np.float32(cfg.burst_m), np.float32(cfg.road_step)
    first_step = np.float32(cfg.first_road_step)
    steep, noise = np.float32(cfg.flat_max_grade), np.float32(0.01)
    face_grade = np.float32(cfg.face_grade)
    back, obstacle, min_dr = np.float32(-cfg.back_tol), np.float32(cfg.obstacle_height), np.float32(cfg.grade_min_dr)
    f32 = lambda: np.empty(w, np.float32)                      # noqa: E731  (W,) scratch, reused every row
    b8 = lambda: np.empty(w, bool)                              # noqa: E731
    dr, dz, rise_s, dev, slack, db, zb, t1, t2 = (f32() for _ in range(9))
    ui, flat, fb, free, low, m1 = (b8() for _ in range(6))
    for i in range(n - 1, -1, -1):
        zi, ri = z[i], r[i]
        np.subtract(ri, r_prev, out=dr)                         # m, onward from the last accepted cell
        np.greater_equal(dr, back, out=ui)
        ui &= usable[i]
        np.maximum(dr, 0, out=dr)
        np.subtract(zi, z_prev, out=dz)
        # flat: |z - (z_prev + grade dr)| <= min(flat_tol + slope_tol dr, max_dev, flat_max_grade dr + 1 cm)
        np.multiply(grade, dr, out=rise_s)
        np.subtract(dz, rise_s, out=rise_s)                     # m, signed: above the ground's line
        np.abs(rise_s, out=dev)
        np.multiply(dr, spread, out=slack)
        slack += tol
        np.minimum(slack, cap, out=slack)
        np.multiply(dr, steep, out=t1)                          # never up a face (5 cm rows at 17 m pass flat_tol)
        t1 += noise
        np.minimum(slack, t1, out=slack)
        np.copyto(slack, init_slack[i], where=first)
        np.less_equal(dev, slack, out=flat)
        # ...or as it went at the run's base: the ground again beyond an obstacle (or a step back down)
        np.subtract(ri, r_base, out=db)
        np.maximum(db, 0, out=db)
        np.subtract(zi, z_base, out=zb)                         # m above the run's base
        np.multiply(grade, db, out=t1)
        np.subtract(zb, t1, out=t1)                             # m above the base's ground line
        if face_grade > 0:
            # a link flat from the last cell, but far up from the base for its distance, climbs a face
            np.multiply(db, face_grade, out=t2)
            t2 += tol
            flat &= t1 <= t2
        np.abs(t1, out=t1)
        np.multiply(db, spread, out=t2)
        t2 += tol
        np.minimum(t2, cap, out=t2)
        np.less_equal(t1, t2, out=fb)
        flat |= fb
        flat &= ui
        np.greater(ui, flat, out=free)
        np.less_equal(zb, obstacle, out=low)                    # within obstacle_height of the run's base
        step = np.logical_and(free, low, out=wk[i])
        np.greater(free, low, out=over[i])
        np.less_equal(dr, reach, out=m1)                        # an obstacle beyond a gap is not the run's
        over[i] &= m1
        take = np.logical_or(flat, step, out=g[i])
        np.logical_and(flat, on_road, out=rd[i])
        # a step up (even a low curb that passes as flat) leaves the road for good
        np.copyto(t1, road_step)
        np.copyto(t1, first_step, where=first)
        np.greater(rise_s, t1, out=m1)
        m1 &= take
        np.greater(on_road, m1, out=on_road)
        base_row[i] = b_row
        # the grade, between flat cells far enough apart to measure it
        np.greater_equal(dr, min_dr, out=m1)
        m1 &= flat
        np.greater(m1, first, out=m1)
        np.divide(dz, dr, out=grade, where=m1)
        np.minimum(grade, max_grade, out=grade)
        np.maximum(grade, -max_grade, out=grade)
        np.copyto(z_prev, zi, where=take)
        np.copyto(r_prev, ri, where=take)
        np.copyto(z_base, zi, where=flat)
        np.copyto(r_base, ri, where=flat)
        np.copyto(b_row, i, where=flat)
        np.greater(first, take, out=first)
    # a run that burst (a cell rose more than obstacle_height above its base) was an obstacle's
    # foot: its weak cells are not ground
    cols = np.arange(w, dtype=np.int32)
    key = base_row * np.int32(w) + cols                         # (n, W) flat cell of the base (row n: virtual)
    burst = np.zeros((n + 1) * w, bool)
    burst[key[over]] = True
    foot = wk & burst.take(key)
    g &= ~foot
    wk &= ~foot
    # the ground cell right under a vertical face (one rising within foot_m of it) is at ground
    # level, harmless to the curb tests, but may be the face's lowest return: weak, for the CNN
    lift_out[:] = np.where(usable, z[:n] - z.reshape(-1).take(key), 0)  # (n, W) m above the base before the cell
    wall = over & (r[:n] - r.reshape(-1).take(key) <= cfg.foot_m)
    under = np.zeros((n + 1) * w, bool)
    under[key[wall]] = True
    under = under[: n * w].reshape(n, w) & g                    # (n, W) ground cells a face rises from
    high = under & (np.abs(lift_out) > cfg.foot_lift)               # ...that are above the ground before them
    g &= ~high
    wk |= under & ~high
    rd &= g


class PatchworkGround:
    """Patchwork++ (`pypatchworkpp`) on a scan's valid cells; one per detector.

    Patchwork++ prints on construction and keeps state between frames (its adaptive elevation
    and flatness thresholds): it is built at the first frame (with that frame's estimated sensor
    height), silenced, and kept; `reset()` drops it, for a new sequence.
    """

    def __init__(self, cfg: GroundConfig):
        self.cfg = cfg
        self.pw = None

    def reset(self) -> None:
        self.pw = None

    def _build(self, h0: float):
        try:
            import pypatchworkpp
        except ImportError:
            from ..errors import CurbnetInputError
            raise CurbnetInputError("ground.method", "patchwork needs pypatchworkpp (pip install pypatchworkpp==1.4.1)") from None
        p = pypatchworkpp.Parameters()
        p.verbose = False
        p.sensor_height = h0
        p.min_range = self.cfg.min_range
        p.max_range = 80.0
        p.enable_RNR = False    # reflected-noise removal reads intensity in a unit of its own
        p.intensity_thr = 0.0   # (left uninitialised by the binding)
        with _quiet():
            return pypatchworkpp.patchworkpp(p)

    def __call__(self, xyz: np.ndarray, valid: np.ndarray) -> GroundModel:
        h, w = valid.shape
        r = horizontal_range(xyz)
        z = xyz[..., 2]
        h0 = sensor_height(z, r, valid & (r >= self.cfg.min_range), self.cfg)
        if self.pw is None:
            self.pw = self._build(h0)
        idx = np.flatnonzero(valid)
        pts = np.zeros((idx.size, 4), np.float32)               # (N, 4) x y z (intensity unused)
        pts[:, :3] = xyz.reshape(-1, 3)[idx]
        with _quiet():
            self.pw.estimateGround(pts)
        g = np.zeros(h * w, bool)
        g[idx[np.asarray(self.pw.getGroundIndices()).reshape(-1)]] = True
        height = np.where(valid, z + h0, 0).astype(np.float32)  # above the estimated road plane
        return GroundModel(g.reshape(h, w) & valid, np.zeros((h, w), bool), height, h0)


@contextlib.contextmanager
def _quiet():
    """Silence C-level stdout (Patchwork++ prints from C++) for the block."""
    import sys
    sys.stdout.flush()
    fd = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


class GroundModeller:
    """The configured ground model, frame after frame (Patchwork++ keeps state; the walk does not)."""

    def __init__(self, cfg: GroundConfig):
        self.cfg = cfg
        self.patchwork = PatchworkGround(cfg) if cfg.method == "patchwork" else None

    def reset(self) -> None:
        if self.patchwork is not None:
            self.patchwork.reset()

    def __call__(self, xyz: np.ndarray, valid: np.ndarray) -> GroundModel:
        if self.patchwork is not None:
            return self.patchwork(xyz, valid)
        return column_ground(xyz, valid, self.cfg)
