"""`curbnet detect DATA --out OUT`: curbs of every frame of a sequence, to .npz (see curbnet.runner)."""
from __future__ import annotations

import argparse
from pathlib import Path

from .. import config as config_mod
from ..detector import DetectorConfig
from ..io import load_sequence
from ..io.atomic import check_output_folder
from ..runner import RUN_MARKER, detect_sequence, make_detector
from .args import positive_int

SENSOR_HELP = ("sensor profile for KITTI .bin and plain .pcd/.ply input: pandar64, hdl64 or a profile YAML "
               "(default: hdl64 for .bin; for clouds sensor.yaml beside them, or one found from a ring field)")
THREADS_HELP = ("torch threads for the CNN (1: as fast on an idle 2-core machine, and 2 threads stall when "
                "another process shares the cores)")


def add_parser(sub) -> None:
    p = sub.add_parser("detect", help="detect and track curbs in every frame of a sequence")
    p.add_argument("data", type=Path, help="sequence folder: PandaSet, organized, SemanticKITTI / KITTI "
                   "(velodyne/*.bin or loose .bin files) or plain .pcd / .ply clouds")
    p.add_argument("--out", type=Path, required=True, help="output folder: <frame>.npz and summary.json")
    p.add_argument("--labels", choices=("gt", "model"), default="model",
                   help="model: the hybrid, RangeNet's classes and curb score on raw scans (default); "
                        "gt: the paper's mode, ground-truth labels")
    p.add_argument("--config", type=Path, default=None, help="detector config YAML (configs/default.yaml)")
    p.add_argument("--checkpoint", type=Path, default=None, help="RangeNet checkpoint for --labels model (default: shipped)")
    p.add_argument("--threads", type=positive_int, default=1, help=THREADS_HELP)
    p.add_argument("--sensor", default=None, help=SENSOR_HELP)
    p.add_argument("--no-map", action="store_true",
                   help="skip OUT/map.png, the bird's-eye map of the run (world frame, from the poses)")
    p.add_argument("--mcap", type=Path, default=None, metavar="FILE",
                   help="also log the run to an MCAP file in Foxglove's schemas (scan with curb flags, curves, pose)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    check_output_folder(args.out, [args.data], RUN_MARKER)  # before the model loads
    cfg = config_mod.load(DetectorConfig, args.config)
    seq = load_sequence(args.data, args.sensor)
    det = make_detector(args.labels, cfg, args.checkpoint, args.threads)
    sinks = []
    if args.mcap is not None:
        from ..stream.mcap_log import McapSink
        sinks.append(McapSink(args.mcap))
    try:
        summary = detect_sequence(seq, det, args.out, args.labels, cfg, str(args.data), not args.no_map, sinks=sinks)
    except BaseException:
        for s in sinks:
            s.abort()
        raise
    med = summary["median_ms"]
    print(f"{summary['frames']} frames -> {args.out} (median {med['geometric']:.1f} ms geometric, "
          f"{med.get('registration', float('nan')):.1f} ms registration"
          + (f", {med['cnn']:.1f} ms CNN" if "cnn" in med else "") + ")")
    return 0
