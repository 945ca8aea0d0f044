"""A PandaSet devkit sequence to the organized layout (plain data: no pickles), atomically."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import CurbnetInputError
from .atomic import check_output_folder, run_folder
from .organized import read_organized_frame, write_organized_frame, write_poses


MARKER = "convert.json"   # every conversion holds it: an existing OUT without it is not replaced


def convert_sequence(src: Path, out: Path, verify: bool = False) -> dict:
    """Convert a PandaSet sequence to the organized layout; returns per-frame stats.

    OUT is replaced as a whole when every frame is written (and, with `verify`, read back equal);
    it may not equal, contain or lie inside SRC, and an existing OUT must be a conversion (convert.json).
    """
    from . import load_sequence
    from .pandaset import PandasetSequence
    check_output_folder(out, [src], MARKER)  # before reading anything: SRC SRC must not get far
    seq = load_sequence(src)
    if not isinstance(seq, PandasetSequence):
        raise CurbnetInputError(src, "not a PandaSet sequence (lidar/*.pkl.gz)")
    stats = {"frames": [], "unique_share": []}
    with run_folder(out, [src], MARKER) as tmp:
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
                        and np.array_equal(back.intensity, scan.intensity) and np.array_equal(back.labels, scan.labels))
                if not same:
                    raise CurbnetInputError(tmp / "lidar" / f"{scan.name}.pcd", "round trip differs")
        write_poses(tmp, meta)
        (tmp / MARKER).write_text(json.dumps({"source": str(src), **stats}, indent=1))
    return stats
