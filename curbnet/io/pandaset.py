"""PandaSet devkit sequence folders: lidar/NN.pkl.gz, lidar/poses.json, lidar/timestamps.json,
annotations/semseg/NN.pkl.gz.

The frames are gzipped pickles. They are read through `safe_pickle`, which loads only the globals a
pandas DataFrame of numpy arrays needs and refuses anything else (a pickle naming `os.system` is an
error, never a call), after checking the gzip CRC. Every input is then validated here, in one place:
poses and timestamps (`read_poses`, `read_timestamps`), the frame's columns, dtypes, firing times,
ranges and intensities (`check_lidar_frame`), the semseg class ids (`check_semseg`). A file that
fails is one `CurbnetInputError` naming it.

Only the Pandar64 rows (d == 0) are kept, in file order; a full download's PandarGT rows (d == 1)
are dropped. Labels (PandaSet ids 1..42) are mapped to curbnet's 13 (curbnet.classes).
Intensity 0..255 becomes canonical reflectivity i / 255 (curbnet.sensors.profile).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Iterator

import numpy as np

from ..classes import PANDASET_LUT
from ..errors import CurbnetInputError
from ..organize import PoseTrack, organize_sweep
from ..scan import Scan
from ..sensors import load_profile
from .safe_pickle import load_gzip_pickle
from .validate import finite_number, read_json

LIDAR_COLUMNS = ("x", "y", "z", "i", "t", "d")
PROFILE = load_profile("pandar64")
# dtype kinds each column may have: floats for coordinates and times, integers for the sensor id
LIDAR_KINDS = {"x": "f", "y": "f", "z": "f", "i": "fiu", "t": "f", "d": "iu"}
PANDASET_IDS = (1, 42)       # semseg class ids (annotations/semseg/classes.json)
MIN_POINTS = 100             # finite Pandar64 returns a frame needs (a sweep has ~106k; the head-azimuth fit needs many)
SWEEP_S = (1e-3, 0.5)        # s, span of one sweep's firing times (Pandar64 at 10 Hz: 0.103 s in 002)
NEAR_FRAME_S = 1.0           # s, firing times lie this close to the frame's timestamp (002: -0.10..+0.002 s)
MAX_RANGE_M = 1000.0         # m from the sensor; farther is no Pandar64 return (its reach is 200 m)
INTENSITY = (0.0, 255.0)     # Pandar64 intensity range
QUAT_NORM_TOL = 1e-2         # |‖q‖ - 1| allowed in a heading quaternion (002: 1e-15)


def read_timestamps(path: Path) -> np.ndarray:
    """(F,) float64 seconds from timestamps.json: a non-empty list of finite, strictly increasing numbers."""
    times = read_json(path)
    if not isinstance(times, list) or not times:
        raise CurbnetInputError(path, "timestamps must be a non-empty list of seconds")
    t = np.array([finite_number(v, path, f"timestamp {k}") for k, v in enumerate(times)], dtype=np.float64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0])
        raise CurbnetInputError(path, f"timestamps must increase: frame {k + 1} ({float(t[k + 1])!r}) is not after frame {k} ({float(t[k])!r})")
    return t


def pose_matrix(entry: dict) -> np.ndarray:
    """(4, 4) pose frame -> world from a poses.json entry {position: {x,y,z}, heading: {w,x,y,z}}."""
    from scipy.spatial.transform import Rotation
    q, p = entry["heading"], entry["position"]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()
    T[:3, 3] = [p["x"], p["y"], p["z"]]
    return T


def read_poses(path: Path) -> np.ndarray:
    """(F, 4, 4) pose frame -> world from poses.json; every number finite, every heading a unit quaternion."""
    poses = read_json(path)
    if not isinstance(poses, list) or not poses:
        raise CurbnetInputError(path, "poses must be a non-empty list of {position, heading}")
    mats = []
    for k, entry in enumerate(poses):
        if not isinstance(entry, dict):
            raise CurbnetInputError(path, f"pose {k} must be an object {{position, heading}}, got {type(entry).__name__}")
        for key, axes in (("position", "xyz"), ("heading", "wxyz")):
            part = entry.get(key)
            if not isinstance(part, dict) or any(a not in part for a in axes):
                raise CurbnetInputError(path, f"pose {k}: {key} must be an object with keys {', '.join(axes)}")
            for a in axes:
                finite_number(part[a], path, f"pose {k} {key}.{a}")
        norm = math.sqrt(sum(float(entry["heading"][a]) ** 2 for a in "wxyz"))
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise CurbnetInputError(path, f"pose {k}: heading quaternion has norm {norm:.4g}, not 1")
        mats.append(pose_matrix(entry))
    return np.stack(mats)


def read_pickle_frame(path: Path, columns: tuple[str, ...]):
    """A gzipped pandas DataFrame (restricted unpickler, CRC checked) with `columns`, each once."""
    import pandas as pd
    df = load_gzip_pickle(path)
    if type(df) is not pd.DataFrame:
        raise CurbnetInputError(path, f"expected a pandas DataFrame, got {type(df).__name__}")
    if df.columns.nlevels != 1:
        raise CurbnetInputError(path, "DataFrame columns must be one level of names")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise CurbnetInputError(path, f"missing columns {missing}, has {[str(c) for c in df.columns][:12]}")
    twice = sorted({str(c) for c in df.columns[df.columns.duplicated()] if c in columns})
    if twice:
        raise CurbnetInputError(path, f"duplicated columns {twice}")
    if len(df) == 0:
        raise CurbnetInputError(path, "empty scan: the DataFrame has no rows")
    return df


def _column(path: Path, df, name: str, kinds: str) -> np.ndarray:
    """(R,) the column's values; its dtype must be of one of the numpy `kinds` (f float, i/u integer)."""
    values = df[name].to_numpy()
    if values.dtype.kind not in kinds:
        want = " or ".join({"f": "float", "i": "integer", "u": "unsigned"}[k] for k in kinds)
        raise CurbnetInputError(path, f"column {name!r} has dtype {values.dtype}, expected {want}")
    return values


def check_lidar_frame(path: Path, df, track: PoseTrack, frame_time: float) -> np.ndarray:
    """Validate one lidar frame's DataFrame; returns (R,) bool, its Pandar64 rows.

    Columns x y z i t float (i may be integer), d integer 0 or 1; on the Pandar64 rows at least
    MIN_POINTS finite points, every firing time finite, within NEAR_FRAME_S of the frame's
    timestamp and spanning SWEEP_S; finite points within MAX_RANGE_M of the sensor, with
    intensities in INTENSITY.
    """
    cols = {c: _column(path, df, c, LIDAR_KINDS[c]) for c in LIDAR_COLUMNS}
    d = cols["d"]
    if not np.isin(d, (0, 1)).all():
        raise CurbnetInputError(path, f"sensor id d must be 0 (Pandar64) or 1 (PandarGT), found {int(d[~np.isin(d, (0, 1))][0])}")
    rows = d == 0                                                            # (R,) bool, file rows
    if not rows.any():
        raise CurbnetInputError(path, "empty scan: no Pandar64 (d == 0) rows")
    xyz = np.stack([cols[c][rows] for c in "xyz"], axis=1).astype(np.float64)  # (N, 3) m, world
    finite = np.isfinite(xyz).all(1)                                            # (N,) bool
    broken = ~finite & ~np.isnan(xyz).all(1)  # a point without a return is x y z all NaN, nothing else
    if broken.any():
        raise CurbnetInputError(path, f"{int(broken.sum())} points have infinite or partly-NaN x y z")
    if not finite.any():
        raise CurbnetInputError(path, "empty scan: no finite point")
    if finite.sum() < MIN_POINTS:
        raise CurbnetInputError(path, f"{int(finite.sum())} finite Pandar64 points; a sweep needs at least {MIN_POINTS}")
    t = cols["t"][rows].astype(np.float64)                                      # (N,) s, firing time
    if not np.isfinite(t).all():
        raise CurbnetInputError(path, f"{int((~np.isfinite(t)).sum())} firing times t are NaN or infinite")
    off = np.abs(t - frame_time)
    if off.max() > NEAR_FRAME_S:
        raise CurbnetInputError(path, f"firing time t = {float(t[np.argmax(off)])!r} s lies {off.max():.3g} s from the "
                                      f"frame's timestamp {frame_time!r} s (at most {NEAR_FRAME_S} s)")
    span = float(t.max() - t.min())
    if not SWEEP_S[0] <= span <= SWEEP_S[1]:
        raise CurbnetInputError(path, f"firing times t span {span:.3g} s; one sweep spans {SWEEP_S[0]}..{SWEEP_S[1]} s")
    _, p0 = track.sensor_to_world(np.array([frame_time]))
    reach = np.sqrt(((xyz[finite] - p0[0]) ** 2).sum(1)).max()
    if reach > MAX_RANGE_M:
        raise CurbnetInputError(path, f"a point lies {reach:.3g} m from the sensor; a Pandar64 reaches 200 m (limit {MAX_RANGE_M:.0f} m)")
    inten = cols["i"][rows][finite].astype(np.float64)
    if not (np.isfinite(inten).all() and inten.min() >= INTENSITY[0] and inten.max() <= INTENSITY[1]):
        raise CurbnetInputError(path, f"intensity i must be finite within {INTENSITY[0]:.0f}..{INTENSITY[1]:.0f}, "
                                      f"found {float(inten[~(np.isfinite(inten) & (inten >= 0) & (inten <= 255))][0])!r}")
    return rows


def check_semseg(path: Path, sem, lidar_rows: int, used: np.ndarray) -> np.ndarray:
    """(N,) int64 PandaSet class ids of the used rows; integer dtype, one row per lidar row, ids 1..42."""
    if len(sem) != lidar_rows:
        raise CurbnetInputError(path, f"{len(sem)} label rows for {lidar_rows} lidar rows")
    ids = _column(path, sem, "class", "iu")[used]
    lo, hi = PANDASET_IDS
    bad = (ids < lo) | (ids > hi)
    if bad.any():
        raise CurbnetInputError(path, f"class id {int(ids[bad][0])} outside PandaSet's {lo}..{hi}")
    return ids.astype(np.int64)


class PandasetSequence:
    """The frames of a PandaSet devkit sequence folder as organized `Scan`s, in frame order."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        lidar = self.root / "lidar"
        if not self.root.is_dir():
            raise CurbnetInputError(self.root, "folder not found")
        if not lidar.is_dir():
            raise CurbnetInputError(self.root, "not a PandaSet sequence: no lidar/ folder")
        self.frame_paths = sorted(lidar.glob("*.pkl.gz"))
        if not self.frame_paths:
            raise CurbnetInputError(lidar, "no *.pkl.gz frames")
        pose_mats = read_poses(lidar / "poses.json")                          # (F, 4, 4) pose -> world
        self.times = read_timestamps(lidar / "timestamps.json")               # (F,) seconds
        if len(pose_mats) != len(self.times):
            raise CurbnetInputError(lidar / "poses.json", f"{len(pose_mats)} poses for {len(self.times)} timestamps")
        self.track = PoseTrack(self.times, pose_mats)
        for p in self.frame_paths:
            if int(self.frame_index(p)) >= len(self.times):
                raise CurbnetInputError(p, f"frame number beyond the {len(self.times)} poses")
        self.last_unique_share = float("nan")

    @staticmethod
    def frame_index(path: Path) -> int:
        stem = path.name.split(".")[0]
        if not (stem.isascii() and stem.isdigit()):
            raise CurbnetInputError(path, "frame file name is not a number")
        return int(stem)

    @property
    def names(self) -> list[str]:
        return [p.name.split(".")[0] for p in self.frame_paths]

    def __len__(self) -> int:
        return len(self.frame_paths)

    def __iter__(self) -> Iterator[Scan]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, i: int) -> Scan:
        path = self.frame_paths[i]
        k = self.frame_index(path)
        df = read_pickle_frame(path, LIDAR_COLUMNS)
        pandar64 = check_lidar_frame(path, df, self.track, float(self.times[k]))  # (R,) bool, file rows
        xyz = df[["x", "y", "z"]].to_numpy(dtype=np.float64)[pandar64]      # (N, 3) m, world
        t = df["t"].to_numpy(dtype=np.float64)[pandar64]                    # (N,) s, firing time
        inten = df["i"].to_numpy(dtype=np.float32)[pandar64]                # (N,)
        org = organize_sweep(xyz, t, inten, self.track, float(self.times[k]))
        self.last_unique_share = org.unique_share

        labels = None
        sem_path = self.root / "annotations" / "semseg" / path.name
        if sem_path.exists():
            sem = read_pickle_frame(sem_path, ("class",))
            ids = check_semseg(sem_path, sem, len(df), pandar64)
            point_labels = PANDASET_LUT[ids]                                  # (N,) curbnet ids
            labels = np.where(org.valid, point_labels[org.winner], 0).astype(np.uint8)
        return Scan(org.xyz, PROFILE.to_canonical(org.intensity), org.valid, labels, org.sensor_to_world,
                    float(self.times[k]), org.point_cell, org.point_has_cell, name=path.name.split(".")[0],
                    source=str(path), sensor=PROFILE.name)


def pose_frame_rays(seq: PandasetSequence, i: int, min_range: float = 3.0, max_range: float = 60.0) -> np.ndarray:
    """(M, 3) metres: frame i's Pandar64 points in the pose frame at their firing time, for
    `organize.fit_extrinsic` (the mount is left out, since it is what is being estimated)."""
    path = seq.frame_paths[i]
    df = read_pickle_frame(path, LIDAR_COLUMNS)
    df = df[check_lidar_frame(path, df, seq.track, float(seq.times[seq.frame_index(path)]))]
    bare = PoseTrack(seq.times, seq.track.pose_to_world, mount=np.eye(4))
    R, p = bare.sensor_to_world(df["t"].to_numpy(dtype=np.float64))
    xyz = np.einsum("nji,nj->ni", R, df[["x", "y", "z"]].to_numpy(dtype=np.float64) - p)
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    return xyz[(r > min_range) & (r < max_range)]
