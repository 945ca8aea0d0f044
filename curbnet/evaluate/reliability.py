"""How far the CNN's calibrated curb score can be trusted on frames it never saw: a reliability
diagram and average precision per evaluation set (the sets of an EvaluateConfig).

    python -m curbnet.evaluate.reliability --config configs/evaluate_generalization.yaml [--out DIR]

writes DIR/reliability.png and DIR/reliability.json (per set: AP, ECE, cells, curb cells and the
bins). Cells scored: valid returns within max_range, as in the table. The calibration itself was
fitted on validation frames only (curbnet.model.calibrate); nothing here feeds back into it.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .. import config as config_mod
from ..io.atomic import atomic_path
from ..metrics import scored_cells
from .config import EvaluateConfig
from .datasets import datasets


def collect(cfg: EvaluateConfig, predictor) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per dataset name: (N,) calibrated curb probabilities and (N,) bool truth of its scored cells."""
    out = {}
    for ds in datasets(cfg):
        ps, ts = [], []
        for _, frames in ds["sequences"]:
            for scan, truth in frames():
                curb = truth if isinstance(truth, np.ndarray) else truth.curb
                scored = scored_cells(scan.xyz, scan.valid, cfg.max_range)
                _, p = predictor.predict(scan)
                ps.append(p[scored])
                ts.append(curb[scored])
        out[ds["name"]] = (np.concatenate(ps), np.concatenate(ts).astype(bool))
    return out


def report(cfg: EvaluateConfig, out_dir: str | Path, checkpoint: str | None = None) -> dict:
    """Reliability diagram and AP of the (calibrated) curb score on every set of `cfg`; writes out_dir."""
    import torch
    from ..model.calibrate import reliability, reliability_png
    from ..model.evaluate_cnn import average_precision
    from ..model.predict import LabelPredictor
    torch.set_num_threads(cfg.threads)
    pred = LabelPredictor.from_checkpoint(checkpoint or cfg.checkpoint or None)
    sets = collect(cfg, pred)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cal = pred.calibration
    png = reliability_png(out_dir / "reliability.png", sets,
                          f"curb score reliability on frames it never saw (Platt a={cal[0]:.2f}, b={cal[1]:.2f})")
    res = {name: {"ap": average_precision(p, t), "cells": int(p.size), "curb_cells": int(t.sum()), **reliability(p, t)}
           for name, (p, t) in sets.items()}
    with atomic_path(out_dir / "reliability.json") as tmp:
        tmp.write_text(json.dumps(res, indent=1))
    res["png"] = str(png)
    return res


def main(argv: list[str] | None = None) -> int:
    from ..errors import CurbnetInputError
    ap = argparse.ArgumentParser(description="reliability diagram and AP of the CNN's curb score on evaluation sets")
    ap.add_argument("--config", type=Path, default=None, help="evaluate config YAML (its data sets)")
    ap.add_argument("--checkpoint", default=None)
    ap.add_argument("--out", type=Path, default=None, help="folder (default: the config's out_dir)")
    a = ap.parse_args(argv)
    try:
        cfg = config_mod.load(EvaluateConfig, a.config)
        res = report(cfg, a.out or cfg.out_dir, a.checkpoint)
    except CurbnetInputError as exc:
        print(f"reliability: error: {exc}")
        return 2
    for name, r in res.items():
        if name != "png":
            print(f"{name:40s} AP {r['ap']:.3f}  ECE {r['ece']:.4f}  ({r['curb_cells']} curb of {r['cells']} cells)")
    print(res["png"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
