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

from .. import pandar64
from ..errors import CurbnetInputError
from ..scan import Scan
from ..sensors import SHIPPED, SensorProfile, load_profile, profile_from_dict
from .atomic import atomic_path
from .validate import finite_number, read_json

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
    from pypcd4 import PointCloud   # here, not at the top: 0.3 s of import a process that reads no PCD skips
    pc = PointCloud.from_points(pts.astype(np.float32), FIELDS, (np.float32,) * 4)
    pc.metadata = pc.metadata.model_copy(update={"width": w, "height": h})
    with atomic_path(path) as tmp:
        pc.save(tmp)


PCD_ENCODINGS = ("binary", "binary_compressed", "ascii")
MAX_RANGE_M = 1000.0      # m from the sensor; farther is no lidar return (a Pandar64 reaches 200 m)
MAX_HEADER_LINES = 10     # VERSION FIELDS SIZE TYPE COUNT WIDTH HEIGHT VIEWPOINT POINTS DATA


def _pcd_header(path: Path, raw: bytes) -> tuple[dict[str, list[str]], int]:
    """The PCD header's lines by keyword, and the byte offset where the data starts (after DATA)."""
    head: dict[str, list[str]] = {}
    pos = 0
    lines = 0
    while pos < len(raw) and lines <= MAX_HEADER_LINES:
        nl = raw.find(b"\n", pos)
        if nl < 0:
            break
        line = raw[pos:nl]
        pos = nl + 1
        try:
            text = line.decode("ascii").strip()
        except UnicodeDecodeError:
            raise CurbnetInputError(path, "corrupt PCD header (not ASCII)") from None
        if not text or text.startswith("#"):
            continue
        lines += 1
        key, *values = text.split()
        if key.upper() in head:
            raise CurbnetInputError(path, f"corrupt PCD header ({key} given twice)")
        head[key.upper()] = values
        if key.upper() == "DATA":
            return head, pos
    raise CurbnetInputError(path, f"corrupt PCD header (no DATA line within {MAX_HEADER_LINES} header lines)")


def check_pcd_layout(path: Path, head: dict[str, list[str]], data_bytes: bytes) -> None:
    """The header's fields, types, sizes and counts, and the data's size against POINTS."""
    import struct
    fields, sizes, types, counts = (head.get(k, []) for k in ("FIELDS", "SIZE", "TYPE", "COUNT"))
    if not (len(fields) == len(sizes) == len(types) == len(counts)) or not fields:
        raise CurbnetInputError(path, f"PCD header lists {len(fields)} FIELDS, {len(sizes)} SIZE, "
                                      f"{len(types)} TYPE, {len(counts)} COUNT entries (one per field)")
    if len(set(fields)) != len(fields):
        raise CurbnetInputError(path, f"PCD FIELDS repeat a name: {' '.join(fields)}")
    missing = [f for f in FIELDS if f not in fields]
    if missing:
        raise CurbnetInputError(path, f"PCD lacks fields {missing}, has {fields}")
    for f in FIELDS:
        k = fields.index(f)
        if types[k] != "F" or sizes[k] not in ("4", "8") or counts[k] != "1":
            raise CurbnetInputError(path, f"PCD field {f} is TYPE {types[k]} SIZE {sizes[k]} COUNT {counts[k]}; "
                                          "it must be one float (TYPE F, SIZE 4 or 8, COUNT 1)")
    try:
        itemsize = sum(int(s) * int(c) for s, c in zip(sizes, counts))
        width, height, points = (int(head.get(k, ["?"])[0]) for k in ("WIDTH", "HEIGHT", "POINTS"))
    except ValueError:
        raise CurbnetInputError(path, "corrupt PCD header (SIZE, COUNT, WIDTH, HEIGHT, POINTS must be integers)") from None
    if points != width * height:
        raise CurbnetInputError(path, f"PCD POINTS {points} is not WIDTH x HEIGHT = {width} x {height}")
    encoding = head["DATA"][0] if head["DATA"] else ""
    if encoding not in PCD_ENCODINGS:
        raise CurbnetInputError(path, f"PCD DATA {encoding!r} is none of {', '.join(PCD_ENCODINGS)}")
    if encoding == "binary" and len(data_bytes) != points * itemsize:
        raise CurbnetInputError(path, f"PCD data is {len(data_bytes)} bytes; {points} points of {itemsize} bytes "
                                      f"need {points * itemsize}")
    if encoding == "binary_compressed":
        if len(data_bytes) < 8:
            raise CurbnetInputError(path, "PCD compressed data is truncated")
        packed, unpacked = struct.unpack("II", data_bytes[:8])
        if packed + 8 != len(data_bytes) or unpacked != points * itemsize:
            raise CurbnetInputError(path, f"PCD compressed data declares {packed} -> {unpacked} bytes; the file holds "
                                          f"{len(data_bytes) - 8}, and {points} points need {points * itemsize}")


def read_pcd(path: str | Path, shape: tuple[int, int] | None = (pandar64.H, pandar64.W)):
    """Read an organized PCD. Returns xyz (H, W, 3) float32, intensity (H, W) float32, valid (H, W) bool.

    The header is checked against the data (fields, float types, sizes, POINTS = WIDTH x HEIGHT, the
    data's length), and the values against the layout: a cell is a return (finite x y z, finite
    intensity >= 0, not exactly at the origin, within MAX_RANGE_M) or no return (x y z all NaN).
    """
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    raw = path.read_bytes()
    head, start = _pcd_header(path, raw)
    check_pcd_layout(path, head, raw[start:])
    try:
        import io

        from pypcd4 import PointCloud   # imported once, on the first frame (see write_pcd)
        pc = PointCloud.from_fileobj(io.BytesIO(raw))
        h, w = int(pc.metadata.height), int(pc.metadata.width)
        data = pc.numpy(FIELDS).astype(np.float32)
    except Exception as exc:  # pypcd4 raises many kinds on garbled files
        raise CurbnetInputError(path, f"corrupt PCD ({type(exc).__name__}: {exc})".splitlines()[0][:200]) from None
    if h < 2 or data.shape[0] != h * w:
        raise CurbnetInputError(path, f"not an organized PCD: HEIGHT {h} WIDTH {w}, {data.shape[0]} points")
    if shape is not None and (h, w) != tuple(shape):
        raise CurbnetInputError(path, f"expected HEIGHT {shape[0]} WIDTH {shape[1]}, got HEIGHT {h} WIDTH {w}")
    data = data.reshape(h, w, 4)
    finite = np.isfinite(data[..., :3])                                   # (H, W, 3) bool
    valid = finite.all(-1)                                                # (H, W) bool, a return
    nan = np.isnan(data[..., :3])
    if not (valid | nan.all(-1)).all():
        n = int((~(valid | nan.all(-1))).sum())
        raise CurbnetInputError(path, f"{n} cells hold infinite or partly-NaN x y z (no return is x y z all NaN)")
    if not valid.any():
        raise CurbnetInputError(path, "empty scan: no finite point")
    inten = data[..., 3][valid]
    if not (np.isfinite(inten).all() and inten.min() >= 0):
        raise CurbnetInputError(path, "a return's intensity is NaN, infinite or negative")
    xyz_v = data[..., :3][valid].astype(np.float64)                      # (M, 3) m
    at_origin = int((xyz_v == 0).all(1).sum())
    if at_origin:
        raise CurbnetInputError(path, f"{at_origin} returns lie exactly at the origin (0, 0, 0): not lidar returns "
                                      "(no return is NaN in this layout)")
    reach = float(np.sqrt((xyz_v ** 2).sum(1)).max())
    if reach > MAX_RANGE_M:
        raise CurbnetInputError(path, f"a return lies {reach:.3g} m from the sensor (limit {MAX_RANGE_M:.0f} m)")
    xyz = np.where(valid[..., None], data[..., :3], 0).astype(np.float32)
    intensity = np.where(valid & np.isfinite(data[..., 3]), data[..., 3], 0).astype(np.float32)
    return xyz, intensity, valid


def write_labels(path: str | Path, labels: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        Image.fromarray(labels.astype(np.uint8), mode="L").save(tmp, format="PNG")


def check_png_chunks(path: Path, raw: bytes) -> None:
    """Every PNG chunk's CRC-32 (Pillow checks none over the image data), and the IEND at the end."""
    import struct
    import zlib
    if raw[:8] != b"\x89PNG\r\n\x1a\n":
        raise CurbnetInputError(path, "corrupt PNG (not a PNG signature)")
    pos = 8
    while True:
        if pos + 12 > len(raw):
            raise CurbnetInputError(path, "corrupt PNG (truncated chunk)")
        length, kind = struct.unpack(">I4s", raw[pos:pos + 8])
        end = pos + 8 + length
        if end + 4 > len(raw):
            raise CurbnetInputError(path, "corrupt PNG (truncated chunk)")
        if zlib.crc32(raw[pos + 4:end]) != struct.unpack(">I", raw[end:end + 4])[0]:
            raise CurbnetInputError(path, f"corrupt PNG (CRC mismatch in chunk {kind!r})")
        pos = end + 4
        if kind == b"IEND":
            if pos != len(raw):
                raise CurbnetInputError(path, f"corrupt PNG ({len(raw) - pos} bytes after IEND)")
            return


def read_labels(path: str | Path, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) uint8 curbnet ids from a PNG; a clear error for a bad file (chunk CRCs checked), size or id."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    raw = path.read_bytes()
    check_png_chunks(path, raw)
    try:
        import io
        with Image.open(io.BytesIO(raw), formats=["PNG"]) as im:
            if im.mode not in ("L", "P"):
                raise CurbnetInputError(path, f"label PNG must be 8-bit grey, got mode {im.mode}")
            if (im.height, im.width) != tuple(shape):
                raise CurbnetInputError(path, f"label image is {im.width}x{im.height}, scan is {shape[1]}x{shape[0]}")
            im.load()
            labels = np.asarray(im, dtype=np.uint8)
    except CurbnetInputError:
        raise
    except Exception as exc:
        raise CurbnetInputError(path, f"corrupt PNG ({type(exc).__name__})") from None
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


RIGID_TOL = 1e-6   # |R^T R - I| and |det R - 1| allowed in a pose's rotation part


def read_poses(path: Path) -> dict[str, tuple[float, np.ndarray]]:
    """poses.json -> {name: (timestamp s, (4, 4) sensor -> world)}; every entry checked.

    An entry is {"name": str, "timestamp": finite number, "pose": 4x4 finite numbers, a rigid
    transform (orthonormal rotation, det +1, last row 0 0 0 1)}; names are unique.
    """
    body = read_json(path, "poses file")
    if not isinstance(body, list):
        raise CurbnetInputError(path, f"poses file must be a list of {{name, timestamp, pose}}, got {type(body).__name__}")
    poses: dict[str, tuple[float, np.ndarray]] = {}
    for k, entry in enumerate(body):
        if not isinstance(entry, dict) or not {"name", "timestamp", "pose"} <= set(entry):
            raise CurbnetInputError(path, f"entry {k} must be an object with name, timestamp and pose")
        name, ts, pose = entry["name"], entry["timestamp"], entry["pose"]
        if not isinstance(name, str) or not name:
            raise CurbnetInputError(path, f"entry {k}: name must be a frame name (string), got {str(name)[:40]!r}")
        if name in poses:
            raise CurbnetInputError(path, f"entry {k}: frame {name} given twice")
        ts = finite_number(ts, path, f"frame {name}: timestamp")
        if not (isinstance(pose, list) and len(pose) == 4 and all(isinstance(r, list) and len(r) == 4 for r in pose)):
            raise CurbnetInputError(path, f"frame {name}: pose must be a 4x4 list of numbers")
        T = np.array([[finite_number(v, path, f"frame {name}: pose entry") for v in r] for r in pose], dtype=np.float64)
        R = T[:3, :3]
        if (np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL or abs(np.linalg.det(R) - 1) > RIGID_TOL
                or np.abs(T[3] - (0, 0, 0, 1)).max() > RIGID_TOL):
            raise CurbnetInputError(path, f"frame {name}: pose is not a rigid transform (rotation, translation, last row 0 0 0 1)")
        poses[name] = (ts, T)
    return poses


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
            self.poses = read_poses(pose_file)
            missing = [n for n in self.names if n not in self.poses]
            if missing:
                raise CurbnetInputError(pose_file, f"no pose for frame {missing[0]} ({len(missing)} frames lack one)")
            times = np.array([self.poses[n][0] for n in self.names])
            bad = np.flatnonzero(np.diff(times) <= 0)
            if bad.size:
                a, b = self.names[bad[0]], self.names[bad[0] + 1]
                raise CurbnetInputError(pose_file, f"timestamps must increase: frame {b} ({times[bad[0] + 1]:.6f} s) "
                                                   f"is not after frame {a} ({times[bad[0]]:.6f} s)")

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
