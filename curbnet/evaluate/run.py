"""`curbnet evaluate` / `python evaluate.py`: the paper's table measured on our data, baselines,
ablations, drift and smoothness, and a markdown + PNG report.

`run(cfg) -> results dict` runs every method on the same scans in lockstep (one pass over the
data, each detector keeping its own state) and scores them against the same truth:
`curbnet.truth.curb_truth` on PandaSet, `SimTruth.curb` (and the true curb lines, for drift) on
synthetic sequences. The CNN runs once per scan and is shared by the learned-only, hybrid and
ablation rows (each is charged its time). Default data: the PandaSet 002 test frames (50-79) if
$CURBNET_DATA/pandaset/002 exists, and always a synthetic set of seeds the CNN never trained on.
"""
from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import config as config_mod
from ..io.atomic import atomic_path
from .config import EvaluateConfig
from .datasets import datasets
from .figures import figure_frame
from .methods import CNN_METHODS, VOXEL3D, build_methods
from .report import write_report
from .table import Tally, generalization_table, jsonable, score_frame, format_table, summarize

log = logging.getLogger(__name__)


def run(cfg: EvaluateConfig) -> dict:
    """Evaluate every configured method on every dataset; writes out_dir (table, results, report)."""
    out_dir = Path(cfg.out_dir)
    t_start = time.perf_counter()
    dets, status, shared = build_methods(cfg)
    results: dict = {"datasets": {}, "status": status, "config": config_mod.to_dict(cfg)}
    figs: dict = {}
    for ds in datasets(cfg):
        tallies = {m: Tally() for m in list(dets) + (["hybrid_no_tracking"] if "hybrid" in dets and "hybrid_no_tracking" in cfg.methods else [])}
        fig = figs.setdefault(ds["name"], {"seq": None, "frames": []})
        bar = tqdm(total=ds["frames"] * max(len(dets), 1), desc=f"evaluate {ds['name']}", unit="run", disable=not cfg.progress)
        for seq_name, frames in ds["sequences"]:
            for d in dets.values():
                d.reset()
            for t in tallies.values():
                t.prev = None
            for scan, truth in frames():
                curb_truth = truth if isinstance(truth, np.ndarray) else truth.curb      # (H, W) bool
                scored = scan.valid & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) <= cfg.max_range)
                frame_out = {}
                for m, d in dets.items():
                    r = d.process(scan)
                    if m in CNN_METHODS:
                        r.timings["cnn"] = shared.ms      # each CNN row pays for the CNN once
                    score_frame(tallies[m], r, scan, truth, curb_truth, scored, ds["lines"], m not in ("learned",) + VOXEL3D)
                    if m == "hybrid" and "hybrid_no_tracking" in tallies:
                        score_frame(tallies["hybrid_no_tracking"], r, scan, truth, curb_truth, scored, ds["lines"], False)
                    frame_out[m] = r
                    bar.update(1)
                if fig["seq"] in (None, seq_name):
                    fig["seq"] = seq_name
                    fig["frames"].append(figure_frame(scan, truth, curb_truth, frame_out))
        bar.close()
        results["datasets"][ds["name"]] = {"describe": ds["describe"], "lines": ds["lines"],
                                           "methods": {m: summarize(t, ds["lines"]) for m, t in tallies.items()}}
    results["seconds"] = time.perf_counter() - t_start
    table = format_table(results)
    ratios = generalization_table(results)
    if ratios:
        table += "\n\n" + ratios
    results["table"] = table
    out_dir.mkdir(parents=True, exist_ok=True)
    config_mod.save(cfg, out_dir / "config.yaml")
    with atomic_path(out_dir / "table.txt") as tmp:
        tmp.write_text(table + "\n")
    if cfg.report:
        results["report"] = str(write_report(out_dir / "report", results, figs))
    results["seconds"] = time.perf_counter() - t_start
    with atomic_path(out_dir / "results.json") as tmp:
        tmp.write_text(json.dumps(jsonable(results), indent=1))
    return results


def demo_table(out_dir: str | Path) -> str:
    """A small synthetic evaluation (2 scenarios x 6 frames, report included) for `make demo`; the table text."""
    cfg = EvaluateConfig(data="synthetic", sim_scenarios=("straight", "curve"), sim_frames=6,
                         out_dir=str(out_dir), progress=False)
    return run(cfg)["table"]
