"""`curbnet simulate OUT --scenario NAME --frames N --seed S [--bench]`."""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..errors import CurbnetInputError
from ..sim.generate import render, write_sequence, _frame_rng
from ..sim.scenarios import SCENARIOS, build_scene
from .args import non_negative_int, positive_int


def bench(scenario: str, frames: int, seed: int) -> float:
    """Median seconds per rendered scan (scene building excluded); prints it."""
    scene = build_scene(scenario, seed, frames)
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        render(scene, i, _frame_rng(scenario, seed, i))
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    print(f"simulate {scenario}: median {med:.3f} s per scan over {frames} scans (min {min(times):.3f}, max {max(times):.3f})")
    return med


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise CurbnetInputError("--frames", f"must be at least 1, got {args.frames}")
    if args.bench:
        bench(args.scenario, args.frames, args.seed)
        return 0
    out = write_sequence(args.out, args.scenario, args.frames, args.seed, progress=True)
    print(f"wrote {args.frames} scans of scenario {args.scenario!r} (seed {args.seed}) to {out}")
    return 0


def add_parser(sub) -> None:
    scen = "; ".join(f"{k}: {v}" for k, v in SCENARIOS.items())
    p = sub.add_parser("simulate", help="generate a synthetic Pandar64 sequence with exact curb truth",
                       description="Write OUT/lidar/*.pcd, OUT/labels/*.png, OUT/poses.json and OUT/truth/*.npz. "
                                   f"Scenarios: {scen}")
    p.add_argument("out", help="output folder (replaced as a whole)")
    p.add_argument("--scenario", default="straight", choices=list(SCENARIOS), help="street scenario")
    p.add_argument("--frames", type=positive_int, default=20, help="number of scans (10 Hz)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed; the same seed gives the same scans")
    p.add_argument("--bench", action="store_true", help="only time rendering; print median seconds per scan")
    p.set_defaults(func=run)
