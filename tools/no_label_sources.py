"""Where the no-label hybrid's curb cells come from on 002: each source switched off in turn.

    .venv/bin/python tools/no_label_sources.py [--data ../shared/data] [--config configs/default.yaml]
    .venv/bin/python tools/no_label_sources.py --sim curve:101 [--sensor hdl64] [--labels none|gt|model]
        [--variation train]

With `--sim SCENARIO:SEED` a simulated tuning street (seed < 70000: the generalization seeds are
refused) is run instead, 20 frames (the intersection 30, as tools/tuning_table.py), against its
exact truth; `--labels` picks the detector there (default: the hybrid, `model`).

The hybrid (`curbnet detect` without labels) runs over frames 00-49 in order, once as configured
and once per ablation: no curb memory (`memory_frames` 0), no band along the fits (`fit_band_m`
0), no column search (`features.across_rings` false), and all three off. Its curb cells within
30 m are scored against 002's sequence truth (`curbnet.truth.SequenceTruth`: a curb seen in any
frame is truth in every frame that sees its points; built over all 76 frames, as in tools/issue12_table.py), per part:
tuning (00-44), validation (45-49).
What a source adds is the difference to the run without it: true cells (TP) and false cells (FP),
the false ones split by their true class and by how far they lie from the nearest truth cell
(XY, m: within the metric's 0.15 m tolerance, 0.15-0.3, 0.3-1, 1-2, beyond 2). The ablations also
switch off the strip (`features.spread_m` 0). The test frames (50-79) are never run here.

Measured 2026-12-17 on the shipped defaults: the column search adds 195 TP and 1992 FP on 00-44
(of 1256 / 3056 in all; nearly all the FP on Road), 64 TP and 143 FP on 45-49. With
features.column_rise_ratio 0.75 (the default since that evening): 173 TP and 911 FP on 00-44 (of
1230 / 1907), 59 TP and 47 FP on 45-49 (of 135 / 53).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curbnet import config as config_mod  # noqa: E402
from curbnet.classes import NAMES  # noqa: E402
from curbnet.detector import DetectorConfig  # noqa: E402
from curbnet.hybrid import HybridDetector  # noqa: E402
from curbnet.io import data_root, load_sequence  # noqa: E402
from curbnet.metrics import scored_cells  # noqa: E402
from curbnet.model.predict import LabelPredictor  # noqa: E402
from curbnet.truth import SequenceTruth  # noqa: E402

MAX_RANGE_M = 30.0
PARTS = {"tuning 00-44": (0, 45), "validation 45-49": (45, 50)}
FIRST_GENERALIZATION_SEED = 70000   # tools/issue12_table.py's and evaluate's simulated seeds start here
DIST_EDGES_M = (0.15, 0.3, 1.0, 2.0)   # m, the false cells' distance bins to the nearest truth cell
SIM_FRAMES = 20                     # frames of a simulated street; the intersection 1.5 x (its crossing comes late)


def ablations(cfg: DetectorConfig) -> dict[str, DetectorConfig]:
    """The configured detector and one config per source switched off."""
    no_cols = replace(cfg, features=replace(cfg.features, across_rings=False))
    return {"as configured": cfg,
            "no memory": replace(cfg, memory_frames=0),
            "no fit band": replace(cfg, fit_band_m=0.0),
            "no column search": no_cols,
            "no strip": replace(cfg, features=replace(cfg.features, spread_m=0.0)),
            "none of the four": replace(no_cols, memory_frames=0, fit_band_m=0.0,
                                        features=replace(no_cols.features, spread_m=0.0))}


def count(det, frames: list, parts: dict | None = None) -> dict[str, tuple[int, int, dict[str, int], np.ndarray]]:
    """Per part: (TP, FP, FP cells per true class name, FP cells per distance bin (5,)) of the
    detector's curb against the truth. frames: (scan, truth (H, W) bool) in time order; parts:
    {name: (first, stop)} frame numbers (scan names, or the frame's index where a name is not a
    number; default PARTS); frames in no part are not run."""
    parts = PARTS if parts is None else parts
    out = {k: [0, 0, {}, np.zeros(len(DIST_EDGES_M) + 1, np.int64)] for k in parts}
    det.reset()
    for i, (scan, truth) in enumerate(frames):
        number = int(scan.name) if scan.name.isdigit() else i
        part = next((k for k, (a, b) in parts.items() if a <= number < b), None)
        if part is None:
            continue
        near = scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)   # (H, W) bool
        curb = det.process(scan).curb & near
        fp = curb & ~truth
        acc = out[part]
        acc[0] += int((curb & truth).sum())
        acc[1] += int(fp.sum())
        for label, n in zip(*np.unique(scan.labels[fp], return_counts=True)):
            acc[2][NAMES[int(label)]] = acc[2].get(NAMES[int(label)], 0) + int(n)
        t_xy = scan.xyz[truth & near][:, :2]                      # (T, 2) m, sensor frame
        if fp.any():
            d = cKDTree(t_xy).query(scan.xyz[fp][:, :2])[0] if len(t_xy) else np.full(int(fp.sum()), np.inf)
            acc[3] += np.bincount(np.searchsorted(DIST_EDGES_M, d), minlength=len(DIST_EDGES_M) + 1)
    return {k: tuple(v) for k, v in out.items()}


def simulated_frames(street: str, sensor: str, variation: str) -> tuple[list, dict]:
    """The simulated tuning street "SCENARIO:SEED" as (scan, exact truth) frames and its one part."""
    from curbnet import sim
    try:
        scenario, seed_text = street.split(":")
        seed = int(seed_text)
    except ValueError:
        raise SystemExit(f"no_label_sources: --sim {street!r}: expected SCENARIO:SEED, e.g. curve:101") from None
    if seed >= FIRST_GENERALIZATION_SEED:
        raise SystemExit(f"no_label_sources: --sim seed {seed}: seeds >= {FIRST_GENERALIZATION_SEED} are the "
                         "generalization set, never diagnosed on; use a tuning seed (100-102)")
    n = SIM_FRAMES * 3 // 2 if scenario == "intersection" else SIM_FRAMES
    frames = [(scan, truth.curb) for scan, truth in sim.simulate(scenario, n, seed, sensor=sensor, variation=variation)]
    return frames, {f"{street} {sensor}": (0, n)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=None, help="data root (default: $CURBNET_DATA or ../shared/data)")
    ap.add_argument("--config", type=Path, default=None, help="detector config YAML (default: the shipped defaults)")
    ap.add_argument("--sim", default=None, metavar="SCENARIO:SEED", help="a simulated tuning street instead of 002")
    ap.add_argument("--sensor", default="pandar64", help="with --sim: pandar64 or hdl64")
    ap.add_argument("--variation", default="default", help="with --sim: the simulator's variation (default, train)")
    ap.add_argument("--labels", default="model", choices=("model", "none", "gt"), help="with --sim: the detector")
    a = ap.parse_args(argv)
    cfg = config_mod.load(DetectorConfig, a.config)
    if a.sim is not None:
        from curbnet.runner import make_detector
        frames, parts = simulated_frames(a.sim, a.sensor, a.variation)
        report((name, count(make_detector(a.labels, c, None, 1), frames, parts)) for name, c in ablations(cfg).items())
        return 0
    seq_dir = (a.data or data_root()) / "pandaset" / "002"
    if not (seq_dir / "lidar").is_dir():
        print(f"no PandaSet 002 under {seq_dir}", file=sys.stderr)
        return 2
    truth, kept = SequenceTruth(), []
    for scan in load_sequence(seq_dir):
        t = truth.add(scan)                         # the sequence truth gathers every frame's, as issue12_table's
        if int(scan.name) < 50:
            kept.append((scan, t))                  # the detector never runs on the test frames here
    frames = [(scan, truth.mark(scan, t)) for scan, t in kept]
    predictor = LabelPredictor.from_checkpoint()    # one CNN for every ablation (their CNN inputs agree)
    report((name, count(HybridDetector(c, predictor=predictor), frames)) for name, c in ablations(cfg).items())
    return 0


def report(results) -> None:
    """Print each ablation's counts per part as it comes ((name, `count` result) pairs, the
    configured detector first), and what each source adds against the first."""
    base = None
    bins = ["<=0.15"] + [f"{a}-{b}" for a, b in zip(DIST_EDGES_M, DIST_EDGES_M[1:])] + [f">{DIST_EDGES_M[-1]}"]
    for name, res in results:
        base = base or res
        for part, (tp, fp, cls, dist) in res.items():
            top = ", ".join(f"{k} {v}" for k, v in sorted(cls.items(), key=lambda kv: -kv[1])[:3])
            delta = "" if res is base else f"   (source adds TP {base[part][0] - tp:+d}, FP {base[part][1] - fp:+d})"
            far = " ".join(f"{b} {int(n)}" for b, n in zip(bins, dist))
            print(f"{name:18s} {part:17s} TP {tp:5d} FP {fp:5d}  FP by class: {top}{delta}\n"
                  f"{'':18s} {'':17s} FP by distance to the truth (m): {far}", flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
