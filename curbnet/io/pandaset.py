"""PandaSet devkit sequence folders: lidar/NN.pkl.gz, lidar/poses.json, lidar/timestamps.json,
annotations/semseg/NN.pkl.gz.

The frames are gzipped pickles, and unpickling runs code: read only sequences you trust, and use
`curbnet convert` once to turn a sequence into the organized layout, which is plain data.

Only the Pandar64 rows (d == 0) are kept, in file order; a full download's PandarGT rows (d == 1)
are dropped. Labels (PandaSet ids 1..42) are mapped to curbnet's 13 (curbnet.classes).
Intensity 0..255 becomes canonical reflectivity i / 255 (curbnet.sensors.profile).
"""
from __future__ import annotations

import gzip
import json
import pickle
from pathlib import Path
from typing import Iterator

import numpy as np

from ..classes import PANDASET_LUT
from ..errors import CurbnetInputError
from ..organize import PoseTrack, organize_sweep
from ..scan import Scan
from ..sensors import load_profile

LIDAR_COLUMNS = ("x", "y", "z", "i", "t", "d")
PROFILE = load_profile("pandar64")


def pose_matrix(entry: dict) -> np.ndarray:
    """(4, 4) pose frame -> world from a poses.json entry {position: {x,y,z}, heading: {w,x,y,z}}."""
    from scipy.spatial.transform import Rotation
    q, p = entry["heading"], entry["position"]
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([q["x"], q["y"], q["z"], q["w"]]).as_matrix()
    T[:3, 3] = [p["x"], p["y"], p["z"]]
    return T


def read_pickle_frame(path: Path, columns: tuple[str, ...]):
    """Unpickle a gzipped pandas DataFrame and check its columns (trusted input only)."""
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    try:
        with gzip.open(path, "rb") as f:
            df = pickle.load(f)
    except (EOFError, OSError, pickle.UnpicklingError, gzip.BadGzipFile, ValueError, AttributeError,
            ImportError, IndexError, TypeError) as exc:
        raise CurbnetInputError(path, f"corrupt or truncated pickle ({type(exc).__name__})") from None
    if not hasattr(df, "columns"):
        raise CurbnetInputError(path, f"expected a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise CurbnetInputError(path, f"missing columns {missing}, has {list(df.columns)}")
    if len(df) == 0:
        raise CurbnetInputError(path, "empty scan: the DataFrame has no rows")
    return df


def _read_json(path: Path):
    if not path.is_file():
        raise CurbnetInputError(path, "file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CurbnetInputError(path, f"corrupt JSON ({exc.msg if hasattr(exc, 'msg') else exc})") from None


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
        poses = _read_json(lidar / "poses.json")
        times = _read_json(lidar / "timestamps.json")
        if not isinstance(poses, list) or not isinstance(times, list) or len(poses) != len(times):
            raise CurbnetInputError(lidar / "poses.json", "poses and timestamps must be lists of equal length")
        try:
            pose_mats = np.stack([pose_matrix(e) for e in poses])            # (F, 4, 4) pose -> world
        except (KeyError, TypeError) as exc:
            raise CurbnetInputError(lidar / "poses.json", f"bad pose entry ({exc})") from None
        self.times = np.asarray(times, dtype=np.float64)                     # (F,) seconds
        self.track = PoseTrack(self.times, pose_mats)
        for p in self.frame_paths:
            if int(self.frame_index(p)) >= len(self.times):
                raise CurbnetInputError(p, f"frame number beyond the {len(self.times)} poses")
        self.last_unique_share = float("nan")

    @staticmethod
    def frame_index(path: Path) -> int:
        stem = path.name.split(".")[0]
        if not stem.isdigit():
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
        pandar64 = (df["d"].to_numpy() == 0)                                  # (R,) bool, file rows
        if not pandar64.any():
            raise CurbnetInputError(path, "empty scan: no Pandar64 (d == 0) rows")
        xyz = df[["x", "y", "z"]].to_numpy(dtype=np.float64)[pandar64]      # (N, 3) m, world
        t = df["t"].to_numpy(dtype=np.float64)[pandar64]                    # (N,) s, firing time
        inten = df["i"].to_numpy(dtype=np.float32)[pandar64]                # (N,)
        if not np.isfinite(xyz).any():
            raise CurbnetInputError(path, "empty scan: no finite point")
        org = organize_sweep(xyz, t, inten, self.track, float(self.times[k]))
        self.last_unique_share = org.unique_share

        labels = None
        sem_path = self.root / "annotations" / "semseg" / path.name
        if sem_path.exists():
            sem = read_pickle_frame(sem_path, ("class",))
            if len(sem) != len(df):
                raise CurbnetInputError(sem_path, f"{len(sem)} label rows for {len(df)} lidar rows")
            ids = sem["class"].to_numpy()[pandar64]
            if ids.min() < 0 or ids.max() >= PANDASET_LUT.size:
                raise CurbnetInputError(sem_path, f"class id {int(ids.max())} outside PandaSet's 1..42")
            point_labels = PANDASET_LUT[ids]                                  # (N,) curbnet ids
            labels = np.where(org.valid, point_labels[org.winner], 0).astype(np.uint8)
        return Scan(org.xyz, PROFILE.to_canonical(org.intensity), org.valid, labels, org.sensor_to_world,
                    float(self.times[k]), org.point_cell, org.point_has_cell, name=path.name.split(".")[0],
                    source=str(path), sensor=PROFILE.name)


def pose_frame_rays(seq: PandasetSequence, i: int, min_range: float = 3.0, max_range: float = 60.0) -> np.ndarray:
    """(M, 3) metres: frame i's Pandar64 points in the pose frame at their firing time, for
    `organize.fit_extrinsic` (the mount is left out, since it is what is being estimated)."""
    df = read_pickle_frame(seq.frame_paths[i], LIDAR_COLUMNS)
    df = df[df["d"].to_numpy() == 0]
    bare = PoseTrack(seq.times, seq.track.pose_to_world, mount=np.eye(4))
    R, p = bare.sensor_to_world(df["t"].to_numpy(dtype=np.float64))
    xyz = np.einsum("nji,nj->ni", R, df[["x", "y", "z"]].to_numpy(dtype=np.float64) - p)
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    return xyz[(r > min_range) & (r < max_range)]
