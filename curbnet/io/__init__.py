"""Readers and writers: PandaSet devkit sequences, the organized PCD+PNG layout, KITTI .bin/.label."""
from __future__ import annotations

import os
from pathlib import Path

from ..errors import CurbnetInputError
from .atomic import atomic_dir, atomic_path
from .organized import OrganizedSequence, read_organized_frame, write_organized_frame, write_poses


def data_root() -> Path:
    """The real data sets' root: $CURBNET_DATA, default ../shared/data (from the working folder)."""
    return Path(os.environ.get("CURBNET_DATA") or "../shared/data")


def load_sequence(path: str | Path):
    """A PandaSet devkit folder (lidar/*.pkl.gz) or an organized folder (lidar/*.pcd), by its layout."""
    path = Path(path)
    if not path.is_dir():
        raise CurbnetInputError(path, "folder not found")
    lidar = path / "lidar"
    if lidar.is_dir() and any(lidar.glob("*.pkl.gz")):
        from .pandaset import PandasetSequence
        return PandasetSequence(path)
    if lidar.is_dir() and any(lidar.glob("*.pcd")):
        return OrganizedSequence(path)
    raise CurbnetInputError(path, "neither a PandaSet sequence (lidar/*.pkl.gz) nor an organized folder (lidar/*.pcd)")


def load_scan(path: str | Path, frame: str | None = None):
    """One scan from a sequence folder (by frame name or index; default the first) or a frame file."""
    path = Path(path)
    if path.is_file():
        if path.suffix == ".pcd":
            seq = OrganizedSequence(path.parent.parent)
            return seq[seq.names.index(path.stem)]
        if path.name.endswith(".pkl.gz"):
            from .pandaset import PandasetSequence
            seq = PandasetSequence(path.parent.parent)
            return seq[seq.names.index(path.name.split(".")[0])]
        raise CurbnetInputError(path, "unknown scan file type (want .pcd or .pkl.gz)")
    if not path.exists():
        raise CurbnetInputError(path, "not found")
    seq = load_sequence(path)
    if frame is None:
        return seq[0]
    if frame in seq.names:
        return seq[seq.names.index(frame)]
    if frame.isdigit() and int(frame) < len(seq):
        return seq[int(frame)]
    raise CurbnetInputError(path, f"no frame {frame!r} (frames: {seq.names[0]}..{seq.names[-1]})")


__all__ = ["data_root", "load_scan", "atomic_path", "atomic_dir", "read_organized_frame", "write_organized_frame", "write_poses",
           "OrganizedSequence", "load_sequence"]
