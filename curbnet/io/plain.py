"""Plain point clouds: unorganized .pcd or .ply files (read by open3d), one scan per file.

Fields: positions x y z (metres, sensor frame: x forward, y left, z up); optional `intensity`
(the sensor's unit, scaled by the profile's intensity_max to canonical 0..1); optional ring index
(`ring`, `laser_id`, `ring_id`, `channel` or `line`); optional `label` (curbnet class ids 0..13).

Organizing (curbnet.io.points): with a ring field, rings are rows (highest mean elevation first);
without, each point takes the row of the nearest elevation in the sensor profile. Columns follow
the azimuth, by order within the row. The profile is the one given (a name or a YAML file), else
DIR/sensor.yaml beside the files (a profile YAML), else, when the clouds carry rings, one found
from the first cloud (curbnet.sensors.estimate). A cloud with neither ring nor profile is refused:
its rows cannot be told apart.

A folder of clouds has no times or poses: scans are taken one frame period (0.1 s) apart, which
the sequence says once in the log, and poses are identity (registration tracks the motion).
"""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterator

import numpy as np

from ..errors import CurbnetInputError
from ..scan import Scan
from ..sensors import SensorProfile, estimate_profile, load_profile
from .points import organize_points, rows_from_rings, sweep_columns

log = logging.getLogger(__name__)

SUFFIXES = (".pcd", ".ply")
RING_FIELDS = ("ring", "laser_id", "ring_id", "channel", "line")
SENSOR_FILE = "sensor.yaml"


def read_cloud(path: str | Path) -> dict[str, np.ndarray]:
    """The fields of an unorganized cloud: xyz (N, 3) float32, and where present intensity (N,),
    ring (N,) int64, label (N,) uint8."""
    path = Path(path)
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    if path.suffix.lower() not in SUFFIXES:
        raise CurbnetInputError(path, f"not a point cloud file (want {' or '.join(SUFFIXES)})")
    try:
        import open3d as o3d
    except ImportError:
        raise CurbnetInputError(path, "reading .pcd/.ply clouds needs open3d (pip install open3d-cpu)") from None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    try:
        pc = o3d.t.io.read_point_cloud(str(path))
    except Exception as exc:  # open3d raises RuntimeError on garbled files
        raise CurbnetInputError(path, f"unreadable point cloud ({type(exc).__name__})") from None
    attrs = {k: pc.point[k].numpy() for k in pc.point}
    if "positions" not in attrs or attrs["positions"].shape[0] == 0:
        raise CurbnetInputError(path, "empty scan: no points (or not a readable .pcd/.ply)")
    out = {"xyz": attrs["positions"].astype(np.float32).reshape(-1, 3)}
    n = out["xyz"].shape[0]
    if "intensity" in attrs:
        out["intensity"] = attrs["intensity"].astype(np.float32).reshape(n)
    ring_key = next((k for k in RING_FIELDS if k in attrs), None)
    if ring_key is not None:
        ring = attrs[ring_key].reshape(n)
        if not np.isfinite(ring).all() or np.any(ring < 0):
            raise CurbnetInputError(path, f"field {ring_key} must hold non-negative ring numbers")
        out["ring"] = ring.astype(np.int64)
    if "label" in attrs:
        lab = attrs["label"].reshape(n)
        if np.any(lab < 0) or np.any(lab > 13):
            raise CurbnetInputError(path, "field label must hold curbnet class ids 0..13")
        out["label"] = lab.astype(np.uint8)
    return out


def organize_cloud(cloud: dict[str, np.ndarray], profile: SensorProfile, name: str = "", source: str = "",
                   timestamp: float = 0.0) -> tuple[Scan, float]:
    """A cloud (`read_cloud`) -> (organized Scan, share of points alone in their cell)."""
    xyz = cloud["xyz"].astype(np.float32)
    ok = np.isfinite(xyz).all(1)
    if not ok.any():
        raise CurbnetInputError(source or name, "empty scan: no finite point")
    safe = np.where(ok[:, None], xyz, 0).astype(np.float32)
    elev = np.degrees(np.arctan2(safe[:, 2], np.hypot(safe[:, 0], safe[:, 1])))        # (N,) deg
    if "ring" in cloud:
        _, ring = np.unique(cloud["ring"], return_inverse=True)                         # 0..R-1
        if ring.max() >= profile.beams:
            raise CurbnetInputError(source or name, f"{ring.max() + 1} rings, the profile {profile.name!r} "
                                                    f"has {profile.beams} beams")
        row = rows_from_rings(ring, elev, ok, profile.beams)
    else:
        row = profile.nearest_row(elev)
    col = sweep_columns(np.degrees(np.arctan2(safe[:, 1], safe[:, 0])), row, ok, profile.columns, scan_order=False)
    raw = cloud.get("intensity", np.zeros(xyz.shape[0], np.float32))
    inten = profile.to_canonical(np.where(ok & np.isfinite(raw), raw, 0))
    org = organize_points(safe, inten, row, col, ok, profile.shape)
    labels = None
    if "label" in cloud:
        labels = np.where(org.valid, cloud["label"][org.winner], 0).astype(np.uint8)
    scan = Scan(org.xyz, org.intensity, org.valid, labels, org.sensor_to_world, float(timestamp),
                org.point_cell, org.point_has_cell, name=name, source=source, sensor=profile.name)
    return scan, org.unique_share


def resolve_profile(profile, folder: Path, first: dict[str, np.ndarray], source: Path) -> SensorProfile:
    """The profile given, else folder/sensor.yaml, else one estimated from a cloud with rings."""
    if profile is not None:
        return load_profile(profile)
    if (folder / SENSOR_FILE).is_file():
        return load_profile(folder / SENSOR_FILE)
    if "ring" in first:
        prof = estimate_profile(first["xyz"], first["ring"], first.get("intensity"), name=f"estimated:{folder.name}")
        log.warning("%s: no sensor profile given: %d beams x %d columns, mount %.2f m, intensity 0..%g found from %s",
                    folder, prof.beams, prof.columns, prof.mount_height_m, prof.intensity_max, source.name)
        return prof
    raise CurbnetInputError(source, "no ring field and no sensor profile: give one (--sensor pandar64|hdl64|FILE.yaml, "
                                    f"or {SENSOR_FILE} beside the clouds)")


class PlainSequence:
    """The .pcd / .ply clouds of a folder (or one file), in name order, as organized scans."""

    def __init__(self, root: str | Path, profile: SensorProfile | str | None = None):
        root = Path(root)
        if root.is_file():
            self.root, self.paths = root.parent, [root]
        elif root.is_dir():
            self.root = root
            self.paths = sorted(p for p in root.iterdir() if p.suffix.lower() in SUFFIXES)
        else:
            raise CurbnetInputError(root, "not found")
        if not self.paths:
            raise CurbnetInputError(root, "no .pcd or .ply clouds")
        self._first = read_cloud(self.paths[0])
        self.profile = resolve_profile(profile, self.root, self._first, self.paths[0])
        self.times = np.arange(len(self.paths)) * self.profile.frame_period_s
        if len(self.paths) > 1:
            log.warning("%s: point clouds carry no times or poses: scans taken %g s apart, identity poses",
                        self.root, self.profile.frame_period_s)
        self.last_unique_share = float("nan")

    @property
    def names(self) -> list[str]:
        return [p.stem for p in self.paths]

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self) -> Iterator[Scan]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Scan:
        path = self.paths[i]
        cloud = self._first if i == 0 and self._first is not None else read_cloud(path)
        scan, self.last_unique_share = organize_cloud(cloud, self.profile, path.stem, str(path), float(self.times[i]))
        return scan


def pcd_is_organized(path: Path) -> bool:
    """True for a PCD whose header says HEIGHT > 1 (curbnet's organized layout), False otherwise."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2048).decode("ascii", "replace")
    except OSError:
        return False
    for line in head.splitlines():
        if line.startswith("HEIGHT"):
            parts = line.split()
            return len(parts) > 1 and parts[1].isdigit() and int(parts[1]) > 1
        if line.startswith("DATA"):
            break
    return False
