"""Any sequence curbnet reads to the organized layout (plain data: no pickles), atomically.

The organized layout holds one return per cell: points that shared a cell with a nearer one are
not kept (the unique-cell share tells how many were alone), and the frames no longer map back to
their source files' points.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import CurbnetInputError
from .atomic import check_output_folder, run_folder
from .organized import OrganizedSequence, read_organized_frame, write_layout, write_organized_frame, write_poses

MARKER = "convert.json"   # every conversion holds it: an existing OUT without it is not replaced


def convert_sequence(src: Path, out: Path, verify: bool = False, sensor=None) -> dict:
    """Convert a sequence (PandaSet, SemanticKITTI / KITTI, plain clouds) to the organized layout;
    returns per-frame stats (frames, unique_share).

    OUT is replaced as a whole when every frame is written (and, with `verify`, read back equal);
    it may not equal, contain or lie inside SRC, and an existing OUT must be a conversion (convert.json).
    """
    from . import load_sequence
    check_output_folder(out, [src], MARKER)  # before reading anything: SRC SRC must not get far
    seq = load_sequence(src, sensor)
    if isinstance(seq, OrganizedSequence):
        raise CurbnetInputError(src, "already in the organized layout")
    stats = {"frames": [], "unique_share": []}
    with run_folder(out, [src], MARKER) as tmp:
        if getattr(seq, "profile", None) is not None:   # else each frame's sensor name says it
            write_layout(tmp, seq.profile)
        meta = []
        for i in tqdm(range(len(seq)), desc="convert", unit="frame", disable=None):  # no bar off a terminal
            scan = seq[i]
            write_organized_frame(tmp, scan)
            meta.append((scan.name, scan.timestamp, scan.pose))
            stats["frames"].append(scan.name)
            stats["unique_share"].append(seq.last_unique_share)
            if verify:
                back = read_organized_frame(tmp / "lidar" / f"{scan.name}.pcd", tmp / "labels" / f"{scan.name}.png")
                same = (np.array_equal(back.xyz, scan.xyz) and np.array_equal(back.valid, scan.valid)
                        and np.array_equal(back.intensity, scan.intensity)
                        and (scan.labels is None or np.array_equal(back.labels, scan.labels)))
                if not same:
                    raise CurbnetInputError(tmp / "lidar" / f"{scan.name}.pcd", "round trip differs")
        write_poses(tmp, meta)
        (tmp / MARKER).write_text(json.dumps({"source": str(src), **stats}, indent=1))
    return stats
