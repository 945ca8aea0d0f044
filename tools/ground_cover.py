"""How much of the road the label-free ground model calls the ego's road, and how much sidewalk it lets in.

    .venv/bin/python tools/ground_cover.py [--data ../shared/data] [--config configs/default.yaml] [--frames 8]

`GroundModel.road` (ground reached from the sensor without a step up) is the no-label split's
drivable surface: the road angles' road extent, and the low side of a face run. Per set, within
30 m of the sensor, against the labels (exact on simulated scans):
- cover: the share of Road / Road Marking cells it calls road;
- leak: the share of Sidewalk / Ground cells it calls road.
Sets: PandaSet 002 frames 00-44 (every third) and 45-49 (tuning and validation only: the test
frames are not read), and the simulator's tuning seeds (`--frames` each).
"""
from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curbnet import config as config_mod, sim  # noqa: E402
from curbnet.classes import DRIVABLE_IDS, GROUND, SIDEWALK  # noqa: E402
from curbnet.detector import CurbDetector, DetectorConfig  # noqa: E402
from curbnet.errors import CurbnetInputError  # noqa: E402
from curbnet.io import load_sequence  # noqa: E402
from curbnet.stages.roi import class_mask  # noqa: E402

MAX_RANGE_M = 30.0
SIM_SEEDS = [("straight", 100), ("curve", 100), ("parked-cars", 100), ("driveways", 100), ("intersection", 100)]


def cover_leak(det: CurbDetector, scans) -> tuple[float, float, int]:
    """(cover, leak, scans) of the ground model's road over labelled scans (see the module docstring)."""
    counts = np.zeros(4)                                      # road called road, road, raised called road, raised
    n = 0
    for scan in scans:
        road = det.ground_of(scan).road                       # (H, W) bool
        near = scan.valid & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) < MAX_RANGE_M)
        drivable = class_mask(scan.labels, DRIVABLE_IDS) & near
        raised = class_mask(scan.labels, (GROUND, SIDEWALK)) & near
        counts += [(road & drivable).sum(), drivable.sum(), (road & raised).sum(), raised.sum()]
        n += 1
    share = lambda a, b: float(a / b) if b else float("nan")  # noqa: E731
    return share(counts[0], counts[1]), share(counts[2], counts[3]), n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path(os.environ.get("CURBNET_DATA", ROOT.parent / "shared" / "data")))
    ap.add_argument("--config", type=Path, default=None, help="detector config YAML (default: the built-in defaults)")
    ap.add_argument("--frames", type=int, default=8, help="simulated frames per tuning seed")
    a = ap.parse_args()
    logging.disable(logging.WARNING)
    try:
        cfg = config_mod.load(DetectorConfig, a.config)
    except CurbnetInputError as exc:
        print(f"curbnet: error: {exc}", file=sys.stderr)
        return 2
    det = CurbDetector(cfg)
    print("| set | scans | road called road (cover) | sidewalk / ground called road (leak) |")
    print("| --- | --- | --- | --- |")
    seq_dir = a.data / "pandaset" / "002"
    if (seq_dir / "lidar").is_dir():
        seq = load_sequence(seq_dir)
        for label, names in (("PandaSet 002 00-44 (every 3rd)", [f"{i:02d}" for i in range(0, 45, 3)]),
                             ("PandaSet 002 45-49", [f"{i:02d}" for i in range(45, 50)])):
            names = [nm for nm in names if nm in seq.names]
            cover, leak, n = cover_leak(det, (seq[seq.names.index(nm)] for nm in names))
            print(f"| {label} | {n} | {cover:.3f} | {leak:.3f} |", flush=True)
    else:
        print(f"| PandaSet 002 | - | not found under {a.data} | |")
    for scenario, seed in SIM_SEEDS:
        cover, leak, n = cover_leak(det, (scan for scan, _ in sim.simulate(scenario, a.frames, seed)))
        print(f"| simulated {scenario} seed {seed} | {n} | {cover:.3f} | {leak:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
