"""`curbnet evaluate` (or `python evaluate.py`): the paper's table on our data (curbnet.evaluate)."""
from __future__ import annotations

import argparse
from pathlib import Path

from .. import config as config_mod
from .args import positive_int


def add_parser(sub) -> None:
    p = sub.add_parser("evaluate", help="the paper's table on our data: baselines, ablations, drift, report")
    _arguments(p)
    p.set_defaults(func=run)


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None, help="CURBNET_DATA root, a sequence folder, or 'synthetic' (default: $CURBNET_DATA)")
    p.add_argument("--split", choices=("test", "all"), default=None, help="PandaSet frames: test (50-79, default) or all")
    p.add_argument("--config", type=Path, default=None, help="evaluate config YAML (configs/evaluate.yaml)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/evaluate)")
    p.add_argument("--sim-frames", type=positive_int, default=None, help="frames per synthetic sequence")
    p.add_argument("--no-report", action="store_true", help="table only, no report/")
    p.add_argument("--workers", type=int, default=0,
                   help="tasks (dataset x sequence x method group) at once in a local process pool (default 0: serial)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the tasks on an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (see README)")


def run(args: argparse.Namespace) -> int:
    from ..evaluate import EvaluateConfig
    from ..evaluate import run as evaluate
    cfg = config_mod.load(EvaluateConfig, args.config)
    over = {k: v for k, v in (("data", args.data), ("split", args.split), ("sim_frames", args.sim_frames),
                              ("out_dir", str(args.out) if args.out else None)) if v is not None}
    if args.no_report:
        over["report"] = False
    cfg = config_mod.from_dict(EvaluateConfig, {**config_mod.to_dict(cfg), **over}, "evaluate")
    res = evaluate(cfg, args.workers, args.scheduler)
    print(res["table"])
    print(f"\n{res['seconds']:.0f} s ({res['executor']}); table, results.json and config.yaml in {cfg.out_dir}"
          + (f", report in {res['report']}" if "report" in res else ""))
    return 0
