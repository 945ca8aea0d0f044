"""`curbnet bench DATA`: median and 90th-percentile ms per detector stage, frames/s and peak RSS."""
from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import config as config_mod
from ..detector import DetectorConfig
from ..errors import CurbnetInputError
from ..io import load_sequence
from ..label_modes import LABEL_MODES
from ..runner import GEOMETRIC_EXCLUDES, make_detector, median_ms, percentile_ms
from .args import non_negative_int, positive_int
from .detect import SENSOR_HELP, THREADS_HELP, default_threads


def add_parser(sub) -> None:
    b = sub.add_parser("bench", help="median ms per frame for each detector stage, and frames/s")
    b.add_argument("data", type=Path, help="sequence folder (any layout `curbnet detect` reads)")
    b.add_argument("--config", type=Path, default=None, help="detector config YAML")
    b.add_argument("--frames", type=non_negative_int, default=0, help="frames to run, cycling the sequence (0: each once)")
    b.add_argument("--warmup", type=non_negative_int, default=3, help="frames run before timing starts")
    b.add_argument("--labels", choices=LABEL_MODES, default="gt",
                   help="gt: the geometric stages alone on true labels; model: the whole hybrid (CNN + geometric); "
                        "none: the geometric stages with the ground model, no labels, no network")
    b.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model")
    b.add_argument("--threads", type=positive_int, default=None, help=THREADS_HELP)
    b.add_argument("--sensor", default=None, help=SENSOR_HELP)
    b.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    cfg = config_mod.load(DetectorConfig, args.config)
    seq = load_sequence(args.data, args.sensor)
    scans = list(seq)  # read once: the benchmark times the detector, not the reader
    if args.labels == "gt" and any(s.labels is None for s in scans):
        raise CurbnetInputError(args.data, "bench --labels gt needs labelled frames")
    n = args.frames or len(scans)
    threads = args.threads or default_threads()
    det = make_detector(args.labels, cfg, args.checkpoint, threads)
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
    med, p90 = median_ms(timings), percentile_ms(timings, 90)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    predictor = getattr(det, "predictor", None)
    backend = getattr(predictor, "backend", "?")                          # onnxruntime, or torch
    precision = getattr(predictor, "precision", "?")                      # int8, fp32 or bf16
    cnn = (f", CNN on {threads} thread{'s' if threads > 1 else ''} ({backend} {precision}"
           if args.labels == "model" else "")
    if cnn and scans:
        width = scans[0].shape[1]
        take = predictor.column_map(width)[0] if hasattr(predictor, "column_map") else None
        # A scan wider than the network's training pitch runs resampled (model.predict.column_maps).
        cnn += f", on {take.size} of {width} columns)" if take is not None else ")"
    print(f"curbnet bench: {n} frames of {args.data}, labels {args.labels}{cnn}")
    print(f"  {'stage':14s} {'median':>8s}    {'p90':>8s}")
    for k, v in med.items():
        print(f"  {k:14s} {v:8.2f} ms {p90[k]:8.2f} ms")
    print(f"  geometric stages exclude: {', '.join(GEOMETRIC_EXCLUDES)}")
    print(f"  frames/s (all stages, wall clock) {n / wall:.1f}")
    print(f"  peak RSS {peak_mb:.0f} MB")
    sys.stdout.flush()
    return 0
