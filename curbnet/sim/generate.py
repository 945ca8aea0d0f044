"""Scans from scenes: the ego pose per frame, sensor effects (noise, dropouts, range, intensity),
labels and truth, in memory (`simulate`) or as an organized folder (`write_sequence`)."""
from __future__ import annotations

import zlib
from pathlib import Path
from typing import Iterator

import numpy as np
from tqdm import tqdm

from .. import classes as C
from .. import pandar64
from ..io.atomic import atomic_dir
from ..io.organized import write_organized_frame, write_poses
from ..scan import Scan
from .raycast import DIRS, MAX_RANGE_M, cast_ground, cast_objects
from .scenarios import build_scene
from .scene import Scene
from .truth import MASK_TOL_M, SimTruth, curb_lines, write_truth

RANGE_NOISE_M = 0.02
NOISE_CLIP_M = 0.05    # 2.5 sigma: keeps every return within a few cm of the surface it hit
MIN_RANGE_M = 0.5
# (14,) mean reflectivity (PandaSet-like 0..255) of ground classes, indexed by class id
GROUND_INTENSITY = np.zeros(14, np.float32)
GROUND_INTENSITY[[C.ROAD, C.ROAD_MARKING, C.SIDEWALK, C.GROUND]] = [7.0, 40.0, 11.0, 7.0]  # PandaSet 002 medians; paint brighter


def _rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def ego_pose(scene: Scene, i: int) -> np.ndarray:
    """(4, 4) sensor -> world pose at frame i: on the road, heading along the lane, rolled by the crown."""
    s, d = scene.ego_s[i], scene.ego_d[i]
    ds = np.gradient(scene.ego_d, scene.ego_s)[i] if len(scene.ego_s) > 1 else 0.0
    xy = scene.road.to_world(np.array(s), np.array(d))
    _, th = scene.road.frame(np.array(s))
    hw, crown = scene.sides[0, 0], scene.sides[0, 1]
    roll = np.arctan(-2.0 * crown * d / hw**2)  # the crown tilts the car: the centre side is higher
    pitch = np.deg2rad(0.3) * np.sin(0.7 * i + zlib.crc32(scene.name.encode()) % 7)
    pose = np.eye(4)
    pose[:3, :3] = _rotation(float(th) + float(np.arctan(ds)), float(pitch), float(roll))
    pose[:3, 3] = [xy[0], xy[1], float(scene.ground(np.array([s]), np.array([d]))[0]) + scene.mount_m]
    return pose


def render(scene: Scene, i: int, rng: np.random.Generator) -> tuple[Scan, SimTruth]:
    """Ray-cast frame i of the scene: the Scan (sensor frame) and its SimTruth."""
    pose = ego_pose(scene, i)
    t_s = i * pandar64.FRAME_PERIOD_S
    origin = pose[:3, 3]
    dirs = DIRS @ pose[:3, :3].T  # (H, W, 3) world ray directions
    yaw = float(np.arctan2(pose[1, 0], pose[0, 0]))
    t_o, lab_o, int_o = cast_objects(scene.objects_at(t_s), origin, dirs, yaw)  # (H, W) metres, ids, reflectivity
    t_g = cast_ground(scene, origin, dirs, t_o)  # (H, W) metres
    obj = t_o < t_g
    t_true = np.where(obj, t_o, t_g)  # (H, W) metres, noise-free range
    hit = np.isfinite(t_true) & (t_true <= MAX_RANGE_M)
    ground = hit & ~obj

    labels = np.where(obj, lab_o, 0).astype(np.uint8)  # (H, W) class ids
    inten = np.where(obj, int_o, 0).astype(np.float32)  # (H, W) mean reflectivity
    pg = origin + t_true[ground][:, None] * dirs[ground]  # (G, 3) world, noise-free ground hits
    s_g, d_g = scene.road.lookup(pg[:, 0], pg[:, 1])
    _, lab_g, q_g = scene.ground(s_g, d_g, with_labels=True)
    labels[ground] = lab_g
    inten[ground] = GROUND_INTENSITY[lab_g]
    labels[~hit] = 0

    noise = np.clip(rng.normal(0.0, RANGE_NOISE_M, t_true.shape), -NOISE_CLIP_M, NOISE_CLIP_M)
    porous = labels == C.VEGETATION  # foliage returns come from inside the crown, not its hull
    noise = noise + porous * rng.uniform(0.0, 0.4, t_true.shape)
    t_meas = np.where(hit, t_true + noise, 0.0)  # (H, W) metres, measured range
    p_drop = 0.01 + 0.15 * np.square(t_meas / MAX_RANGE_M) + 0.1 * porous
    valid = hit & (rng.random(t_true.shape) >= p_drop) & (t_meas > MIN_RANGE_M) & (t_meas <= MAX_RANGE_M)
    inten = np.clip(inten * rng.lognormal(0.0, 0.25, inten.shape), 0.0, 255.0).astype(np.float32)
    labels[~valid] = 0
    xyz = np.where(valid[..., None], t_meas[..., None] * DIRS, 0.0).astype(np.float32)  # (H, W, 3) sensor frame
    inten[~valid] = 0.0

    # curb mask, judged on the measured point as a user would see it
    curb = np.zeros(valid.shape, bool)  # (H, W)
    near = np.zeros(valid.shape, bool)
    near[ground] = np.abs(q_g) < 1.0
    near &= valid
    p = (pose @ np.column_stack([xyz[near].astype(np.float64), np.ones(near.sum())]).T).T  # (M, 4) world
    s_m, d_m = scene.road.lookup(p[:, 0], p[:, 1])
    curb[near] = scene.curb_distance(s_m, d_m, p[:, 2]) <= MASK_TOL_M

    left, left_seg, right, right_seg = curb_lines(scene, float(scene.ego_s[i]), np.linalg.inv(pose))
    scan = Scan(xyz, inten, valid, labels, pose, t_s, name=f"{i:03d}", source=f"sim:{scene.name}")
    return scan, SimTruth(curb, left, right, left_seg, right_seg)


def _frame_rng(scenario: str, seed: int, i: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(scenario.encode()), int(seed), 1 + i])


def simulate(scenario: str, frames: int, seed: int, progress: bool = False) -> Iterator[tuple[Scan, SimTruth]]:
    """Yield `frames` (Scan, SimTruth) pairs of a scenario; the same seed gives identical scans."""
    scene = build_scene(scenario, seed, frames)
    for i in tqdm(range(frames), desc=f"simulate {scenario}", unit="scan", disable=not progress):
        yield render(scene, i, _frame_rng(scenario, seed, i))


def write_sequence(out_dir: str | Path, scenario: str, frames: int, seed: int, progress: bool = False) -> Path:
    """Write OUT/lidar/*.pcd, OUT/labels/*.png, OUT/poses.json and OUT/truth/*.npz, atomically as a whole."""
    out_dir = Path(out_dir)
    with atomic_dir(out_dir, marker="poses.json") as tmp:  # an existing OUT must be a sequence
        meta = []
        for scan, truth in simulate(scenario, frames, seed, progress):
            write_organized_frame(tmp, scan)
            write_truth(tmp / "truth" / f"{scan.name}.npz", truth)
            meta.append((scan.name, scan.timestamp, scan.pose))
        write_poses(tmp, meta)
    return out_dir
