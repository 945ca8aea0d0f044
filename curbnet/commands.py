"""The data jobs of the `curbnet` command: convert, show, demo."""
from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .errors import CurbnetInputError
from .io import atomic_dir, atomic_path, load_sequence, write_organized_frame, write_poses
from .scan import Scan

log = logging.getLogger("curbnet")


def data_root() -> Path:
    """CURBNET_DATA, default ../shared/data beside the project folder."""
    env = os.environ.get("CURBNET_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "data"


def add_parser(sub) -> None:
    p = sub.add_parser("convert", help="PandaSet sequence -> organized layout (lidar/*.pcd, labels/*.png, poses.json)")
    p.add_argument("src", type=Path, help="PandaSet devkit sequence folder, e.g. ../shared/data/pandaset/002")
    p.add_argument("out", type=Path, help="output folder (replaced whole, atomically)")
    p.add_argument("--verify", action="store_true", help="read every frame back and compare arrays")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("show", help="render a bird's-eye PNG and a range-image PNG of one scan")
    p.add_argument("scan", type=Path, help="a sequence folder (PandaSet or organized) or one .pcd / .pkl.gz frame")
    p.add_argument("--frame", default=None, help="frame name or index within a folder (default: the first)")
    p.add_argument("--out", type=Path, default=Path("runs/show"), help="folder for the PNGs")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("demo", help="the main job on the embedded default data (synthetic; real PandaSet if present)")
    p.add_argument("--out", type=Path, default=Path("runs/demo"))
    p.add_argument("--frames", type=int, default=20, help="synthetic frames to generate")
    p.set_defaults(func=cmd_demo)


def convert_sequence(src: Path, out: Path, verify: bool = False) -> dict:
    """Convert a PandaSet sequence to the organized layout; returns per-frame stats."""
    seq = load_sequence(src)
    from .io.pandaset import PandasetSequence
    if not isinstance(seq, PandasetSequence):
        raise CurbnetInputError(src, "not a PandaSet sequence (lidar/*.pkl.gz)")
    stats = {"frames": [], "unique_share": []}
    with atomic_dir(out) as tmp:
        meta = []
        for i in tqdm(range(len(seq)), desc="convert", unit="frame"):
            scan = seq[i]
            write_organized_frame(tmp, scan)
            meta.append((scan.name, scan.timestamp, scan.pose))
            stats["frames"].append(scan.name)
            stats["unique_share"].append(seq.last_unique_share)
            if verify:
                from .io import read_organized_frame
                back = read_organized_frame(tmp / "lidar" / f"{scan.name}.pcd", tmp / "labels" / f"{scan.name}.png")
                same = (np.array_equal(back.xyz, scan.xyz) and np.array_equal(back.valid, scan.valid)
                        and np.array_equal(back.intensity, scan.intensity) and np.array_equal(back.labels, scan.labels))
                if not same:
                    raise CurbnetInputError(tmp / "lidar" / f"{scan.name}.pcd", "round trip differs")
        write_poses(tmp, meta)
        (tmp / "convert.json").write_text(json.dumps({"source": str(src), **stats}, indent=1))
    return stats


def cmd_convert(args) -> int:
    stats = convert_sequence(args.src, args.out, args.verify)
    share = np.array(stats["unique_share"])
    print(f"wrote {len(share)} frames to {args.out}; share of Pandar64 points alone in their cell: "
          f"median {np.median(share):.4f}, min {share.min():.4f}" + ("; round trip exact" if args.verify else ""))
    return 0


def load_one(path: Path, frame: str | None = None) -> Scan:
    """One scan from a folder (by frame name or index) or a single frame file."""
    path = Path(path)
    if path.is_file():
        if path.suffix == ".pcd":
            from .io.organized import OrganizedSequence
            seq = OrganizedSequence(path.parent.parent)
            return seq[seq.names.index(path.stem)]
        if path.name.endswith(".pkl.gz"):
            from .io.pandaset import PandasetSequence
            seq = PandasetSequence(path.parent.parent)
            return seq[seq.names.index(path.name.split(".")[0])]
        raise CurbnetInputError(path, "unknown scan file type (want .pcd or .pkl.gz)")
    if not path.exists():
        raise CurbnetInputError(path, "not found")
    seq = load_sequence(path)
    if frame is None:
        return seq[0]
    if frame in seq.names:
        return seq[seq.names.index(frame)]
    if frame.isdigit() and int(frame) < len(seq):
        return seq[int(frame)]
    raise CurbnetInputError(path, f"no frame {frame!r} (frames: {seq.names[0]}..{seq.names[-1]})")


def render_scan(scan: Scan, out: Path, tag: str = "", curb: np.ndarray | None = None) -> list[Path]:
    """BEV and range PNGs; curb truth from the labels unless given (the simulator's exact truth)."""
    from .truth import curb_truth
    from .viz import save_bev_png, save_range_png
    if curb is None and scan.labels is not None:
        curb = curb_truth(scan)
    stem = f"{tag}{scan.name}"
    bev, rng = out / f"{stem}_bev.png", out / f"{stem}_range.png"
    n = int(curb.sum()) if curb is not None else 0
    save_bev_png(bev, scan, curb, title=f"{stem}: classes, curb truth red ({n} points)")
    save_range_png(rng, scan, curb, title=stem)
    return [bev, rng]


def cmd_show(args) -> int:
    scan = load_one(args.scan, args.frame)
    for p in render_scan(scan, args.out):
        print(p)
    return 0


def cmd_demo(args) -> int:
    """Simulate a sequence, write and read it back, render it; then whatever later stages exist."""
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    steps = []
    if importlib.util.find_spec("curbnet.sim") is not None:
        from . import sim
        sim_dir = out / "sim"
        sim.write_sequence(sim_dir, "intersection", args.frames, seed=0)
        seq = load_sequence(sim_dir)
        print(f"demo: simulated {len(seq)} frames of 'intersection' into {sim_dir}")
        mid = seq[len(seq) // 2]
        steps += render_scan(mid, out, "sim_", sim.read_truth(sim_dir, mid.name).curb)
        from .detect_cli import detect_sequence, make_detector
        from .detector import DetectorConfig
        cfg = DetectorConfig()
        summary = detect_sequence(seq, make_detector("model", cfg, None, 2), out / "detect", "model", cfg, str(sim_dir))
        fits = summary["map"]
        print(f"demo: the hybrid detector (RangeNet + geometric stages, no labels used) on it: "
              f"left fit in {fits['left']}, right in {fits['right']} of {summary['frames']} frames, "
              f"{summary['median_ms']['total']:.0f} ms/frame median")
        steps.append(out / "detect" / "map.png")
    real = data_root() / "pandaset" / "002"
    if real.is_dir():
        scan = load_sequence(real)[30]
        print(f"demo: real PandaSet 002 frame {scan.name} organized (PandaSet by Hesai and Scale AI, CC BY 4.0)")
        steps += render_scan(scan, out, "pandaset_")
        if importlib.util.find_spec("curbnet.sim") is not None:
            from .sim import realism
            realism.compare(scan, mid, out / "realism.png")
            steps.append(out / "realism.png")
    elif not steps:
        raise CurbnetInputError(real, "no synthetic generator and no real data: nothing to demo")
    for p in steps:
        print(f"demo: wrote {p}")
    from .evaluate import demo_table
    print("demo: evaluating every method on a small synthetic set (exact truth) ...")
    print(demo_table(out / "evaluate"))
    return 0
