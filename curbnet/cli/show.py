"""`curbnet show SCAN [--frame N] [--out DIR]`: bird's-eye and range-image PNGs of one scan."""
from __future__ import annotations

from pathlib import Path

from ..io import load_scan
from ..io.atomic import check_writable_folder
from .detect import SENSOR_HELP


def add_parser(sub) -> None:
    p = sub.add_parser("show", help="render a bird's-eye PNG and a range-image PNG of one scan")
    p.add_argument("scan", type=Path, help="a sequence folder (any layout `curbnet detect` reads) or one "
                   "frame file (.pkl.gz, .pcd, .ply, .bin)")
    p.add_argument("--frame", default=None, help="frame name or index within a folder (default: the first)")
    p.add_argument("--out", type=Path, default=Path("runs/show"), help="folder for the PNGs")
    p.add_argument("--sensor", default=None, help=SENSOR_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..viz import render_scan   # matplotlib loads only for this command
    check_writable_folder(args.out)
    scan = load_scan(args.scan, args.frame, args.sensor)
    for p in render_scan(scan, args.out):
        print(p)
    return 0
