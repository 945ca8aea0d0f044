"""`curbnet simulate OUT --scenario NAME --frames N --seed S [--variation unseen] [--sensor hdl64] [--format kitti] [--bench]`."""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..errors import CurbnetInputError
from ..sensors import SHIPPED, load_profile
from ..sim.generate import _frame_rng, render, write_kitti_sequence, write_sequence
from ..sim.scenarios import SCENARIOS, VARIATIONS, build_scene
from .args import non_negative_int, positive_int


def bench(scenario: str, frames: int, seed: int, sensor: str | None = None, variation: str = "default") -> float:
    """Median seconds per rendered scan (scene building excluded); prints it."""
    profile = load_profile(sensor)
    scene = build_scene(scenario, seed, frames, variation)
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        render(scene, i, _frame_rng(scenario, seed, i), profile)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    print(f"simulate {scenario} ({profile.name}): median {med:.3f} s per scan over {frames} scans "
          f"(min {min(times):.3f}, max {max(times):.3f})")
    return med


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise CurbnetInputError("--frames", f"must be at least 1, got {args.frames}")
    profile = load_profile(args.sensor)
    if args.bench:
        bench(args.scenario, args.frames, args.seed, profile, args.variation)
        return 0
    if args.format == "kitti":
        out = write_kitti_sequence(args.out, args.scenario, args.frames, args.seed, progress=True, sensor=profile,
                                   variation=args.variation)
    else:
        out = write_sequence(args.out, args.scenario, args.frames, args.seed, progress=True, sensor=profile,
                             variation=args.variation)
    print(f"wrote {args.frames} {profile.name} scans of scenario {args.scenario!r} (seed {args.seed}) to {out} "
          f"({args.format} layout)")
    return 0


def add_parser(sub) -> None:
    scen = "; ".join(f"{k}: {v}" for k, v in SCENARIOS.items())
    p = sub.add_parser("simulate", help="generate a synthetic lidar sequence (Pandar64 or HDL-64E) with exact curb truth",
                       description="Write OUT/lidar/*.pcd, OUT/labels/*.png, OUT/poses.json, OUT/sensor.yaml and "
                                   "OUT/truth/*.npz (--format organized), or a SemanticKITTI sequence folder "
                                   "OUT/velodyne/*.bin, OUT/labels/*.label, times.txt, calib.txt, poses.txt and "
                                   f"OUT/truth/*.npz (--format kitti). Scenarios: {scen}")
    p.add_argument("out", help="output folder (replaced as a whole)")
    p.add_argument("--scenario", default="straight", choices=list(SCENARIOS), help="street scenario")
    p.add_argument("--frames", type=positive_int, default=20, help="number of scans (10 Hz)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed; the same seed gives the same scans")
    p.add_argument("--variation", default="default", choices=list(VARIATIONS),
                   help="scene and sensor parameter ranges: default; train (domain-randomized, what RangeNet "
                        "trains on); unseen (every parameter outside the training ranges); patched (the plain streets with "
                        "raised stretches of road, 3-10 cm)")
    p.add_argument("--sensor", default="pandar64",
                   help=f"sensor profile: {' or '.join(SHIPPED)}, or a profile YAML (curbnet/sensors/*.yaml)")
    p.add_argument("--format", choices=("organized", "kitti"), default="organized",
                   help="organized: curbnet's PCD + PNG layout; kitti: a SemanticKITTI sequence folder")
    p.add_argument("--bench", action="store_true", help="only time rendering; print median seconds per scan")
    p.set_defaults(func=run)
