"""Issue 12's table: the geometric detector on true labels, tuning data apart from data it never tuned on.

    .venv/bin/python tools/issue12_table.py [--data ../shared/data] [--config configs/default.yaml]
                                             [--frames 30] [--quick] [--json OUT.json]

Rows (thresholds were chosen on the TUNING rows only):
- PandaSet 002, frames 00-49 (train + validation: TUNING), 50-79 (test: NEVER TUNED ON), all 76 frames;
- the SemanticKITTI frame (never tuned on);
- simulated sequences: issue 4's level sequences (straight / curve seed 0, parked-cars 0-3, which
  the slow tests assert), tuning seeds (100, 101) and generalization seeds (>= 70000, and the
  `random` scenario, whose scene parameters are all drawn).
Columns: point precision / recall / F1 and tolerance precision / recall at 0.15 m within 30 m
(on 002 also `seq tolP`: the detections within 0.15 m of the truth of any frame of the part, in
the world frame; see `sequence_precision`; and rows against `curbnet.truth.SequenceTruth`, the
single-frame rule's curb points of all 76 frames gathered in the world frame, with `seen by then`:
the share of that truth which the frame or an earlier one showed, `SequenceTruth.mark(upto=)`)
(`curbnet.metrics.ScoreBoard`, truth by `curbnet.truth.curb_truth` on real data, exact on simulated);
on real data the side-frames that show a curb stretch (SIDE_MIN_POINTS truth points within 30 m on
one side, spanning SIDE_MIN_SPAN m in x) and the share of them with a fit on that side whose mean
lateral error over its support is at most 0.2 m; on simulated data issue 4's fit measure (the
side-frames whose curb is visible 0-20 m ahead: the share with a fit, and of those the share
within 0.15 m; a fit whose support lies wholly behind the ego is judged over its support).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from curbnet import config as config_mod  # noqa: E402
from curbnet.detector import CurbDetector, DetectorConfig  # noqa: E402
from curbnet.io import data_root, load_sequence  # noqa: E402
from curbnet.metrics import ScoreBoard, scored_cells  # noqa: E402
from curbnet.stages.registration import transform_points  # noqa: E402
from curbnet.truth import SequenceTruth, curb_truth  # noqa: E402

MAX_RANGE_M = 30.0
SIDE_MIN_POINTS, SIDE_MIN_SPAN = 20, 8.0      # issue 12's "curb stretch": truth points, m in x
LOOSE_MIN_POINTS, LOOSE_MIN_SPAN = 10, 4.0    # a looser stretch, reported beside it
FIT_TOL_M = 0.2                               # m, mean lateral error over the support
SIM_TOL_M = 0.15                              # m, issue 4's fit tolerance
SIM_SETS = {
    "issue-4 levels": [("straight", 0), ("curve", 0), ("parked-cars", 0), ("parked-cars", 1), ("parked-cars", 2),
                       ("parked-cars", 3)],
    "tuning seeds": [("straight", 100), ("curve", 100), ("curve", 101), ("parked-cars", 100), ("driveways", 100),
                     ("intersection", 100)],
    "generalization": [("straight", 70000), ("curve", 70000), ("curve", 70001), ("parked-cars", 70000),
                       ("parked-cars", 70001), ("driveways", 70000), ("driveways", 70001), ("intersection", 70000),
                       ("intersection", 70001), ("random", 70000), ("random", 70001), ("random", 70002)],
}


def side_frames(scan, truth: np.ndarray, r, max_lateral: float) -> list[dict]:
    """Per side with truth: its truth points, x span, whether it shows a stretch, and the fit's error.

    A side's truth points are those within 30 m with y > 0 (left) or y <= 0 (right) and |y| at
    most max_lateral (the ego road's curbs, as the fits); the fit's error is the mean |y_fit(x) - y|
    over the truth points inside its support (x range); NaN without a fit or without such points.
    """
    p = scan.xyz[truth & scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)].astype(np.float64)
    out = []
    for side, m in (("left", p[:, 1] > 0), ("right", p[:, 1] <= 0)):
        q = p[m & (np.abs(p[:, 1]) <= max_lateral)]
        if len(q) == 0:
            continue
        span = float(np.ptp(q[:, 0]))
        coef, sup = getattr(r, side), getattr(r, f"{side}_support")
        err = np.nan
        if np.isfinite(coef).all() and np.isfinite(sup).all():
            inside = (q[:, 0] >= sup[0]) & (q[:, 0] <= sup[1])
            if inside.any():
                err = float(np.mean(np.abs(np.polyval(coef, q[inside, 0]) - q[inside, 1])))
        out.append({"side": side, "points": len(q), "span": span, "fit": bool(np.isfinite(coef).all()), "err": err})
    return out


def sequence_precision(truth: list[np.ndarray], pred: list[np.ndarray], tol: float = 0.15) -> float:
    """Share of the detections (world frame, from the poses) within tol (m, XY) of a truth point of
    *any* frame of the part: the truth rule marks a curb only where a ring shows a clean
    road-to-raised transition with both windows filled, so a curb seen past a parked car in one
    frame is truth only in the frames that see it clearly. Lists of (N, 3) m per frame."""
    t, p = np.concatenate(truth), np.concatenate(pred)
    if len(p) == 0 or len(t) == 0:
        return float("nan")
    return float(np.mean(cKDTree(t[:, :2]).query(p[:, :2])[0] <= tol))


def fit_share(sides: list[dict], n_min: int, span_min: float) -> tuple[int, int, float]:
    """(stretches, of them fitted within FIT_TOL_M, mean error of the fitted ones)."""
    sel = [s for s in sides if s["points"] >= n_min and s["span"] >= span_min]
    ok = [s for s in sel if s["fit"] and s["err"] <= FIT_TOL_M]
    errs = [s["err"] for s in sel if s["fit"] and np.isfinite(s["err"])]
    return len(sel), len(ok), float(np.mean(errs)) if errs else float("nan")


def real_rows(cfg: DetectorConfig, data: Path) -> list[dict]:
    """PandaSet 002 (00-49, 50-79, all) and the SemanticKITTI frame."""
    rows = []
    seq_dir = data / "pandaset" / "002"
    if (seq_dir / "lidar").is_dir():
        det = CurbDetector(cfg)
        parts = ("00-49 (tuning)", "50-79 (test)", "all 76")
        boards = {k: ScoreBoard() for k in parts}
        seq_boards = {k: ScoreBoard() for k in parts}         # against the sequence truth
        sides = {k: [] for k in parts}
        seq_sides = {k: [] for k in parts}
        ms = []
        world = {k: ([], []) for k in parts}                   # world-frame truth and detections per part
        seq_truth, kept = SequenceTruth(), []
        for scan in load_sequence(seq_dir):
            truth = seq_truth.add(scan)
            r = det.process(scan)
            ms.append(sum(v for k, v in r.timings.items() if k != "registration"))
            part = "00-49 (tuning)" if int(scan.name) < 50 else "50-79 (test)"
            cells = scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)
            kept.append((scan, truth, r, part))
            for k in (part, "all 76"):
                boards[k].add(r.curb, truth, scan.xyz, cells)
                sides[k] += side_frames(scan, truth, r, cfg.fitting.max_lateral)
                for lst, m in zip(world[k], (truth & cells, r.curb & cells)):
                    lst.append(transform_points(scan.pose, scan.xyz[m].astype(np.float64)))
        causal = {k: [0, 0] for k in parts}                    # sequence truth points, of them seen by then
        for i, (scan, truth, r, part) in enumerate(kept):      # the sequence truth needs every frame first
            st, cells = seq_truth.mark(scan, truth), scored_cells(scan.xyz, scan.valid, MAX_RANGE_M)
            seen = seq_truth.mark(scan, truth, upto=i + 1) & st & cells
            for k in (part, "all 76"):
                seq_boards[k].add(r.curb, st, scan.xyz, cells)
                seq_sides[k] += side_frames(scan, st, r, cfg.fitting.max_lateral)
                causal[k][0] += int((st & cells).sum())
                causal[k][1] += int(seen.sum())
        for k, b in boards.items():
            rows.append({"data": f"PandaSet 002 {k}", **b.scores(), "sides": sides[k], "ms": float(np.median(ms)),
                         "seq_tol_precision": sequence_precision(*world[k])})
        for k, b in seq_boards.items():
            rows.append({"data": f"PandaSet 002 {k}, sequence truth", **b.scores(), "sides": seq_sides[k],
                         "causal_share": causal[k][1] / max(causal[k][0], 1)})
    kitti = data / "semantickitti"
    if (kitti / "000000.bin").is_file():
        from curbnet.io.kitti import read_kitti
        scan = read_kitti(kitti / "000000.bin", kitti / "000000.label")
        truth = curb_truth(scan)
        r = CurbDetector(cfg).process(scan)
        b = ScoreBoard()
        b.add(r.curb, truth, scan.xyz, scored_cells(scan.xyz, scan.valid, MAX_RANGE_M))
        rows.append({"data": "SemanticKITTI 000000 (never tuned)", **b.scores(),
                     "sides": side_frames(scan, truth, r, cfg.fitting.max_lateral)})
    return rows


def _visible(scan, truth, line: np.ndarray) -> bool:
    """The side's curb is visible 0-20 m ahead (tests/test_detector.py `_visible`): >= 20 truth
    cells within 0.3 m of its line, spanning >= 5 m in x."""
    m = (line[:, 0] >= 0) & (line[:, 0] <= 20)
    xy = scan.xyz[truth.curb][:, :2].astype(np.float64)
    if m.sum() < 10 or len(xy) == 0:
        return False
    near = xy[cKDTree(line[m]).query(xy)[0] < 0.3]
    return len(near) >= 20 and np.ptp(near[:, 0]) >= 5.0


def sim_fit_error(coef: np.ndarray, support: np.ndarray, line: np.ndarray) -> float:
    """Max |y error| (m) over 0-20 m ahead (over the support when it lies wholly behind); inf: no fit."""
    if not np.isfinite(coef).all():
        return np.inf
    lo, hi = (support[0], support[1]) if np.isfinite(support).all() and support[1] < 0 else (0.0, 20.0)
    m = (line[:, 0] >= lo) & (line[:, 0] <= hi)
    if m.sum() < 2:
        return np.inf
    return float(np.abs(np.polyval(coef, line[m, 0]) - line[m, 1]).max())


def sim_row(cfg: DetectorConfig, scenario: str, seed: int, frames: int) -> dict:
    from curbnet import sim
    det, b = CurbDetector(cfg), ScoreBoard()
    errs, tracked = [], []
    for scan, truth in sim.simulate(scenario, frames, seed):
        r = det.process(scan)
        b.add(r.curb, truth.curb, scan.xyz, scored_cells(scan.xyz, scan.valid, MAX_RANGE_M))
        for side in ("left", "right"):
            line = getattr(truth, side)
            if len(line) >= 10 and _visible(scan, truth, line):
                errs.append(sim_fit_error(getattr(r, side), getattr(r, f"{side}_support"), line))
                tracked.append(sim_fit_error(getattr(r, f"{side}_tracked"), np.full(2, np.nan), line))
    e, t = np.array(errs), np.array(tracked)
    fe, ft = np.isfinite(e), np.isfinite(t)
    return {"data": f"{scenario} seed {seed}", **b.scores(), "side_frames": int(e.size),
            "fit_rate": float(fe.mean()) if e.size else float("nan"),
            "within": float(np.mean(e[fe] <= SIM_TOL_M)) if fe.any() else float("nan"),
            "track_rate": float(ft.mean()) if t.size else float("nan"),
            "track_within": float(np.mean(t[ft] <= SIM_TOL_M)) if ft.any() else float("nan")}


def fmt(v, nd=3) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def print_table(real: list[dict], sims: dict[str, list[dict]]) -> None:
    print("Real data, true labels (point P / R / F1, tolerance P / R at 0.15 m, within 30 m)")
    print(f"{'data':40s} {'P':>6s} {'R':>6s} {'F1':>6s} {'tolP':>6s} {'tolR':>6s} {'truth':>6s} {'pred':>6s}  "
          f"stretch >= {SIDE_MIN_POINTS} pts / {SIDE_MIN_SPAN:.0f} m: fitted <= {FIT_TOL_M} m   "
          f"(>= {LOOSE_MIN_POINTS} / {LOOSE_MIN_SPAN:.0f} m)")
    for r in real:
        n, ok, mean = fit_share(r["sides"], SIDE_MIN_POINTS, SIDE_MIN_SPAN)
        nl, okl, meanl = fit_share(r["sides"], LOOSE_MIN_POINTS, LOOSE_MIN_SPAN)
        print(f"{r['data']:40s} {fmt(r['precision']):>6s} {fmt(r['recall']):>6s} {fmt(r['f1']):>6s} "
              f"{fmt(r['tol_precision']):>6s} {fmt(r['tol_recall']):>6s} {r['truth_points']:>6d} {r['pred_points']:>6d}  "
              f"{ok}/{n} (mean err {fmt(mean, 2)} m)   ({okl}/{nl}, {fmt(meanl, 2)} m)"
              + (f"   seq tolP {fmt(r['seq_tol_precision'])}" if "seq_tol_precision" in r else "")
              + (f"   seen by then {fmt(r['causal_share'])}" if "causal_share" in r else ""))
    ms = [r["ms"] for r in real if "ms" in r]
    if ms:
        print(f"median geometric ms/frame on 002 (registration excluded, 1 process, shared machine): {ms[0]:.1f}")
    for name, rows in sims.items():
        print(f"\nSimulated, {name} (fits: issue 4's measure over visible side-frames)")
        print(f"{'data':28s} {'P':>6s} {'R':>6s} {'F1':>6s} {'tolP':>6s} {'tolR':>6s} {'sides':>6s} {'fit':>6s} "
              f"{'within':>7s} {'track':>6s} {'within':>7s}")
        for r in rows:
            print(f"{r['data']:28s} {fmt(r['precision']):>6s} {fmt(r['recall']):>6s} {fmt(r['f1']):>6s} "
                  f"{fmt(r['tol_precision']):>6s} {fmt(r['tol_recall']):>6s} {r['side_frames']:>6d} {fmt(r['fit_rate']):>6s} "
                  f"{fmt(r['within']):>7s} {fmt(r['track_rate']):>6s} {fmt(r['track_within']):>7s}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=None, help="data root (default $CURBNET_DATA or ../shared/data)")
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "default.yaml")
    ap.add_argument("--frames", type=int, default=30, help="frames per simulated sequence (intersection: 1.5x)")
    ap.add_argument("--quick", action="store_true", help="real data and issue 4's level sequences only")
    ap.add_argument("--json", type=Path, default=None, help="also write every number here")
    a = ap.parse_args(argv)
    cfg = config_mod.load(DetectorConfig, a.config)
    t0 = time.perf_counter()
    real = real_rows(cfg, a.data or data_root())
    sims = {}
    for name, seqs in SIM_SETS.items():
        if a.quick and name != "issue-4 levels":
            continue
        sims[name] = [sim_row(cfg, sc, seed, int(a.frames * (1.5 if sc == "intersection" else 1))) for sc, seed in seqs]
    print_table(real, sims)
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    if a.json:
        a.json.write_text(json.dumps({"real": real, "sim": sims}, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
