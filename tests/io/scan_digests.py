"""Digests of Scans read from PandaSet 002 frames, to prove the readers' hardening changed no array.

`scan_digest` hashes every array of a Scan (bytes, dtype, shape) plus its pose and timestamp.
Run this file to (re)record `scan_digests.json` (only on purpose, in its own commit).
"""
from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RECORD = HERE / "scan_digests.json"
FRAMES = ("00", "01", "30", "45", "55", "59", "79")   # first, second, middle, across the gaps, last
SIM = ("intersection", 3, 5)                          # scenario, frames, seed


def scan_digest(scan) -> str:
    h = hashlib.sha256()
    for key in ("xyz", "intensity", "valid", "labels", "pose", "point_cell", "point_has_cell"):
        if getattr(scan, key) is None:
            h.update(key.encode() + b"None")
            continue
        a = np.asarray(getattr(scan, key))
        h.update(key.encode() + str(a.dtype).encode() + str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(float(scan.timestamp)).encode() + scan.name.encode())
    return h.hexdigest()


def digests(root: Path) -> dict[str, str]:
    from curbnet.io.pandaset import PandasetSequence
    seq = PandasetSequence(root)
    return {name: scan_digest(seq[seq.names.index(name)]) for name in FRAMES}


def sim_digests(work: Path) -> dict[str, str]:
    """Scans of a small simulated sequence, read back through the organized reader."""
    from curbnet import sim
    from curbnet.io import load_sequence
    seq = load_sequence(sim.write_sequence(work / "sim", *SIM))
    return {s.name: scan_digest(s) for s in seq}


if __name__ == "__main__":
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parents[1].parent / "shared" / "data" / "pandaset" / "002"
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        rec = {"pandaset_002": digests(root), "sim_organized": sim_digests(Path(tmp))}
    RECORD.write_text(json.dumps(rec, indent=1, sort_keys=True) + "\n")
    print(f"recorded {sum(len(v) for v in rec.values())} scan digests -> {RECORD}")
