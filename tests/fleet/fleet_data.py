"""Four small simulated sequences (frame ranges of two simulated streets) for the fleet tests."""
from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "regression"))
from digests import npz_digest  # noqa: E402  (the regression test's digest: arrays, not zip timestamps)

STREETS = (("intersection", 8, 11), ("curve", 8, 12))   # scenario, frames, seed
RANGES = ((0, 5), (3, 8))                               # frames of each street that make a sequence


def frame_subset(src: Path, dst: Path, names: list[str]) -> Path:
    """An organized sequence holding only the frames `names` of `src` (copies; poses.json whole)."""
    for sub, ext in (("lidar", "pcd"), ("labels", "png"), ("truth", "npz")):
        (dst / sub).mkdir(parents=True)
        for n in names:
            shutil.copy(src / sub / f"{n}.{ext}", dst / sub / f"{n}.{ext}")
    shutil.copy(src / "poses.json", dst / "poses.json")
    return dst


@pytest.fixture(scope="session")
def fleet_seqs(tmp_path_factory) -> Path:
    """A folder of 4 sequences of 5 frames each: <street>_<first>-<last>/."""
    from curbnet import sim
    root = tmp_path_factory.mktemp("fleet")
    seqs = root / "seqs"
    for scen, frames, seed in STREETS:
        street = sim.write_sequence(root / "streets" / scen, scen, frames, seed)
        names = sorted(p.stem for p in (street / "lidar").glob("*.pcd"))
        for a, b in RANGES:
            frame_subset(street, seqs / f"{scen}_{a}-{b - 1}", names[a:b])
    return seqs


def output_digests(out: Path) -> dict:
    """Per sequence folder: every .npz's arrays, map.png's bytes, summary.json without its timings (median, p90)."""
    got = {}
    for d in sorted(p for p in out.iterdir() if p.is_dir()):
        s = json.loads((d / "summary.json").read_text())
        s.pop("median_ms"), s.pop("p90_ms")
        got[d.name] = {"npz": {p.name: npz_digest(p) for p in sorted(d.glob("*.npz"))},
                       "map": hashlib.sha256((d / "map.png").read_bytes()).hexdigest(), "summary": s}
    return got


def exit_on_three(x: int) -> int:
    """A task that kills its worker process (as a crash or the OOM killer would) for x == 3."""
    import os
    import time
    if x == 3:
        os._exit(3)
    time.sleep(0.2)    # others are still in the pool when three dies
    return 10 * x
