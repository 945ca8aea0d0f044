"""`curbnet demo [--out DIR]`: the main job on the embedded default data (what `make demo` runs).

Simulate an intersection, render it, run the hybrid detector over it (DIR/detect/map.png), render
the real PandaSet frame if the data is there, then the evaluation table on a small synthetic set.
"""
from __future__ import annotations

from pathlib import Path

from ..io import data_root, load_sequence
from .args import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the main job on the embedded default data (synthetic; real PandaSet if present)")
    p.add_argument("--out", type=Path, default=Path("runs/demo"))
    p.add_argument("--frames", type=positive_int, default=20, help="synthetic frames to generate")
    p.set_defaults(func=run)


def run(args) -> int:
    from .. import sim
    from ..detector import DetectorConfig
    from ..runner import detect_sequence, make_detector
    from ..viz import render_scan
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    sim_dir = out / "sim"
    sim.write_sequence(sim_dir, "intersection", args.frames, seed=0)
    seq = load_sequence(sim_dir)
    print(f"demo: simulated {len(seq)} frames of 'intersection' into {sim_dir}")
    mid = seq[len(seq) // 2]
    steps = render_scan(mid, out, "sim_", sim.read_truth(sim_dir, mid.name).curb)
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
        from ..sim import realism
        realism.compare(scan, mid, out / "realism.png")
        steps.append(out / "realism.png")
    for p in steps:
        print(f"demo: wrote {p}")
    from ..evaluate import demo_table
    print("demo: evaluating every method on a small synthetic set (exact truth) ...")
    print(demo_table(out / "evaluate"))
    return 0
