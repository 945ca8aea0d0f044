"""The organized layout: DIR/lidar/NNN.pcd (organized PCD), DIR/labels/NNN.png, DIR/poses.json,
DIR/sensor.yaml.

PCD: HEIGHT beams, WIDTH columns (Pandar64: 64 x 1856), FIELDS x y z intensity, float32, NaN where
there is no return, sensor frame (x forward, y left, z up), row 0 = highest beam. Labels: uint8
PNG of curbnet ids, 0 = no return. poses.json: a list of {"name", "timestamp", "pose"} with the
4x4 sensor-to-world pose. sensor.yaml: the sensor profile (curbnet.sensors) and the unit of the
stored intensity, canonical reflectivity 0..1. A folder without sensor.yaml was written before
sensor profiles: Pandar64, 64 x 1856, intensity 0..255 (read as i / 255).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml
from PIL import Image
from pypcd4 import PointCloud

from .. import pandar64
from ..errors import CurbnetInputError
from ..scan import Scan
from ..sensors import SHIPPED, SensorProfile, load_profile, profile_from_dict
from .atomic import atomic_path

FIELDS = ("x", "y", "z", "intensity")
SENSOR_FILE = "sensor.yaml"
CANONICAL = "reflectivity 0..1"


@dataclass(frozen=True)
class Layout:
    """What a folder's sensor.yaml says: the sensor, and the scale of the stored intensity."""

    profile: SensorProfile | None   # None: not recorded (frames of any shape)
    intensity_max: float            # stored intensity = canonical * intensity_max (255: written before sensor.yaml)

    @property
    def shape(self) -> tuple[int, int] | None:
        return None if self.profile is None else self.profile.shape


LEGACY = Layout(pandar64.PROFILE, 255.0)


def read_layout(root: str | Path) -> Layout:
    """The folder's Layout: from sensor.yaml, or LEGACY (Pandar64, 0..255) without one."""
    path = Path(root) / SENSOR_FILE
    if not path.exists():
        return LEGACY
    try:
        data = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise CurbnetInputError(path, f"invalid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict) or data.get("intensity") != CANONICAL:
        raise CurbnetInputError(path, f"expected 'intensity: {CANONICAL}' and a 'profile' mapping (or null)")
    prof = data.get("profile")
    return Layout(None if prof is None else profile_from_dict(prof, f"{path}: profile"), 1.0)


def write_layout(root: str | Path, profile: SensorProfile | str | None) -> None:
    """Write DIR/sensor.yaml for frames of `profile` (a shipped name, a profile, or None: not known)."""
    if isinstance(profile, str):
        profile = load_profile(profile) if profile in SHIPPED else None
    body = {"intensity": CANONICAL, "profile": None if profile is None else profile.to_dict()}
    with atomic_path(Path(root) / SENSOR_FILE) as tmp:
        tmp.write_text(yaml.safe_dump(body, sort_keys=False))


def write_pcd(path: str | Path, scan: Scan) -> None:
    """Write the scan's xyz and intensity (canonical, as it is) as an organized binary PCD, atomically."""
    h, w = scan.shape
    pts = np.concatenate([scan.xyz, scan.intensity[..., None]], axis=-1).reshape(-1, 4).copy()
    pts[~scan.valid.reshape(-1)] = np.nan  # the layout's "no return"
    pc = PointCloud.from_points(pts.astype(np.float32), FIELDS, (np.float32,) * 4)
    pc.metadata = pc.metadata.model_copy(update={"width": w, "height": h})
    with atomic_path(path) as tmp:
        pc.save(tmp)


def read_pcd(path: str | Path, shape: tuple[int, int] | None = (pandar64.H, pandar64.W)):
    """Read an organized PCD. Returns xyz (H, W, 3) float32, intensity (H, W) float32, valid (H, W) bool."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    try:
        pc = PointCloud.from_path(path)
        h, w = int(pc.metadata.height), int(pc.metadata.width)
        missing = [f for f in FIELDS if f not in pc.fields]
        if missing:
            raise CurbnetInputError(path, f"PCD lacks fields {missing}, has {list(pc.fields)}")
        data = pc.numpy(FIELDS).astype(np.float32)
    except CurbnetInputError:
        raise
    except Exception as exc:  # pypcd4 raises many kinds on truncated or garbled files
        raise CurbnetInputError(path, f"corrupt PCD ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if h < 2 or data.shape[0] != h * w:
        raise CurbnetInputError(path, f"not an organized PCD: HEIGHT {h} WIDTH {w}, {data.shape[0]} points")
    if shape is not None and (h, w) != tuple(shape):
        raise CurbnetInputError(path, f"expected HEIGHT {shape[0]} WIDTH {shape[1]}, got HEIGHT {h} WIDTH {w}")
    data = data.reshape(h, w, 4)
    valid = np.isfinite(data[..., :3]).all(-1)
    if not valid.any():
        raise CurbnetInputError(path, "empty scan: no finite point")
    xyz = np.where(valid[..., None], data[..., :3], 0).astype(np.float32)
    intensity = np.where(valid & np.isfinite(data[..., 3]), data[..., 3], 0).astype(np.float32)
    return xyz, intensity, valid


def write_labels(path: str | Path, labels: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        Image.fromarray(labels.astype(np.uint8), mode="L").save(tmp, format="PNG")


def read_labels(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) uint8 curbnet ids from a PNG; a clear error for a bad file or size."""
    path = Path(path)
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode not in ("L", "P"):
                raise CurbnetInputError(path, f"label PNG must be 8-bit grey, got mode {im.mode}")
            labels = np.asarray(im, dtype=np.uint8)
    except CurbnetInputError:
        raise
    except FileNotFoundError:
        raise CurbnetInputError(path, "file not found") from None
    except Exception as exc:
        raise CurbnetInputError(path, f"corrupt PNG ({type(exc).__name__})") from None
    if labels.shape != tuple(shape):
        raise CurbnetInputError(path, f"label image is {labels.shape[1]}x{labels.shape[0]}, scan is {shape[1]}x{shape[0]}")
    if labels.max() > 13:
        raise CurbnetInputError(path, f"label id {int(labels.max())} is not a curbnet id (0..13)")
    return labels


def write_organized_frame(root: str | Path, scan: Scan) -> None:
    """Write one frame's PCD and (if present) label PNG under `root`. Poses go through `write_poses`;
    root/sensor.yaml is written from the scan's sensor unless the folder has one already."""
    root = Path(root)
    if not (root / SENSOR_FILE).exists():
        write_layout(root, scan.sensor)
    write_pcd(root / "lidar" / f"{scan.name}.pcd", scan)
    if scan.labels is not None:
        write_labels(root / "labels" / f"{scan.name}.png", np.where(scan.valid, scan.labels, 0))


def write_poses(root: str | Path, scans_meta: list[tuple[str, float, np.ndarray]]) -> None:
    """poses.json: [{"name", "timestamp", "pose": 4x4 sensor -> world}] in frame order."""
    body = [{"name": n, "timestamp": float(t), "pose": np.asarray(p, float).tolist()} for n, t, p in scans_meta]
    with atomic_path(Path(root) / "poses.json") as tmp:
        tmp.write_text(json.dumps(body, indent=1))


def read_organized_frame(pcd_path: str | Path, label_path: str | Path | None = None,
                         pose: np.ndarray | None = None, timestamp: float = 0.0,
                         shape: tuple[int, int] | None | str = "layout", layout: Layout | None = None) -> Scan:
    """Read one organized frame. Points are the H*W cells in row-major order.

    layout : the folder's (default: read from DIR/sensor.yaml beside DIR/lidar/); shape : the
    expected (H, W), None for any, "layout" for the layout's.
    """
    pcd_path = Path(pcd_path)
    layout = read_layout(pcd_path.parent.parent) if layout is None else layout
    xyz, intensity, valid = read_pcd(pcd_path, layout.shape if shape == "layout" else shape)
    if layout.intensity_max != 1.0:
        intensity = (intensity / np.float32(layout.intensity_max)).astype(np.float32)
    labels = None
    if label_path is not None and Path(label_path).exists():
        labels = read_labels(label_path, valid.shape)
        labels = np.where(valid, labels, 0).astype(np.uint8)
    return Scan(xyz, intensity, valid, labels, np.eye(4) if pose is None else np.asarray(pose, float),
                timestamp, name=pcd_path.stem, source=str(pcd_path),
                sensor="" if layout.profile is None else layout.profile.name)


class OrganizedSequence:
    """The frames of an organized folder, in file-name order; indexable and iterable."""

    def __init__(self, root: str | Path, shape: tuple[int, int] | None | str = "layout"):
        self.root = Path(root)
        if not (self.root / "lidar").is_dir():
            raise CurbnetInputError(self.root, "not an organized folder: no lidar/ inside")
        self.layout = read_layout(self.root)
        self.profile = self.layout.profile
        self.shape = self.layout.shape if shape == "layout" else shape
        self.pcd_paths = sorted((self.root / "lidar").glob("*.pcd"))
        if not self.pcd_paths:
            raise CurbnetInputError(self.root / "lidar", "no .pcd files")
        self.poses: dict[str, tuple[float, np.ndarray]] = {}
        pose_file = self.root / "poses.json"
        if pose_file.exists():
            try:
                for entry in json.loads(pose_file.read_text()):
                    pose = np.asarray(entry["pose"], dtype=np.float64)
                    if pose.shape != (4, 4):
                        raise ValueError("pose is not 4x4")
                    self.poses[str(entry["name"])] = (float(entry["timestamp"]), pose)
            except Exception as exc:
                raise CurbnetInputError(pose_file, f"corrupt poses file ({exc})") from None

    @property
    def names(self) -> list[str]:
        return [p.stem for p in self.pcd_paths]

    def __len__(self) -> int:
        return len(self.pcd_paths)

    def __getitem__(self, i: int) -> Scan:
        p = self.pcd_paths[i]
        period = pandar64.FRAME_PERIOD_S if self.profile is None else self.profile.frame_period_s
        ts, pose = self.poses.get(p.stem, (float(i) * period, np.eye(4)))
        return read_organized_frame(p, self.root / "labels" / f"{p.stem}.png", pose, ts, self.shape, self.layout)

    def __iter__(self) -> Iterator[Scan]:
        for i in range(len(self)):
            yield self[i]
