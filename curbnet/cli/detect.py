"""`curbnet detect DATA... --out OUT`: curbs of every frame of one sequence (OUT/<frame>.npz, see
curbnet.runner), or of many (OUT/<sequence>/ each, and OUT/run.json; see curbnet.fleet)."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

from .. import config as config_mod
from ..errors import CurbnetInputError
from ..fleet import RUN_SUMMARY, complete, detect_many, is_sequence, start_fork_server
from ..io.atomic import RUN_MARKER, check_output_folder
from ..label_modes import LABEL_MODES, LABELS_HELP
from .args import positive_int

# The detector stack (curbnet.detector, .runner: scipy, matplotlib, open3d) is imported in run() for one
# sequence, and never in this process with --workers: the pool's fork server imports it, on the other core.

SENSOR_HELP = ("sensor profile for KITTI .bin and plain .pcd/.ply input: pandar64, hdl64 or a profile YAML "
               "(default: hdl64 for .bin; for clouds sensor.yaml beside them, or one found from a ring field)")
THREADS_HELP = ("threads for the CNN's forward and the geometric stages (at most 2 there; default: the cores this "
                "process may use, at most 2; 1 with --workers or --scheduler; use 1 where other work keeps the cores busy)")
MAX_DEFAULT_THREADS = 2   # the 2-core machine the speed targets are set on


def default_threads(pooled: bool = False) -> int:
    """The CNN's threads when --threads is not given: the cores this process may use, at most
    MAX_DEFAULT_THREADS, and 1 for work spread over a process pool (its processes share the cores).

    On the 2-core machine, a PandaSet 002 frame took a median 93.1 ms in all with 2 threads (the
    CNN 48.1 ms) against 125.0 ms with 1 (CNN 75.2 ms; `curbnet bench --labels model`, 8
    interleaved runs each, 2026-12-17).
    """
    if pooled:
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):   # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(MAX_DEFAULT_THREADS, cores))


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="detect and track curbs in every frame of a sequence (or of many)")
    p.add_argument("data", type=Path, nargs="+",
                   help="a sequence folder: PandaSet, organized, SemanticKITTI / KITTI (velodyne/*.bin or loose .bin "
                        "files) or plain .pcd / .ply clouds (writes OUT/<frame>.npz); or a folder of "
                        "sequences, or several folders (writes OUT/<sequence>/ for each and OUT/run.json)")
    p.add_argument("--out", type=Path, required=True, help="output folder: <frame>.npz and summary.json")
    p.add_argument("--labels", choices=LABEL_MODES, default="model", help=LABELS_HELP + " (default: model)")
    p.add_argument("--config", type=Path, default=None, help="detector config YAML (configs/default.yaml)")
    p.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model (default: shipped)")
    p.add_argument("--threads", type=positive_int, default=None, help=THREADS_HELP)
    p.add_argument("--sensor", default=None, help=SENSOR_HELP)
    p.add_argument("--no-map", action="store_true",
                   help="skip OUT/map.png, the bird's-eye map of the run (world frame, from the poses)")
    p.add_argument("--workers", type=int, default=0,
                   help="sequences at once in a local process pool (default 0: one after another, in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the sequences on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (see README)")
    p.add_argument("--resume", action="store_true",
                   help="skip sequences whose outputs are complete (summary.json of the same labels and config)")
    p.add_argument("--mcap", type=Path, default=None, metavar="FILE",
                   help="also log the run (one sequence) to an MCAP file in Foxglove's schemas (scan with curb flags, curves, pose)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    one = len(args.data) == 1 and is_sequence(args.data[0])
    if args.threads is None:
        args.threads = default_threads(pooled=not one and (args.workers > 0 or args.scheduler is not None))
    # before the model loads; a many-sequence OUT is marked by its run.json, one sequence's by summary.json
    check_output_folder(args.out, args.data, RUN_MARKER if one else RUN_SUMMARY)
    if one:
        from ..detector import DetectorConfig
        return _one(args, config_mod.load(DetectorConfig, args.config))
    if args.mcap is not None:
        raise CurbnetInputError("--mcap", "logs one sequence; give one sequence folder, not many")
    if args.workers > 0 and args.scheduler is None:
        start_fork_server(args.labels)   # its imports (seconds) start now, on the other core
    # the config file, not a DetectorConfig: with --workers a worker loads and checks it, and this
    # process never imports the detector stack (fleet.detect_many)
    res = detect_many(args.data, args.out, args.labels, args.config, args.checkpoint, args.threads, not args.no_map,
                      args.workers, args.scheduler, args.resume, sensor=args.sensor)
    for r in res["sequences"]:
        tail = {"ok": f"{r['frames']} frames, {r['seconds']:.1f} s", "skipped": "complete, skipped (--resume)",
                "failed": f"FAILED: {r['error']}"}[r["status"]]
        print(f"  {r['name']}: {tail}")
    print(f"{res['ok']} ok, {res['failed']} failed, {res['skipped']} skipped of {len(res['sequences'])} sequences "
          f"-> {args.out}/<sequence>/ ({res['executor']}, {res['seconds']:.1f} s; run summary {args.out / 'run.json'})")
    return 2 if res["failed"] else 0


def _one(args: argparse.Namespace, cfg: DetectorConfig) -> int:
    """One sequence: today's layout, OUT/<frame>.npz, OUT/summary.json, OUT/map.png."""
    if args.resume and complete(args.out, args.labels, cfg):
        print(f"{args.out}: complete, skipped (--resume)")
        return 0
    from ..io import load_sequence
    from ..runner import detect_sequence, make_detector
    seq = load_sequence(args.data[0], args.sensor)
    det = make_detector(args.labels, cfg, args.checkpoint, args.threads)
    sinks = []
    if args.mcap is not None:
        from ..stream.mcap_log import McapSink
        sinks.append(McapSink(args.mcap))
    try:
        summary = detect_sequence(seq, det, args.out, args.labels, cfg, str(args.data[0]), not args.no_map, sinks=sinks)
    except BaseException:
        for s in sinks:
            s.abort()
        raise
    med = summary["median_ms"]
    print(f"{summary['frames']} frames -> {args.out} (median {med['geometric']:.1f} ms geometric, "
          f"{med.get('registration', float('nan')):.1f} ms registration"
          + (f", {med['cnn']:.1f} ms CNN" if "cnn" in med else "") + ")")
    return 0
