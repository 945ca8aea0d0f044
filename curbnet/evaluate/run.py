"""`curbnet evaluate` / `python evaluate.py`: the paper's table measured on our data, baselines,
ablations, drift and smoothness, and a markdown + PNG report.

`run(cfg, workers, scheduler) -> results dict` splits the work into independent tasks, one per
(dataset, sequence, method group), on a `concurrent.futures` executor (curbnet.fleet: serial by
default, a local process pool, or a Dask cluster). Within a task the group's methods run on the
same scans in lockstep, each detector keeping its own state, and are scored against the same
truth: `curbnet.truth.curb_truth` on PandaSet, `SimTruth.curb` (and the true curb lines, for drift)
on synthetic sequences. The CNN runs once per scan and is shared by the learned-only, hybrid and
ablation rows (one group; each row is charged its time). The tallies of a method are merged over
the sequences in order, so the numbers are the same whichever executor ran the tasks. Synthetic
sequences are rendered once (as tasks too) into a cache folder that every task reads. Default data:
the PandaSet 002 test frames (50-79) if $CURBNET_DATA/pandaset/002 exists, and always a synthetic
set of seeds the CNN never trained on.
"""
from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import config as config_mod
from ..errors import CurbnetInputError
from ..fleet import describe_executor, error_line, make_executor, run_tasks
from ..io.atomic import atomic_path
from ..metrics import scored_cells
from .config import EvaluateConfig
from .datasets import RecordedFrames, SimulatedFrames, datasets
from .figures import figure_frame, figure_out
from .methods import CNN_METHODS, VOXEL3D, build_methods, method_groups, method_status, runnable
from .report import write_report
from .table import Tally, generalization_table, jsonable, score_frame, format_table, summarize

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EvalTask:
    """The methods of one group on one sequence (what a worker needs; picklable)."""

    cfg: EvaluateConfig
    dataset: str
    sequence: str
    frames: object              # a frame source of curbnet.evaluate.datasets: yields (Scan, truth)
    lines: bool                 # the truth has curb lines (drift is scored)
    group: tuple[str, ...]      # methods run in lockstep (curbnet.evaluate.methods.GROUPS)
    figure: bool                # keep the hybrid's / seed's results for the report's figures
    threads: int                # torch threads in the worker


def evaluate_task(task: EvalTask) -> dict:
    """Run the group over the sequence: {"tallies": {method: Tally}, "figure": [per frame figure_out]}."""
    cfg = task.cfg
    dets, shared = build_methods(cfg, task.group, task.threads)
    tallies = {m: Tally() for m in list(dets) + (["hybrid_no_tracking"] if "hybrid" in dets and "hybrid_no_tracking" in cfg.methods else [])}
    fig = []
    for scan, truth in task.frames():
        curb_truth = truth if isinstance(truth, np.ndarray) else truth.curb      # (H, W) bool
        scored = scored_cells(scan.xyz, scan.valid, cfg.max_range)
        frame_out = {}
        for m, d in dets.items():
            r = d.process(scan)
            if m in CNN_METHODS:
                r.timings["cnn"] = shared.ms      # each CNN row pays for the CNN once
            score_frame(tallies[m], r, scan, truth, curb_truth, scored, task.lines, m not in ("learned",) + VOXEL3D)
            if m == "hybrid" and "hybrid_no_tracking" in tallies:
                score_frame(tallies["hybrid_no_tracking"], r, scan, truth, curb_truth, scored, task.lines, False)
            frame_out[m] = r
        if task.figure:
            fig.append(figure_out(frame_out))
    for t in tallies.values():
        t.prev = None                             # the sequence ends here
    return {"tallies": tallies, "figure": fig}


def render_task(source: SimulatedFrames, path: str) -> str:
    """Render a synthetic sequence into `path` (written whole) unless it is there already."""
    if not (Path(path) / "poses.json").is_file():
        from .. import sim
        sim.write_sequence(path, source.scenario, source.frames, source.seed)
    return path


def _render(ex, cfg: EvaluateConfig, dss: list[dict]) -> None:
    """Synthetic sequences -> rendered once into the cache, read from there by every task."""
    if cfg.sim_cache == "memory":
        return
    cache = Path(cfg.sim_cache or Path(cfg.out_dir) / "sim_cache")
    jobs = [(ds, i, src, str(cache / src.cache_name())) for ds in dss
            for i, (_, src) in enumerate(ds["sequences"]) if isinstance(src, SimulatedFrames)]
    done = run_tasks(ex, _render_job, [(src, path) for _, _, src, path in jobs], lambda t, exc: exc,
                     progress="render synthetic" if cfg.progress else "")
    for (ds, i, src, path), got in zip(jobs, done):
        if isinstance(got, BaseException):
            raise CurbnetInputError(path, f"rendering {src.scenario} seed {src.seed} failed ({error_line(got)})")
        ds["sequences"][i] = (ds["sequences"][i][0], RecordedFrames(path, None, cfg.max_range))


def _render_job(job: tuple) -> str:
    return render_task(*job)


def run(cfg: EvaluateConfig, workers: int = 0, scheduler: str | None = None) -> dict:
    """Evaluate every configured method on every dataset; writes out_dir (table, results, report).

    workers / scheduler choose the executor (curbnet.fleet.make_executor); the numbers do not
    depend on it (only the timings do).
    """
    out_dir = Path(cfg.out_dir)
    t_start = time.perf_counter()
    status = method_status(cfg)
    groups = method_groups(runnable(cfg, status))
    dss = datasets(cfg)
    results: dict = {"datasets": {}, "status": status, "config": config_mod.to_dict(cfg)}
    threads = cfg.threads if not (workers or scheduler) else 1    # one core per task in a pool
    with make_executor(workers, scheduler, ["curbnet.evaluate.run", "curbnet.evaluate.methods", "curbnet.hybrid"]) as ex:
        _render(ex, cfg, dss)
        tasks = [EvalTask(cfg, ds["name"], seq_name, frames, ds["lines"], g, j == 0 and cfg.report, threads)
                 for ds in dss for j, (seq_name, frames) in enumerate(ds["sequences"]) for g in groups]
        done = run_tasks(ex, evaluate_task, tasks, lambda t, exc: exc, progress="evaluate" if cfg.progress else "")
    for t, got in zip(tasks, done):
        if isinstance(got, BaseException):
            raise CurbnetInputError(f"{t.dataset} / {t.sequence}", f"evaluating {', '.join(t.group)} failed: {error_line(got)}")
    order = runnable(cfg, status)                              # tallies in the configured order, as one pass gave
    if "hybrid" in order and "hybrid_no_tracking" in cfg.methods:
        order.append("hybrid_no_tracking")
    figs: dict = {}
    for ds in dss:
        mine = [(t, got) for t, got in zip(tasks, done) if t.dataset == ds["name"]]
        tallies = {m: Tally() for m in order}
        for _, got in mine:                                    # sequence order: tasks were made in it
            for m, tally in got["tallies"].items():
                tallies[m].merge(tally)
        results["datasets"][ds["name"]] = {"describe": ds["describe"], "lines": ds["lines"],
                                           "methods": {m: summarize(t, ds["lines"]) for m, t in tallies.items()}}
        if cfg.report and ds["sequences"]:
            figs[ds["name"]] = _figure(ds, [got["figure"] for t, got in mine if t.figure])
    results["seconds"] = time.perf_counter() - t_start
    results["executor"] = describe_executor(workers, scheduler)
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


def _figure(ds: dict, outs: list[list[dict]]) -> dict:
    """The report's frames of a dataset's first sequence: its scans read again, the groups' results joined."""
    seq_name, frames = ds["sequences"][0]
    per_frame = [dict() for _ in range(max((len(o) for o in outs), default=0))]
    for o in outs:
        for k, keep in enumerate(o):
            per_frame[k].update(keep)
    fig = {"seq": seq_name, "frames": []}
    for k, (scan, truth) in enumerate(frames()):
        curb_truth = truth if isinstance(truth, np.ndarray) else truth.curb
        fig["frames"].append(figure_frame(scan, truth, curb_truth, per_frame[k] if k < len(per_frame) else {}))
    return fig


def demo_table(out_dir: str | Path) -> str:
    """A small synthetic evaluation (2 scenarios x 6 frames, report included) for `make demo`; the table text."""
    cfg = EvaluateConfig(data="synthetic", sim_scenarios=("straight", "curve"), sim_frames=6,
                         out_dir=str(out_dir), progress=False)
    return run(cfg)["table"]
