"""How good and how fast a ground model is, measured against labels: the data behind the choice of
`ground.method` (docs/results.md, Ground model).

    python -m curbnet.evaluate.ground DATA [--method columns|patchwork] [--frames 50-79] [--sim-seed 90000]

Per frame, within max_range (m, horizontal) of the sensor: precision and recall of the ground mask
against the on-road classes (Road, Road Marking, Sidewalk, Ground: what the geometric stages take
as on-road), the share of curb-truth cells called ground (the curb tests need both sides of a curb
on the ground), and the milliseconds the model took. DATA is a sequence folder with labels
(PandaSet devkit, organized, KITTI) or "synthetic" (curve, parked-driveways, intersection of the
"unseen" variation, seeds from --sim-seed).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from ..classes import on_road_mask
from ..stages.ground import GroundConfig, GroundModeller, horizontal_range

MAX_RANGE_M = 30.0


def score_ground(modeller: GroundModeller, frames, max_range: float = MAX_RANGE_M) -> dict:
    """Pooled precision / recall of the ground mask against the on-road labels, curb-cell recall,
    and the median / p90 ms per frame, over (scan, curb truth (H, W) bool) frames."""
    tp = fp = fn = curb_in = curb_n = 0
    ms = []
    for scan, curb in frames:
        t0 = time.perf_counter()
        g = modeller(scan.xyz, scan.valid).ground                      # (H, W) bool
        ms.append((time.perf_counter() - t0) * 1e3)
        near = scan.valid & (horizontal_range(scan.xyz) <= max_range)   # (H, W) bool, scored cells
        on = on_road_mask(scan.labels) & near
        tp += int((g & on).sum())
        fp += int((g & near & ~on).sum())
        fn += int((on & ~g).sum())
        curb_in += int((g & curb & near).sum())
        curb_n += int((curb & near).sum())
    return {"precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1),
            "curb_recall": curb_in / max(curb_n, 1), "frames": len(ms),
            "ms_median": float(np.median(ms)) if ms else float("nan"),
            "ms_p90": float(np.percentile(ms, 90)) if ms else float("nan")}


def _frames(data: str, frames: str, sim_seed: int, n_sim: int):
    if data == "synthetic":
        from .. import sim
        for i, name in enumerate(("curve", "parked-driveways", "intersection")):
            for scan, truth in sim.simulate(name, n_sim, sim_seed + i, variation="unseen"):
                yield scan, truth.curb
        return
    from ..config import parse_frames
    from ..io import load_sequence
    from ..truth import CurbTruthRule, curb_truth
    seq = load_sequence(data)
    names = list(seq.names) if hasattr(seq, "names") else [str(i) for i in range(len(seq))]
    keep = set(parse_frames(frames)) if frames else None
    rule = CurbTruthRule(max_range_m=MAX_RANGE_M)
    for i, nm in enumerate(names):
        if keep is None or (nm.isdigit() and int(nm) in keep):
            scan = seq[i]
            yield scan, curb_truth(scan, rule=rule)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", help="labelled sequence folder, or 'synthetic'")
    ap.add_argument("--method", choices=("columns", "patchwork"), default="columns")
    ap.add_argument("--frames", default="", help="frame numbers to score (e.g. 50-79); default all")
    ap.add_argument("--sim-seed", type=int, default=90000)
    ap.add_argument("--sim-frames", type=int, default=20)
    a = ap.parse_args(argv)
    res = score_ground(GroundModeller(GroundConfig(method=a.method)), _frames(a.data, a.frames, a.sim_seed, a.sim_frames))
    print(f"{a.method} on {a.data} ({res['frames']} frames): ground P {res['precision']:.3f} R {res['recall']:.3f} "
          f"against the on-road labels, curb cells on the ground {res['curb_recall']:.3f}, "
          f"{res['ms_median']:.1f} ms median ({res['ms_p90']:.1f} p90)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
