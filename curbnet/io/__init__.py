"""Readers and writers: PandaSet devkit sequences, the organized PCD+PNG layout, SemanticKITTI /
KITTI sequences and loose .bin files, plain .pcd / .ply point clouds.

`load_sequence(path)` tells them apart by layout (`sequence_kind`); every reader yields organized
`Scan`s whose intensity is canonical reflectivity 0..1 and which map back to their input points.
"""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import CurbnetInputError
from .atomic import atomic_dir, atomic_path
from .organized import OrganizedSequence, read_organized_frame, write_organized_frame, write_poses

KINDS = ("pandaset", "organized", "kitti", "plain")


def data_root() -> Path:
    """The real data sets' root: $CURBNET_DATA, default ../shared/data (from the working folder)."""
    return Path(os.environ.get("CURBNET_DATA") or "../shared/data")


def sequence_kind(path: str | Path) -> str | None:
    """Which reader a folder needs (one of KINDS), or None when it holds no sequence curbnet reads."""
    path = Path(path)
    if not path.is_dir():
        return None
    lidar = path / "lidar"
    if lidar.is_dir() and any(lidar.glob("*.pkl.gz")):
        return "pandaset"
    if lidar.is_dir() and any(lidar.glob("*.pcd")):
        return "organized"
    from .kitti import is_kitti_folder
    if is_kitti_folder(path):
        return "kitti"
    if any(p.suffix.lower() in (".pcd", ".ply") for p in path.iterdir()):
        return "plain"
    return None


def load_sequence(path: str | Path, sensor=None):
    """The sequence in a folder, by its layout: a PandaSet devkit folder (lidar/*.pkl.gz), an
    organized folder (lidar/*.pcd), a SemanticKITTI sequence (velodyne/*.bin) or a loose folder of
    .bin files, or a folder of plain .pcd / .ply clouds.

    sensor : a sensor profile (name, YAML path or SensorProfile) for KITTI and plain clouds
        (default: HDL-64E for .bin files; for clouds, sensor.yaml or one found from the data).
    """
    path = Path(path)
    if not path.is_dir():
        raise CurbnetInputError(path, "folder not found")
    kind = sequence_kind(path)
    if kind == "pandaset":
        from .pandaset import PandasetSequence
        return PandasetSequence(path)
    if kind == "organized":
        return OrganizedSequence(path)
    if kind == "kitti":
        from .kitti import KittiSequence
        return KittiSequence(path, sensor)
    if kind == "plain":
        from .plain import PlainSequence
        return PlainSequence(path, sensor)
    raise CurbnetInputError(path, "no sequence here: not a PandaSet sequence (lidar/*.pkl.gz), an organized folder "
                                  "(lidar/*.pcd), a SemanticKITTI / KITTI folder (velodyne/*.bin or *.bin), "
                                  "nor a folder of .pcd / .ply clouds")


def _frame_of(seq, name: str):
    return seq[seq.names.index(name)]


def load_scan(path: str | Path, frame: str | None = None, sensor=None):
    """One scan from a sequence folder (by frame name or index; default the first) or a frame file
    (.pkl.gz, organized .pcd, .bin, plain .pcd / .ply)."""
    path = Path(path)
    if path.is_file():
        if path.suffix == ".pcd" and path.parent.name == "lidar":
            from .plain import pcd_is_organized
            if pcd_is_organized(path):
                return _frame_of(OrganizedSequence(path.parent.parent), path.stem)
        if path.suffix.lower() in (".pcd", ".ply"):
            from .plain import PlainSequence
            return PlainSequence(path, sensor)[0]
        if path.name.endswith(".pkl.gz"):
            from .pandaset import PandasetSequence
            return _frame_of(PandasetSequence(path.parent.parent), path.name.split(".")[0])
        if path.suffix == ".bin":
            from .kitti import KittiSequence
            root = path.parent.parent if path.parent.name == "velodyne" else path.parent
            return _frame_of(KittiSequence(root, sensor), path.stem)
        raise CurbnetInputError(path, "unknown scan file type (want .pkl.gz, .pcd, .ply or .bin)")
    if not path.exists():
        raise CurbnetInputError(path, "not found")
    seq = load_sequence(path, sensor)
    if frame is None:
        return seq[0]
    if frame in seq.names:
        return seq[seq.names.index(frame)]
    if frame.isdigit() and int(frame) < len(seq):
        return seq[int(frame)]
    raise CurbnetInputError(path, f"no frame {frame!r} (frames: {seq.names[0]}..{seq.names[-1]})")


__all__ = ["KINDS", "data_root", "load_scan", "atomic_path", "atomic_dir", "read_organized_frame", "write_organized_frame",
           "write_poses", "OrganizedSequence", "load_sequence", "sequence_kind"]
