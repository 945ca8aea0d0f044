"""Where the no-label hybrid's curb cells come from on 002: each source switched off in turn.

    .venv/bin/python tools/no_label_sources.py [--data ../shared/data] [--config configs/default.yaml]

The hybrid (`curbnet detect` without labels) runs over frames 00-49 in order, once as configured
and once per ablation: no curb memory (`memory_frames` 0), no band along the fits (`fit_band_m`
0), no column search (`features.across_rings` false), and all three off. Its curb cells within
30 m are scored against 002's sequence truth (`curbnet.truth.SequenceTruth`: a curb seen in any
frame is truth in every frame that sees its points; built over all 76 frames, as in tools/issue12_table.py), per part:
tuning (00-44), validation (45-49).
What a source adds is the difference to the run without it: true cells (TP) and false cells (FP),
the false ones split by their true class. The test frames (50-79) are never run here.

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


def ablations(cfg: DetectorConfig) -> dict[str, DetectorConfig]:
    """The configured detector and one config per source switched off."""
    no_cols = replace(cfg, features=replace(cfg.features, across_rings=False))
    return {"as configured": cfg,
            "no memory": replace(cfg, memory_frames=0),
            "no fit band": replace(cfg, fit_band_m=0.0),
            "no column search": no_cols,
            "none of the three": replace(no_cols, memory_frames=0, fit_band_m=0.0)}


def count(det: HybridDetector, frames: list) -> dict[str, tuple[int, int, dict[str, int]]]:
    """Per part: (TP, FP, FP cells per true class name) of the detector's curb against the sequence truth."""
    out = {k: [0, 0, {}] for k in PARTS}
    det.reset()
    for scan, seq_truth in frames:
        part = next(k for k, (a, b) in PARTS.items() if a <= int(scan.name) < b)
        near = scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)   # (H, W) bool
        curb = det.process(scan).curb & near
        fp = curb & ~seq_truth
        acc = out[part]
        acc[0] += int((curb & seq_truth).sum())
        acc[1] += int(fp.sum())
        for label, n in zip(*np.unique(scan.labels[fp], return_counts=True)):
            acc[2][NAMES[int(label)]] = acc[2].get(NAMES[int(label)], 0) + int(n)
    return {k: (a, b, c) for k, (a, b, c) in out.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=None, help="data root (default: $CURBNET_DATA or ../shared/data)")
    ap.add_argument("--config", type=Path, default=None, help="detector config YAML (default: the shipped defaults)")
    a = ap.parse_args(argv)
    seq_dir = (a.data or data_root()) / "pandaset" / "002"
    if not (seq_dir / "lidar").is_dir():
        print(f"no PandaSet 002 under {seq_dir}", file=sys.stderr)
        return 2
    cfg = config_mod.load(DetectorConfig, a.config)
    truth, kept = SequenceTruth(), []
    for scan in load_sequence(seq_dir):
        t = truth.add(scan)                         # the sequence truth gathers every frame's, as issue12_table's
        if int(scan.name) < 50:
            kept.append((scan, t))                  # the detector never runs on the test frames here
    frames = [(scan, truth.mark(scan, t)) for scan, t in kept]
    predictor = LabelPredictor.from_checkpoint()    # one CNN for every ablation (their CNN inputs agree)
    base = None
    for name, c in ablations(cfg).items():
        res = count(HybridDetector(c, predictor=predictor), frames)
        base = base or res
        for part, (tp, fp, cls) in res.items():
            top = ", ".join(f"{k} {v}" for k, v in sorted(cls.items(), key=lambda kv: -kv[1])[:3])
            delta = "" if res is base else f"   (source adds TP {base[part][0] - tp:+d}, FP {base[part][1] - fp:+d})"
            print(f"{name:18s} {part:17s} TP {tp:5d} FP {fp:5d}  FP by class: {top}{delta}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
