"""`curbnet convert SRC OUT [--verify] [--sensor S]`: a sequence to the organized layout."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.convert import convert_sequence
from .detect import SENSOR_HELP


def add_parser(sub) -> None:
    p = sub.add_parser("convert", help="a sequence (PandaSet, SemanticKITTI / KITTI, .pcd / .ply clouds) -> the "
                                       "organized layout (lidar/*.pcd, labels/*.png, poses.json, sensor.yaml)")
    p.add_argument("src", type=Path, help="sequence folder, e.g. ../shared/data/pandaset/002")
    p.add_argument("out", type=Path, help="output folder (replaced whole, atomically)")
    p.add_argument("--verify", action="store_true", help="read every frame back and compare arrays")
    p.add_argument("--sensor", default=None, help=SENSOR_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    stats = convert_sequence(args.src, args.out, args.verify, args.sensor)
    share = np.array(stats["unique_share"])
    print(f"wrote {len(share)} frames to {args.out}; share of points alone in their cell: "
          f"median {np.median(share):.4f}, min {share.min():.4f}" + ("; round trip exact" if args.verify else ""))
    return 0
