"""Scores per method (point and tolerance P/R/F1, ms per stage, drift, smoothness, jitter) and the
paper's table built from them."""
from __future__ import annotations

import numpy as np

from ..metrics import (DRIFT_X, ScoreBoard, curve_jitter, curve_xy, drift_summary, lateral_drift, stage_ms,
                       tangent_angle_change)
from .methods import METHODS, NO_LABEL, REPORTED, TRUE_LABEL, VOXEL3D

class Tally:
    """Per method: scores, timings, drift / smoothness / jitter samples, per side and curve kind."""

    def __init__(self):
        self.board = ScoreBoard()
        self.timings: list[dict] = []
        self.drift = {(s, k): [] for s in ("left", "right") for k in ("fit", "tracked")}    # lists of (X,) m
        self.tangent = {k: [] for k in ("fit", "tracked")}                                 # lists of (X-2,) deg/m
        self.jitter = {(s, k): [] for s in ("left", "right") for k in ("fit", "tracked")}   # lists of (X,) m
        self.prev = None                                                                    # (pose, curves) of the previous frame

    def merge(self, other: "Tally") -> None:
        """Append `other` (the next sequence's tally): the same numbers as one tally over both."""
        b, o = self.board, other.board
        b.counts += o.counts
        b.pred_near += o.pred_near
        b.truth_near += o.truth_near
        b.frames += o.frames
        self.timings += other.timings
        for mine, theirs in ((self.drift, other.drift), (self.tangent, other.tangent), (self.jitter, other.jitter)):
            for k, v in theirs.items():
                mine[k] += v

    def curves(self, r, tracking: bool) -> dict:
        nan = np.full(3, np.nan)
        out = {}
        for s in ("left", "right"):
            out[(s, "fit")] = np.asarray(getattr(r, s), float)
            out[(s, "tracked")] = np.asarray(getattr(r, f"{s}_tracked", nan), float) if tracking else nan
        return out


def score_frame(t: Tally, r, scan, truth, curb_truth, scored, lines: bool, tracking: bool) -> None:
    t.board.add(np.asarray(r.curb, bool), curb_truth, scan.xyz, scored)
    t.timings.append(dict(r.timings))
    cur = t.curves(r, tracking)
    if lines:
        for (s, k), coef in cur.items():
            t.drift[(s, k)].append(lateral_drift(coef, truth.segments(s)))
    for (s, k), coef in cur.items():
        if np.isfinite(coef).all():
            t.tangent[k].append(tangent_angle_change(curve_xy(coef)))
        if t.prev is not None:
            t.jitter[(s, k)].append(curve_jitter(coef, scan.pose, t.prev[1][(s, k)], t.prev[0]))
    t.prev = (np.asarray(scan.pose, float), cur)


def mean_along_x(v: list) -> list | None:
    """(X,) mean over frames of (X,) samples, NaN where no frame has one; None without any sample."""
    a = np.array(v) if v else np.full((0, DRIFT_X.size), np.nan)
    if not np.isfinite(a).any():
        return None
    n = np.isfinite(a).sum(0)
    return np.where(n > 0, np.nansum(a, 0) / np.maximum(n, 1), np.nan).tolist()


def summarize(t: Tally, lines: bool) -> dict:
    """Scores, median ms per stage, drift / smoothness / jitter of one method on one dataset."""
    s = {"scores": t.board.scores(), "ms": stage_ms(t.timings)}
    if lines:
        s["drift"] = {f"{side}_{k}": drift_summary(np.array(v) if v else np.full((0, DRIFT_X.size), np.nan))
                      for (side, k), v in t.drift.items()}
        s["drift_along_x"] = {f"{side}_{k}": mean_along_x(v) for (side, k), v in t.drift.items()}
    s["tangent_deg_per_m"] = {k: (float(np.mean([x.mean() for x in v])) if v else float("nan")) for k, v in t.tangent.items()}
    s["jitter_m"] = {f"{side}_{k}": drift_summary(np.array(v) if v else np.full((0, DRIFT_X.size), np.nan))
                     for (side, k), v in t.jitter.items()}
    s["jitter_along_x"] = {f"{side}_{k}": mean_along_x(v) for (side, k), v in t.jitter.items()}
    return s


def fmt(v, nd: int = 4) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def format_table(results: dict) -> str:
    """The paper's table, one block per dataset: measured columns, then the reported ones."""
    head = ["method", "precision", "recall", "F1", "P@0.15m", "R@0.15m", "ms/frame", "drift L mean/max m",
            "drift R mean/max m", f"precision ({REPORTED})", f"recall ({REPORTED})"]
    blocks = []
    for name, ds in results["datasets"].items():
        rows = []
        for m, (label, rp, rr) in METHODS.items():
            if m in ds["methods"]:
                s = ds["methods"][m]
                sc = s["scores"]
                dl = dr = "-"
                if ds["lines"]:
                    kind = "fit" if m in ("learned", "zhang2018", "wang2021", "sun2019", "hybrid_no_tracking") + VOXEL3D else "tracked"
                    dl = f"{fmt(s['drift'][f'left_{kind}']['mean'], 2)}/{fmt(s['drift'][f'left_{kind}']['max'], 2)}"
                    dr = f"{fmt(s['drift'][f'right_{kind}']['mean'], 2)}/{fmt(s['drift'][f'right_{kind}']['max'], 2)}"
                rows.append([label, fmt(sc["precision"]), fmt(sc["recall"]), fmt(sc["f1"]), fmt(sc["tol_p@0.15"]),
                             fmt(sc["tol_r@0.15"]), fmt(s["ms"]["total"], 1), dl, dr, fmt(rp), fmt(rr)])
            elif m in results["status"]:
                rows.append([label, results["status"][m]] + [""] * 7 + [fmt(rp), fmt(rr)])
            elif m in VOXEL3D:   # the paper's learned 3-D rows are always shown
                rows.append([label, "not run (not in methods)"] + [""] * 7 + [fmt(rp), fmt(rr)])
        blocks.append(f"{ds['describe']}\n" + markdown_table(head, rows))
    return "\n\n".join(blocks)


def markdown_table(head: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = lambda r: "| " + " | ".join(str(x).ljust(w) for x, w in zip(r, widths)) + " |"   # noqa: E731
    return "\n".join([line(head), "| " + " | ".join("-" * w for w in widths) + " |"] + [line(r) for r in rows])


def drift_cell(d: dict) -> str:
    return f"{fmt(d['mean'], 2)} / {fmt(d['max'], 2)} ({d['coverage']:.0%})"


def jsonable(v):
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    return v


RATIO_MIN = 0.9   # the no-label detector's F1 and tolerance P / R against the true-label one's (issue 11)


def generalization_table(results: dict) -> str:
    """Per dataset: the no-label detector's F1, P@0.15 m and R@0.15 m beside the true-label one's,
    and their ratios (each must reach RATIO_MIN); "" when the pair was not run."""
    rows = []
    keys = (("f1", "F1"), ("tol_p@0.15", "P@0.15m"), ("tol_r@0.15", "R@0.15m"))
    for name, ds in results["datasets"].items():
        ms = ds["methods"]
        if TRUE_LABEL not in ms or NO_LABEL not in ms:
            continue
        t, n = ms[TRUE_LABEL]["scores"], ms[NO_LABEL]["scores"]
        ratios = [n[k] / t[k] if t[k] and np.isfinite(t[k]) and np.isfinite(n[k]) else float("nan") for k, _ in keys]
        ok = all(np.isfinite(r) and r >= RATIO_MIN for r in ratios)
        rows.append([name] + [f"{fmt(t[k], 3)} / {fmt(n[k], 3)} ({fmt(r, 2)})" for (k, _), r in zip(keys, ratios)]
                    + ["yes" if ok else "no"])
    if not rows:
        return ""
    head = ["set"] + [f"{lab} true-label / no-label (ratio)" for _, lab in keys] + [f"all ratios >= {RATIO_MIN}"]
    return "no-label detector against the true-label one, same frames\n" + markdown_table(head, rows)
