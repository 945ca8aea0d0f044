"""Scans from scenes: the ego pose per frame, sensor effects (noise, dropouts, range, intensity),
labels and truth, in memory (`simulate`) or as an organized folder (`write_sequence`) or a
SemanticKITTI sequence folder (`write_kitti_sequence`).

The sensor is a profile (curbnet.sensors, default the Pandar64): its rays (sim.raycast.RayGrid),
range limit, mounting and intensities. Where the rays are the range image's cells (Pandar64) the
scan is the ray image itself; where they are the sensor's firings (HDL-64E, ~2165 a ring at
KITTI's uneven azimuth steps), the returns are listed in KITTI's scan order (ring after ring, each
from forward, counter-clockwise) and organized as a KITTI scan is read (curbnet.io.points), so
the Scan maps back to them (`Scan.point_cell`). Intensity is canonical reflectivity 0..1.
"""
from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
from tqdm import tqdm

from .. import classes as C
from ..io.atomic import atomic_dir
from ..io.organized import write_organized_frame, write_poses
from ..scan import Scan
from ..sensors import SensorProfile, load_profile
from .raycast import DIRS, MAX_RANGE_M, cast_ground, cast_objects, ray_grid
from .scenarios import build_scene
from .scene import Scene
from .truth import MASK_TOL_M, SimTruth, curb_lines, write_truth

RANGE_NOISE_M = 0.02
NOISE_CLIP_M = 0.05    # 2.5 sigma: keeps every return within a few cm of the surface it hit
MIN_RANGE_M = 0.5
GROUND_IDS = [C.ROAD, C.ROAD_MARKING, C.SIDEWALK, C.GROUND]   # the order of SimEffects.ground_intensity
__all__ = ["DIRS", "Firings", "render", "render_firings", "simulate", "write_kitti_sequence", "write_sequence"]


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def ego_pose(scene: Scene, i: int, mount_offset_m: float = 0.0) -> np.ndarray:
    """(4, 4) sensor -> world pose at frame i: on the road, heading along the lane, rolled by the crown;
    the sensor sits scene.mount_m + mount_offset_m above the road."""
    s, d = scene.ego_s[i], scene.ego_d[i]
    ds = np.gradient(scene.ego_d, scene.ego_s)[i] if len(scene.ego_s) > 1 else 0.0
    xy = scene.road.to_world(np.array(s), np.array(d))
    _, th = scene.road.frame(np.array(s))
    hw, crown = scene.sides[0, 0], scene.sides[0, 1]
    # the crown and cross-slope tilt the car (the centre side is higher); the mount adds its own tilt
    roll = np.arctan(-2.0 * crown * d / hw**2 + scene.cross_slope) + scene.mount_tilt[1]
    pitch = np.deg2rad(0.3) * np.sin(0.7 * i + zlib.crc32(scene.name.encode()) % 7) + scene.mount_tilt[0]
    pose = np.eye(4)
    pose[:3, :3] = _rotation(float(th) + float(np.arctan(ds)), float(pitch), float(roll))
    mount = scene.mount_m + mount_offset_m if mount_offset_m else scene.mount_m
    pose[:3, 3] = [xy[0], xy[1], float(scene.ground(np.array([s]), np.array([d]))[0]) + mount]
    return pose


@dataclass
class Firings:
    """One frame as the sensor fired it: (H, F) rays, before any organizing."""

    xyz: np.ndarray         # (H, F, 3) float32 metres, sensor frame; 0 where no return
    intensity: np.ndarray   # (H, F) float32 canonical reflectivity 0..1
    valid: np.ndarray       # (H, F) bool, a return
    labels: np.ndarray      # (H, F) uint8 curbnet ids, 0 where no return
    curb: np.ndarray        # (H, F) bool, exact curb truth
    azimuth_deg: np.ndarray  # (H, F) deg CCW from forward of each ray
    pose: np.ndarray        # (4, 4) sensor -> world
    timestamp: float        # s
    truth: SimTruth         # lines (sensor frame); its curb is the (H, F) mask
    name: str
    source: str

    def scan_order(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat (H*F) indices of the returns in KITTI's scan order (ring after ring, highest first,
        each from forward counter-clockwise), and each one's ring (row)."""
        h, f = self.valid.shape
        ccw = np.mod(self.azimuth_deg, 360.0)                                  # (H, F) deg from forward
        order = np.lexsort((ccw.reshape(-1), np.repeat(np.arange(h), f)))     # ring, then azimuth
        order = order[self.valid.reshape(-1)[order]]
        return order, order // f

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(N, 4) float32 x y z intensity, (N,) uint8 labels, (N,) bool curb, (N,) int64 ring, in scan order."""
        order, ring = self.scan_order()
        pts = np.column_stack([self.xyz.reshape(-1, 3)[order], self.intensity.reshape(-1)[order]]).astype(np.float32)
        return pts, self.labels.reshape(-1)[order], self.curb.reshape(-1)[order], ring


def render_firings(scene: Scene, i: int, rng: np.random.Generator, sensor: SensorProfile | str | None = None) -> Firings:
    """Ray-cast frame i of the scene with the sensor's rays (default the Pandar64)."""
    profile = load_profile(sensor)
    grid = ray_grid(profile)
    sim = profile.sim
    max_range = sim.max_range_m
    pose = ego_pose(scene, i, sim.mount_offset_m)
    t_s = i * profile.frame_period_s
    origin = pose[:3, 3]
    dirs = grid.dirs @ pose[:3, :3].T  # (H, F, 3) world ray directions
    yaw = float(np.arctan2(pose[1, 0], pose[0, 0]))
    t_o, lab_o, int_o = cast_objects(scene.objects_at(t_s), origin, dirs, yaw, grid, max_range)  # (H, F) metres, ids, reflectivity
    t_g = cast_ground(scene, origin, dirs, t_o, max_range)  # (H, F) metres
    obj = t_o < t_g
    t_true = np.where(obj, t_o, t_g)  # (H, F) metres, noise-free range
    hit = np.isfinite(t_true) & (t_true <= max_range)
    ground = hit & ~obj

    labels = np.where(obj, lab_o, 0).astype(np.uint8)  # (H, F) class ids
    # scenario reflectivity is PandaSet-like 0..255; the scene's gain is its domain-randomized draw
    obj_scale = sim.object_gain * scene.object_gain * profile.intensity_max / 255.0
    if obj_scale != 1.0:
        int_o = (int_o * obj_scale).astype(np.float32)
    inten = np.where(obj, int_o, 0).astype(np.float32)  # (H, F) mean reflectivity, sensor units
    pg = origin + t_true[ground][:, None] * dirs[ground]  # (G, 3) world, noise-free ground hits
    s_g, d_g = scene.road.lookup(pg[:, 0], pg[:, 1])
    _, lab_g, q_g = scene.ground(s_g, d_g, with_labels=True)
    labels[ground] = lab_g
    ground_table = np.zeros(14, np.float32)
    ground_table[GROUND_IDS] = sim.ground_intensity
    inten[ground] = ground_table[lab_g] if scene.ground_gain is None else ground_table[lab_g] * scene.ground_gain[lab_g]
    labels[~hit] = 0

    clip = max(NOISE_CLIP_M, 2.5 * scene.range_noise)
    noise = np.clip(rng.normal(0.0, scene.range_noise, t_true.shape), -clip, clip)
    porous = labels == C.VEGETATION  # foliage returns come from inside the crown, not its hull
    noise = noise + porous * rng.uniform(0.0, 0.4, t_true.shape)
    t_meas = np.where(hit, t_true + noise, 0.0)  # (H, F) metres, measured range
    p_drop = 0.01 + 0.15 * np.square(t_meas / max_range) + 0.1 * porous
    valid = hit & (rng.random(t_true.shape) >= p_drop) & (t_meas > MIN_RANGE_M) & (t_meas <= max_range)
    if scene.row_drop_p > 0:  # whole beams missing (a dirty window, a dead laser)
        valid &= (rng.random(t_true.shape[0]) >= scene.row_drop_p)[:, None]
    inten = np.clip(inten * rng.lognormal(0.0, 0.25, inten.shape), 0.0, profile.intensity_max).astype(np.float32)
    labels[~valid] = 0
    xyz = np.where(valid[..., None], t_meas[..., None] * grid.dirs, 0.0).astype(np.float32)  # (H, F, 3) sensor frame
    inten[~valid] = 0.0

    # curb mask, judged on the measured point as a user would see it
    curb = np.zeros(valid.shape, bool)  # (H, F)
    near = np.zeros(valid.shape, bool)
    near[ground] = np.abs(q_g) < 1.0
    near &= valid
    p = (pose @ np.column_stack([xyz[near].astype(np.float64), np.ones(near.sum())]).T).T  # (M, 4) world
    s_m, d_m = scene.road.lookup(p[:, 0], p[:, 1])
    curb[near] = scene.curb_distance(s_m, d_m, p[:, 2]) <= MASK_TOL_M

    left, left_seg, right, right_seg = curb_lines(scene, float(scene.ego_s[i]), np.linalg.inv(pose))
    return Firings(xyz, profile.to_canonical(inten), valid, labels, curb, grid.azimuth_deg, pose, t_s,
                   SimTruth(curb, left, right, left_seg, right_seg), f"{i:03d}", f"sim:{scene.name}")


def render(scene: Scene, i: int, rng: np.random.Generator, sensor: SensorProfile | str | None = None
           ) -> tuple[Scan, SimTruth]:
    """Ray-cast frame i of the scene: the Scan (sensor frame) and its SimTruth (default sensor: Pandar64)."""
    profile = load_profile(sensor)
    fr = render_firings(scene, i, rng, profile)
    if ray_grid(profile).on_columns:  # the rays are the cells
        scan = Scan(fr.xyz, fr.intensity, fr.valid, fr.labels, fr.pose, fr.timestamp, name=fr.name,
                    source=fr.source, sensor=profile.name)
        return scan, fr.truth
    from ..io.points import organize_points, sweep_columns
    pts, lab, curb, ring = fr.points()
    ok = np.ones(ring.shape, bool)
    az = np.degrees(np.arctan2(pts[:, 1], pts[:, 0]))
    col = sweep_columns(az, ring, ok, profile.columns)
    org = organize_points(pts[:, :3], pts[:, 3], ring, col, ok, profile.shape, fr.pose)
    labels = np.where(org.valid, lab[org.winner], 0).astype(np.uint8)
    t = fr.truth
    truth = SimTruth(org.valid & curb[org.winner], t.left, t.right, t.left_segment, t.right_segment)
    scan = Scan(org.xyz, org.intensity, org.valid, labels, fr.pose, fr.timestamp, org.point_cell,
                org.point_has_cell, name=fr.name, source=fr.source, sensor=profile.name)
    return scan, truth


def _frame_rng(scenario: str, seed: int, i: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(scenario.encode()), int(seed), 1 + i])


def simulate(scenario: str, frames: int, seed: int, progress: bool = False,
             sensor: SensorProfile | str | None = None, variation: str = "default") -> Iterator[tuple[Scan, SimTruth]]:
    """Yield `frames` (Scan, SimTruth) pairs of a scenario; the same seed (and variation) gives identical scans.

    sensor : a profile, shipped name ("pandar64", the default; "hdl64") or YAML path.
    variation : the scene and sensor parameter ranges (curbnet.sim.scenarios.VARIATIONS: "default",
        the domain-randomized "train", the out-of-range "unseen")."""
    profile = load_profile(sensor)
    scene = build_scene(scenario, seed, frames, variation)
    for i in tqdm(range(frames), desc=f"simulate {scenario}", unit="scan", disable=not progress):
        yield render(scene, i, _frame_rng(scenario, seed, i), profile)


def write_sequence(out_dir: str | Path, scenario: str, frames: int, seed: int, progress: bool = False,
                   sensor: SensorProfile | str | None = None, variation: str = "default") -> Path:
    """Write OUT/lidar/*.pcd, OUT/labels/*.png, OUT/poses.json, OUT/sensor.yaml and OUT/truth/*.npz,
    atomically as a whole."""
    from ..io.organized import write_layout
    out_dir = Path(out_dir)
    profile = load_profile(sensor)
    with atomic_dir(out_dir, marker="poses.json") as tmp:  # an existing OUT must be a sequence
        write_layout(tmp, profile)
        meta = []
        for scan, truth in simulate(scenario, frames, seed, progress, profile, variation):
            write_organized_frame(tmp, scan)
            write_truth(tmp / "truth" / f"{scan.name}.npz", truth)
            meta.append((scan.name, scan.timestamp, scan.pose))
        write_poses(tmp, meta)
    return out_dir


def write_kitti_sequence(out_dir: str | Path, scenario: str, frames: int, seed: int, progress: bool = False,
                         sensor: SensorProfile | str | None = "hdl64", variation: str = "default") -> Path:
    """Write a SemanticKITTI sequence folder, atomically as a whole: OUT/velodyne/NNNNNN.bin,
    OUT/labels/NNNNNN.label (SemanticKITTI ids), OUT/times.txt, OUT/calib.txt (KITTI's Tr),
    OUT/poses.txt (camera-0 poses, the first identity) and OUT/truth/NNNNNN.npz (exact truth: the
    curb flag of every .bin point in file order under `points`, the lines in the sensor frame).
    """
    from ..io.kitti import write_kitti_frame, write_kitti_meta
    out_dir = Path(out_dir)
    profile = load_profile(sensor)
    scene = build_scene(scenario, seed, frames, variation)
    with atomic_dir(out_dir) as tmp:
        times, poses = [], []
        for i in tqdm(range(frames), desc=f"simulate {scenario}", unit="scan", disable=not progress):
            fr = render_firings(scene, i, _frame_rng(scenario, seed, i), profile)
            pts, lab, curb, _ = fr.points()
            pts[:, 3] = profile.from_canonical(pts[:, 3])
            name = f"{i:06d}"
            write_kitti_frame(tmp, name, pts, lab)
            t = fr.truth
            write_truth(tmp / "truth" / f"{name}.npz", SimTruth(curb, t.left, t.right, t.left_segment, t.right_segment))
            times.append(fr.timestamp)
            poses.append(fr.pose)
        write_kitti_meta(tmp, times, np.stack(poses))
    return out_dir


def source_key() -> str:
    """10 hex digits of the simulator's source files: part of every cache key of rendered scans, so
    a changed simulator never serves old scans."""
    h = hashlib.sha1()
    for f in sorted(Path(__file__).parent.glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:10]
