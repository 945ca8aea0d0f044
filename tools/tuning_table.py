"""The tuning data's numbers, the only ones an option may be chosen on (docs/results.md, Generalization).

    .venv/bin/python tools/tuning_table.py [--modes none,model] [--sensors pandar64,hdl64]
        [--set features.back_edge_m=12 ...] [--checkpoint RANGENET.pt] [--no-real] [--workers 2]

Point F1 (and tolerance P / R at 0.15 m, within 30 m) of the detector on:
- the simulated tuning streets per sensor: the six scenarios (straight, curve, parked-cars,
  driveways, parked-driveways, intersection) with seeds 100, 101 and 102, 20 frames each (the
  intersection 30), scored against their exact truth, and the mean F1 of the 18 (`--variation
  train`: the same streets with the domain-randomized parameters the CNN trained on, curbs 4-25 cm,
  mounts 1.5-2.2 m, crowns, cross-slopes, tilts);
- PandaSet 002 frames 00-44 (tuning) and 45-49 (validation) against the sequence truth
  (`curbnet.truth.SequenceTruth`, gathered over all 76 frames as in tools/issue12_table.py; the
  detector runs over 00-49 in order and never on the test frames 50-79).

Modes as `curbnet detect --labels`: gt (true classes), none (the ground model, no network), model
(the hybrid, on the shipped network or `--checkpoint`'s). `--set key=value` overrides the detector config (dotted keys, YAML values), so an
option is measured against the shipped defaults in one command each. Tasks (one per street and
sensor, and one for 002; each gives every mode's detector the same scans, read or simulated once)
run on a process pool; every number is the same for any --workers. Seeds are fixed: two runs print
the same table.
"""
from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curbnet import config as config_mod  # noqa: E402
from curbnet.detector import DetectorConfig  # noqa: E402
from curbnet.metrics import ScoreBoard, scored_cells  # noqa: E402

MAX_RANGE_M = 30.0
SCENARIOS = ("straight", "curve", "parked-cars", "driveways", "parked-driveways", "intersection")
STREETS = [(sc, seed) for sc in SCENARIOS for seed in (100, 101, 102)]
FRAMES = 20                       # per street; the intersection 1.5 x (its crossing comes late)
REAL_PARTS = {"002 00-44": (0, 45), "002 45-49": (45, 50)}


def detector_config(base: Path | None, sets: list[str]) -> DetectorConfig:
    """The detector config from `base` (None: the defaults) with dotted key=value overrides."""
    data = config_mod.to_dict(config_mod.load(DetectorConfig, base))
    for item in sets:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"tuning_table: --set {item!r}: expected key=value")
        node, parts = data, key.split(".")
        for p in parts[:-1]:
            if not isinstance(node.get(p), dict):
                raise SystemExit(f"tuning_table: --set {item!r}: no section {p!r}")
            node = node[p]
        if parts[-1] not in node:
            raise SystemExit(f"tuning_table: --set {item!r}: no key {parts[-1]!r}")
        node[parts[-1]] = yaml.safe_load(value)
    from curbnet.errors import CurbnetInputError
    try:
        return config_mod.from_dict(DetectorConfig, data, "--set")
    except CurbnetInputError as err:
        raise SystemExit(f"tuning_table: {err}") from None


def make(mode: str, cfg: DetectorConfig, checkpoint: str | None = None):
    """The mode's detector on one thread (a pool's worker); checkpoint: the hybrid's network (None: shipped)."""
    from curbnet.runner import make_detector
    return make_detector(mode, cfg, None if checkpoint is None else Path(checkpoint), 1)


def sim_task(job: tuple) -> dict[str, dict]:
    """One street and sensor, every mode: the scores over its frames per mode. Each scan is
    simulated once and given to every mode's detector (simulating was half the work)."""
    cfg, modes, sensor, scenario, seed, variation, checkpoint = job
    from curbnet import sim
    dets = {m: make(m, cfg, checkpoint) for m in modes}
    boards = {m: ScoreBoard() for m in modes}
    frames = int(FRAMES * (1.5 if scenario == "intersection" else 1))
    for scan, truth in sim.simulate(scenario, frames, seed, sensor=sensor, variation=variation):
        cells = scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)
        for m in modes:
            boards[m].add(dets[m].process(scan).curb, truth.curb, scan.xyz, cells)
    return {m: b.scores() for m, b in boards.items()}


def real_task(job: tuple) -> dict[str, dict[str, dict]]:
    """002 frames 00-49 in order, every mode: the scores per mode and part against the sequence
    truth. The sequence is read and its truth gathered once (22 s here), for every mode's detector."""
    cfg, modes, data, checkpoint = job
    from curbnet.io import load_sequence
    from curbnet.truth import SequenceTruth
    truth, kept = SequenceTruth(), []
    for scan in load_sequence(data):
        t = truth.add(scan)                      # every frame's truth is gathered, the test frames' too...
        if int(scan.name) < 50:
            kept.append((scan, t))               # ...but the detector never runs on them here
    dets = {m: make(m, cfg, checkpoint) for m in modes}
    boards = {m: {k: ScoreBoard() for k in REAL_PARTS} for m in modes}
    for scan, t in kept:
        part = next(k for k, (a, b) in REAL_PARTS.items() if a <= int(scan.name) < b)
        marked, cells = truth.mark(scan, t), scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)
        for m in modes:
            boards[m][part].add(dets[m].process(scan).curb, marked, scan.xyz, cells)
    return {m: {k: b.scores() for k, b in parts.items()} for m, parts in boards.items()}


def cell(s: dict) -> str:
    return f"{s['f1']:.4f} ({s['tol_precision']:.3f} / {s['tol_recall']:.3f})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--modes", default="none,model", help="comma-separated: gt, none, model")
    ap.add_argument("--sensors", default="pandar64,hdl64", help="comma-separated simulated sensors ('' for none)")
    ap.add_argument("--config", type=Path, default=None, help="detector config YAML (default: the shipped defaults)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override, e.g. features.back_edge_m=12")
    ap.add_argument("--variation", default="default", choices=("default", "train", "patched"),
                    help="the simulated streets' parameter ranges (curbnet.sim.scenarios; 'train' is the "
                         "domain-randomized one the CNN trained on; 'unseen' belongs to the generalization set)")
    ap.add_argument("--checkpoint", default=None, help="RangeNet checkpoint of the model mode (default: the shipped one)")
    ap.add_argument("--no-real", action="store_true", help="skip PandaSet 002")
    ap.add_argument("--data", type=Path, default=None, help="data root (default: $CURBNET_DATA or ../shared/data)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    from curbnet.io import data_root
    cfg = detector_config(a.config, a.set)
    modes = [m for m in a.modes.split(",") if m]
    sensors = [s for s in a.sensors.split(",") if s]
    seq_dir = (a.data or data_root()) / "pandaset" / "002"
    real = not a.no_real and (seq_dir / "lidar").is_dir()
    if not a.no_real and not real:
        print(f"tuning_table: no PandaSet 002 under {seq_dir}; simulated streets only", file=sys.stderr)
    sim_jobs = [(cfg, tuple(modes), s, sc, seed, a.variation, a.checkpoint) for s in sensors for sc, seed in STREETS]
    with ProcessPoolExecutor(max(1, a.workers)) as ex:
        real_done = ex.submit(real_task, (cfg, tuple(modes), str(seq_dir), a.checkpoint)) if real else None   # the longest first
        sim_res = {(m, *job[2:5]): got[m] for job, got in zip(sim_jobs, ex.map(sim_task, sim_jobs))
                   for m in modes}                                  # (mode, sensor, street, seed)
        real_res = real_done.result() if real else {}                # mode -> part -> scores
    print(f"overrides: {' '.join(a.set) or '(none: the shipped defaults)'}; simulated variation {a.variation!r}"
          + (f"; network {a.checkpoint}" if a.checkpoint else ""))
    print("F1 (tolP / tolR at 0.15 m), within 30 m")
    for s in sensors:
        print(f"\n{s}: {'street':22s} " + "  ".join(f"{m:>26s}" for m in modes))
        for sc, seed in STREETS:
            row = [sim_res[m, s, sc, seed] for m in modes]
            print(f"{'':{len(s) + 2}s}{sc + ' ' + str(seed):22s} " + "  ".join(f"{cell(r):>26s}" for r in row))
        means = [np.mean([sim_res[m, s, sc, seed]["f1"] for sc, seed in STREETS]) for m in modes]
        print(f"{'':{len(s) + 2}s}{'mean F1':22s} " + "  ".join(f"{v:>26.4f}" for v in means))
    if real:
        print(f"\nPandaSet 002, sequence truth: {'part':10s} " + "  ".join(f"{m:>26s}" for m in modes))
        for part in REAL_PARTS:
            print(f"{'':30s}{part:10s} " + "  ".join(f"{cell(real_res[m][part]):>26s}" for m in modes))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
