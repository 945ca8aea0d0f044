"""SemanticKITTI / KITTI scans and sequences (Velodyne HDL-64E).

Layouts (either):

    DIR/velodyne/NNNNNN.bin   DIR/labels/NNNNNN.label   DIR/times.txt  DIR/calib.txt  DIR/poses.txt
    DIR/NNNNNN.bin            DIR/NNNNNN.label          (a loose folder; the text files if present)

- .bin: float32 x y z remission per point, sensor frame (x forward, y left, z up), in scan order:
  ring after ring, each sweeping once around from forward. Remission is 0..1, curbnet's canonical
  reflectivity as it is.
- .label: uint32 per point, the SemanticKITTI class in the low 16 bits (instance in the high 16);
  mapped to curbnet's 13 classes (curbnet.classes). Optional.
- times.txt: one time in seconds per frame (line k: frame k). Without it frames are taken 0.1 s
  apart (10 Hz), and the sequence says so once in the log.
- calib.txt: `KEY: numbers` lines; `Tr:` holds the 3x4 velodyne -> camera-0 transform.
- poses.txt: per frame a 3x4 camera-0 pose (camera -> world of the first camera, row-major).
  The lidar's pose is T_world_velo = Tr^-1 P Tr: the world is then the first scan's lidar frame,
  z up. poses.txt without calib.txt is refused (camera poses cannot be turned into lidar poses).

Frames are matched to lines by their number (000042.bin -> line 42) when every name is a number,
else by position. Scans are organized by ring (scan order) and by order within the ring
(curbnet.io.points) into the HDL-64E profile's 64 x 2240 cells.
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from ..classes import NAMES, SEMANTICKITTI_LUT, SEMANTICKITTI_TO_CURBNET, UNLABELLED
from ..errors import CurbnetInputError
from ..scan import Scan
from ..sensors import SensorProfile, load_profile
from .atomic import atomic_path
from .points import organize_points, recover_rings, rows_from_rings, sweep_columns

log = logging.getLogger(__name__)

HDL64_ROWS = 64
POINT_BYTES = 16  # float32 x y z remission
MAX_RANGE_M = 1000.0   # m; farther is no lidar return (an HDL-64E reaches 120 m)
SEMANTICKITTI_IDS = np.array(sorted(SEMANTICKITTI_TO_CURBNET), dtype=np.uint32)  # the classes a .label may hold
# curbnet id -> the SemanticKITTI id written for it (reads back to the same curbnet id)
CURBNET_TO_SEMANTICKITTI = np.array([0, 0, 70, 72, 40, 60, 48, 10, 18, 20, 30, 51, 81, 50], dtype=np.uint32)
assert all(SEMANTICKITTI_LUT[CURBNET_TO_SEMANTICKITTI[i]] == i for i in NAMES)
# KITTI odometry's velodyne -> camera-0 transform (sequence 00), for sequences curbnet writes
KITTI_TR = np.array([[4.276802385584e-04, -9.999672484946e-01, -8.084491683471e-03, -1.198459927713e-02],
                     [-7.210626507497e-03, 8.081198471645e-03, -9.999413164504e-01, -5.403984729748e-02],
                     [9.999738645903e-01, 4.859485810390e-04, -7.206933692422e-03, -2.921968648686e-01],
                     [0.0, 0.0, 0.0, 1.0]])


def read_bin(path: str | Path) -> np.ndarray:
    """(N, 4) float32 x y z remission of a .bin; one-line errors for a missing, empty or cut file."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    size = path.stat().st_size
    if size == 0:
        raise CurbnetInputError(path, "empty scan: no points")
    if size % POINT_BYTES:
        raise CurbnetInputError(path, f"truncated: {size} bytes is not a multiple of {POINT_BYTES} "
                                      "(float32 x y z remission per point)")
    return np.fromfile(path, dtype=np.float32).reshape(-1, 4)


def read_label(path: str | Path, n_points: int) -> np.ndarray:
    """(N,) uint8 curbnet ids of a SemanticKITTI .label with one entry per point."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    size = path.stat().st_size
    if size % 4:
        raise CurbnetInputError(path, f"truncated: {size} bytes is not a multiple of 4 (uint32 per point)")
    lab = np.fromfile(path, dtype=np.uint32)
    if lab.size != n_points:
        raise CurbnetInputError(path, f"{lab.size} labels for {n_points} points")
    sem = lab & 0xFFFF
    unknown = ~np.isin(sem, SEMANTICKITTI_IDS)
    if unknown.any():  # a garbled file, not a class (issue 14: never a silent wrong answer)
        raise CurbnetInputError(path, f"label id {int(sem[unknown][0])} is no SemanticKITTI class "
                                      f"({int(unknown.sum())} such points)")
    known = sem < SEMANTICKITTI_LUT.size
    return np.where(known, SEMANTICKITTI_LUT[np.where(known, sem, 0)], UNLABELLED).astype(np.uint8)


def _numbers(path: Path, line_no: int, text: str, count: int | None) -> np.ndarray:
    try:
        vals = np.array([float(t) for t in text.split()], dtype=np.float64)
    except ValueError:
        raise CurbnetInputError(path, f"line {line_no}: not numbers: {text.strip()[:40]!r}") from None
    if count is not None and vals.size != count:
        raise CurbnetInputError(path, f"line {line_no}: {vals.size} numbers, expected {count}")
    if not np.isfinite(vals).all():
        raise CurbnetInputError(path, f"line {line_no}: non-finite number")
    return vals


def _lines(path: Path) -> list[tuple[int, str]]:
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise CurbnetInputError(path, "not a text file") from None
    return [(k + 1, s) for k, s in enumerate(text.splitlines()) if s.strip()]


def read_times(path: str | Path) -> np.ndarray:
    """(F,) float64 seconds, one per line."""
    path = Path(path)
    rows = _lines(path)
    if not rows:
        raise CurbnetInputError(path, "empty: no times")
    times = np.array([_numbers(path, k, s, 1)[0] for k, s in rows])
    bad = np.flatnonzero(np.diff(times) <= 0)
    if bad.size:
        raise CurbnetInputError(path, f"line {rows[bad[0] + 1][0]}: times must increase ({times[bad[0] + 1]:.6g} s "
                                      f"after {times[bad[0]]:.6g} s)")
    return times


def read_calib(path: str | Path) -> np.ndarray:
    """(4, 4) float64 Tr, velodyne -> camera-0, from a KITTI calib.txt."""
    path = Path(path)
    entries = {}
    for k, s in _lines(path):
        key, sep, rest = s.partition(":")
        if not sep or not key.strip() or " " in key.strip():
            raise CurbnetInputError(path, f"line {k}: expected 'KEY: numbers', got {s.strip()[:40]!r}")
        entries[key.strip()] = (k, rest)
    if "Tr" not in entries:
        raise CurbnetInputError(path, f"no 'Tr:' line (velodyne -> camera); has {sorted(entries)}")
    k, rest = entries["Tr"]
    T = np.eye(4)
    T[:3, :4] = _numbers(path, k, rest, 12).reshape(3, 4)
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-2) or np.linalg.det(R) < 0:
        raise CurbnetInputError(path, f"line {k}: Tr's rotation is not a rotation")
    return T


def read_poses(path: str | Path) -> np.ndarray:
    """(F, 4, 4) float64 poses from 3x4 row-major lines."""
    path = Path(path)
    rows = _lines(path)
    if not rows:
        raise CurbnetInputError(path, "empty: no poses")
    out = np.tile(np.eye(4), (len(rows), 1, 1))
    for i, (k, s) in enumerate(rows):
        out[i, :3, :4] = _numbers(path, k, s, 12).reshape(3, 4)
        R = out[i, :3, :3]
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-3 or np.linalg.det(R) < 0:
            raise CurbnetInputError(path, f"line {k}: the pose's rotation is not a rotation")
    return out


def check_points(source: str, pts: np.ndarray, profile: SensorProfile) -> None:
    """A .bin holds returns only: every value finite, none at the origin or beyond MAX_RANGE_M,
    remission within the sensor's 0..intensity_max (issue 14)."""
    if not np.isfinite(pts).all():
        raise CurbnetInputError(source, f"{int((~np.isfinite(pts).all(1)).sum())} points hold NaN or infinite values")
    r = np.sqrt((pts[:, :3].astype(np.float64) ** 2).sum(1))              # (N,) m
    if (r == 0).any():
        raise CurbnetInputError(source, f"{int((r == 0).sum())} points lie exactly at the origin: not lidar returns")
    if r.max() > MAX_RANGE_M:
        raise CurbnetInputError(source, f"a point lies {r.max():.3g} m from the sensor (limit {MAX_RANGE_M:.0f} m)")
    if pts[:, 3].min() < 0 or pts[:, 3].max() > profile.intensity_max:
        raise CurbnetInputError(source, f"remission outside the sensor's 0..{profile.intensity_max:g} "
                                        f"({pts[:, 3].min():.3g}..{pts[:, 3].max():.3g})")


def lidar_poses(camera_poses: np.ndarray, tr: np.ndarray) -> np.ndarray:
    """(F, 4, 4) lidar -> world: T_world_velo = Tr^-1 P Tr (world: the first scan's lidar frame)."""
    return np.linalg.inv(tr) @ camera_poses @ tr


def organize_kitti(pts: np.ndarray, labels_pt: np.ndarray | None, profile: SensorProfile,
                   pose: np.ndarray | None = None, timestamp: float = 0.0, name: str = "", source: str = ""):
    """One KITTI-ordered point list -> (Scan, unique share): rings from scan order, columns by order within the ring.

    pts : (N, 4) float32 x y z remission, scan order; labels_pt : (N,) uint8 curbnet ids or None.
    """
    check_points(source or name, pts, profile)
    xyz = pts[:, :3]
    finite = np.isfinite(pts).all(1)                                       # (N,) bool
    if not finite.any():
        raise CurbnetInputError(source or name, "empty scan: no finite point")
    safe = np.where(finite[:, None], xyz, 0)
    ring = recover_rings(safe)                                             # (N,) scan-order ring
    elev = np.degrees(np.arctan2(safe[:, 2], np.hypot(safe[:, 0], safe[:, 1])))   # (N,) deg
    row = rows_from_rings(ring, elev, finite, profile.beams)               # (N,) highest first
    col = sweep_columns(np.degrees(np.arctan2(safe[:, 1], safe[:, 0])), row, finite, profile.columns)
    inten = profile.to_canonical(np.where(finite, pts[:, 3], 0))
    org = organize_points(safe, inten, row, col, finite, profile.shape, pose)
    labels = None
    if labels_pt is not None:
        labels = np.where(org.valid, labels_pt[org.winner], 0).astype(np.uint8)
    scan = Scan(org.xyz, org.intensity, org.valid, labels, org.sensor_to_world, float(timestamp),
                org.point_cell, org.point_has_cell, name=name, source=source, sensor=profile.name)
    return scan, org.unique_share


def read_kitti(bin_path: str | Path, label_path: str | Path | None = None,
               profile: SensorProfile | str | None = None, pose: np.ndarray | None = None,
               timestamp: float = 0.0) -> Scan:
    """Read a KITTI .bin (+ optional SemanticKITTI .label) into an organized Scan (HDL-64E profile by default)."""
    profile = load_profile(profile, default="hdl64")
    bin_path = Path(bin_path)
    pts = read_bin(bin_path)
    labels = read_label(label_path, pts.shape[0]) if label_path is not None else None
    return organize_kitti(pts, labels, profile, pose, timestamp, bin_path.stem, str(bin_path))[0]


def is_kitti_folder(path: Path) -> bool:
    """A SemanticKITTI sequence folder (velodyne/*.bin) or a loose folder of .bin files."""
    return ((path / "velodyne").is_dir() and any((path / "velodyne").glob("*.bin"))) or any(path.glob("*.bin"))


class KittiSequence:
    """The scans of a SemanticKITTI sequence folder or a loose folder of .bin files, in name order.

    Indexable and iterable, like the other sequences; `profile` is the sensor (HDL-64E by default).
    """

    def __init__(self, root: str | Path, profile: SensorProfile | str | None = None):
        self.root = Path(root)
        if not self.root.is_dir():
            raise CurbnetInputError(self.root, "folder not found")
        self.profile = load_profile(profile, default="hdl64")
        velodyne = self.root / "velodyne"
        self.loose = not velodyne.is_dir()
        scan_dir = self.root if self.loose else velodyne
        self.bin_paths = sorted(scan_dir.glob("*.bin"))
        if not self.bin_paths:
            raise CurbnetInputError(scan_dir, "no .bin scans")
        label_dir = self.root if self.loose else self.root / "labels"
        self.label_paths = [label_dir / f"{p.stem}.label" for p in self.bin_paths]
        stems = [p.stem for p in self.bin_paths]
        self.index = [int(s) for s in stems] if all(s.isdigit() for s in stems) else list(range(len(stems)))
        need = max(self.index) + 1
        assumed = []

        times_file = self.root / "times.txt"
        if times_file.exists():
            times = read_times(times_file)
            if times.size < need:
                raise CurbnetInputError(times_file, f"{times.size} times for scans up to number {need - 1} "
                                                    f"({len(stems)} scans)")
            self.times = times[self.index]
        else:
            self.times = np.asarray(self.index, dtype=np.float64) * self.profile.frame_period_s
            assumed.append(f"no times.txt: scans taken {self.profile.frame_period_s:g} s apart "
                           f"({1 / self.profile.frame_period_s:g} Hz)")

        calib_file, poses_file = self.root / "calib.txt", self.root / "poses.txt"
        self.tr = read_calib(calib_file) if calib_file.exists() else None   # (4, 4) velodyne -> camera
        if poses_file.exists():
            if self.tr is None:
                raise CurbnetInputError(poses_file, "camera poses need calib.txt (Tr: velodyne -> camera) "
                                                    "to become lidar poses; none beside it")
            cam = read_poses(poses_file)
            if cam.shape[0] < need:
                raise CurbnetInputError(poses_file, f"{cam.shape[0]} poses for scans up to number {need - 1}")
            self.poses = lidar_poses(cam[self.index], self.tr)               # (F, 4, 4) lidar -> world
        else:
            self.poses = np.tile(np.eye(4), (len(stems), 1, 1))
            assumed.append("no poses.txt: identity poses (registration still tracks the motion)")
        if assumed:
            log.warning("%s: %s", self.root, "; ".join(assumed))
        self.last_unique_share = float("nan")

    @property
    def names(self) -> list[str]:
        return [p.stem for p in self.bin_paths]

    def __len__(self) -> int:
        return len(self.bin_paths)

    def __iter__(self) -> Iterator[Scan]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Scan:
        path = self.bin_paths[i]
        pts = read_bin(path)
        lab_path = self.label_paths[i]
        labels = read_label(lab_path, pts.shape[0]) if lab_path.exists() else None
        scan, share = organize_kitti(pts, labels, self.profile, self.poses[i], float(self.times[i]),
                                     path.stem, str(path))
        self.last_unique_share = share
        return scan


def write_kitti_frame(root: str | Path, name: str, points: np.ndarray, labels: np.ndarray | None = None) -> None:
    """Write velodyne/NAME.bin (and labels/NAME.label) under root, atomically.

    points : (N, 4) float32 x y z remission in scan order; labels : (N,) uint8 curbnet ids
    (written as the SemanticKITTI ids of CURBNET_TO_SEMANTICKITTI).
    """
    root = Path(root)
    with atomic_path(root / "velodyne" / f"{name}.bin") as tmp:
        np.ascontiguousarray(points, dtype=np.float32).tofile(tmp)
    if labels is not None:
        with atomic_path(root / "labels" / f"{name}.label") as tmp:
            CURBNET_TO_SEMANTICKITTI[np.asarray(labels, np.int64)].astype(np.uint32).tofile(tmp)


def write_kitti_meta(root: str | Path, times: Iterable[float], lidar_to_world: np.ndarray,
                     tr: np.ndarray = KITTI_TR) -> None:
    """Write times.txt, calib.txt (Tr) and poses.txt (camera-0 poses, the first one identity).

    lidar_to_world : (F, 4, 4); the poses written read back (`lidar_poses`) as the lidar poses
    relative to the first scan's.
    """
    root = Path(root)
    L = np.asarray(lidar_to_world, dtype=np.float64)
    rel = np.linalg.inv(L[0]) @ L                                          # (F, 4, 4) in the first lidar frame
    cam = tr @ rel @ np.linalg.inv(tr)                                     # (F, 4, 4) camera-0 poses
    with atomic_path(root / "times.txt") as tmp:
        tmp.write_text("".join(f"{t:.6e}\n" for t in times))
    with atomic_path(root / "calib.txt") as tmp:
        tmp.write_text("Tr: " + " ".join(f"{v:.12e}" for v in tr[:3].ravel()) + "\n")
    with atomic_path(root / "poses.txt") as tmp:
        tmp.write_text("".join(" ".join(f"{v:.12e}" for v in P[:3].ravel()) + "\n" for P in cam))
