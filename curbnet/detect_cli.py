"""`curbnet detect` (curbs of every frame of a sequence, to .npz) and `curbnet bench` (stage timings)."""
from __future__ import annotations

import argparse
import json
import logging
import resource
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import config as config_mod
from .detector import CurbDetector, DetectorConfig
from .errors import CurbnetInputError
from .io import load_sequence
from .io.atomic import atomic_path
from .sequence_map import SequenceMap
from .truth import curb_truth

log = logging.getLogger(__name__)
GEOMETRIC_EXCLUDES = ("registration", "cnn")   # reported apart from the geometric stages


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="detect and track curbs in every frame of a sequence")
    p.add_argument("data", type=Path, help="PandaSet sequence folder or organized folder")
    p.add_argument("--out", type=Path, required=True, help="output folder: <frame>.npz and summary.json")
    p.add_argument("--labels", choices=("gt", "model"), default="model",
                   help="model: the hybrid, RangeNet's classes and curb score on raw scans (default); "
                        "gt: the paper's mode, ground-truth labels")
    p.add_argument("--config", type=Path, default=None, help="detector config YAML (configs/default.yaml)")
    p.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model (default: shipped)")
    p.add_argument("--threads", type=int, default=1, help="torch threads for the CNN (1: as fast on an idle 2-core machine, and 2 threads stall when another process shares the cores)")
    p.add_argument("--no-map", action="store_true",
                   help="skip OUT/map.png, the bird's-eye map of the run (world frame, from the poses)")
    p.set_defaults(func=run_detect)
    b = sub.add_parser("bench", help="median ms per frame for each detector stage, and frames/s")
    b.add_argument("data", type=Path, help="PandaSet sequence folder or organized folder")
    b.add_argument("--config", type=Path, default=None, help="detector config YAML")
    b.add_argument("--frames", type=int, default=0, help="frames to run, cycling the sequence (0: each once)")
    b.add_argument("--warmup", type=int, default=3, help="frames run before timing starts")
    b.add_argument("--labels", choices=("gt", "model"), default="gt",
                   help="gt: the geometric stages alone; model: the whole hybrid (CNN + geometric)")
    b.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model")
    b.add_argument("--threads", type=int, default=1, help="torch threads for the CNN (default 1, see detect)")
    b.set_defaults(func=run_bench)


def make_detector(kind: str, cfg: DetectorConfig, checkpoint: Path | None, threads: int):
    """The geometric detector on ground-truth labels, or the hybrid on RangeNet's predictions."""
    if kind == "gt":
        return CurbDetector(cfg)
    import torch
    from .hybrid import HybridDetector
    torch.set_num_threads(threads)
    return HybridDetector(cfg, checkpoint)


def _median_ms(timings: list[dict[str, float]]) -> dict[str, float]:
    stages = list(timings[0]) if timings else []
    med = {k: float(np.median([t[k] for t in timings])) for k in stages}
    med["geometric"] = float(np.median([sum(v for k, v in t.items() if k not in GEOMETRIC_EXCLUDES) for t in timings])) if timings else float("nan")
    med["total"] = float(np.median([sum(t.values()) for t in timings])) if timings else float("nan")
    return med


def detect_sequence(seq, det, out: Path, labels: str, config, data_name: str, with_map: bool = True) -> dict:
    """Run `det` over every frame of `seq`: OUT/<frame>.npz, OUT/summary.json and OUT/map.png.

    Returns the summary (frames, names, median ms per stage, map counts, the resolved config).
    """
    timings: list[dict[str, float]] = []
    names: list[str] = []
    seq_map = SequenceMap() if with_map else None
    for scan in tqdm(seq, total=len(seq), desc="detect", unit="frame", disable=len(seq) < 5):
        if labels == "gt" and scan.labels is None:
            raise CurbnetInputError(scan.source or scan.name, "no labels for this frame (--labels gt needs them)")
        r = det.process(scan)
        if seq_map is not None:  # truth drawn where the data has labels (the hybrid does not use them)
            seq_map.add(scan, r, curb_truth(scan) if scan.labels is not None else None)
        with atomic_path(out / f"{scan.name}.npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, curb=r.curb_points.astype(bool), left=r.left, right=r.right,
                                    left_tracked=r.left_tracked, right_tracked=r.right_tracked)
        timings.append(r.timings)
        names.append(scan.name)
    summary = {"data": data_name, "labels": labels, "frames": len(names), "names": names,
               "median_ms": _median_ms(timings), "config": config_mod.to_dict(config)}
    if seq_map is not None:
        summary["map"] = seq_map.counts()   # frames with a fit / track per side, points drawn
        seq_map.save(out / "map.png", f"curbnet detect --labels {labels}: {Path(data_name).name}, "
                     f"{len(names)} frames (world frame)")
    with atomic_path(out / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1))
    return summary


def run_detect(args: argparse.Namespace) -> int:
    cfg = config_mod.load(DetectorConfig, args.config)
    seq = load_sequence(args.data)
    det = make_detector(args.labels, cfg, args.checkpoint, args.threads)
    summary = detect_sequence(seq, det, args.out, args.labels, cfg, str(args.data), not args.no_map)
    med = summary["median_ms"]
    print(f"{summary['frames']} frames -> {args.out} (median {med['geometric']:.1f} ms geometric, "
          f"{med.get('registration', float('nan')):.1f} ms registration"
          + (f", {med['cnn']:.1f} ms CNN" if "cnn" in med else "") + ")")
    return 0


def run_bench(args: argparse.Namespace) -> int:
    cfg = config_mod.load(DetectorConfig, args.config)
    seq = load_sequence(args.data)
    scans = list(seq)  # read once: the benchmark times the detector, not the reader
    if args.labels == "gt" and any(s.labels is None for s in scans):
        raise CurbnetInputError(args.data, "bench --labels gt needs labelled frames")
    n = args.frames or len(scans)
    det = make_detector(args.labels, cfg, args.checkpoint, args.threads)
    timings: list[dict[str, float]] = []
    dt = float(np.median(np.diff([s.timestamp for s in scans]))) if len(scans) > 1 else 0.1
    t_start = None
    for k in tqdm(range(args.warmup + n), desc="bench", unit="frame", disable=n < 50):
        scan = scans[k % len(scans)]
        scan.timestamp = (k + 1) * dt  # cycling: keep time running forward at the sequence's rate
        if k == args.warmup:
            t_start = time.perf_counter()
        r = det.process(scan)
        if k >= args.warmup:
            timings.append(r.timings)
    wall = time.perf_counter() - t_start
    med = _median_ms(timings)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    print(f"curbnet bench: {n} frames of {args.data}, labels {args.labels}")
    for k, v in med.items():
        print(f"  {k:14s} {v:8.2f} ms")
    print(f"  geometric stages exclude: {', '.join(GEOMETRIC_EXCLUDES)}")
    print(f"  frames/s (all stages, wall clock) {n / wall:.1f}")
    print(f"  peak RSS {peak_mb:.0f} MB")
    sys.stdout.flush()
    return 0
