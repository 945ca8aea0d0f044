"""Calibration of RangeNet's curb score, and how reliable it is on frames it never saw.

The hybrid uses the curb score as evidence (fit weights, relaxed limits where it is confident),
so "0.9" must mean "nine in ten such cells are curb". A network trained with a positive weight
on a rare class is not calibrated; Platt scaling fixes it without changing the ranking:

    p = sigmoid(a * z + b)          z the curb logit; a > 0, b fitted by maximum likelihood

on validation cells only (PandaSet 002 frames 45-49 and synthetic validation streets; never a
frame that is scored). The result goes into the checkpoint (`calibration`), which
`LabelPredictor` applies. `reliability` / `reliability_png` and `average_precision` report the
calibration and ranking on other frames.

    python -m curbnet.model.calibrate CHECKPOINT --out CALIBRATED.pt [--pandaset DIR --frames 45-49]
"""
from __future__ import annotations

import argparse
import logging
from pathlib import Path
from typing import Iterable

import numpy as np

from ..errors import CurbnetInputError
from ..metrics import scored_cells
from .evaluate_cnn import average_precision

log = logging.getLogger(__name__)
MAX_RANGE_M = 30.0          # m, horizontal: the cells calibrated and reported (the curb truth's range)


def curb_logits(predictor, frames: Iterable, max_range: float = MAX_RANGE_M) -> tuple[np.ndarray, np.ndarray]:
    """Raw curb logits and curb truth of the valid cells within max_range of every (scan, truth) frame.

    truth : (H, W) bool, or anything with `.curb`. Returns (N,) float32 logits and (N,) bool truth.
    """
    zs, ts = [], []
    for scan, truth in frames:
        curb = truth if isinstance(truth, np.ndarray) else truth.curb
        hwk, r0 = predictor.logits_of(scan)
        near = scored_cells(scan.xyz, scan.valid, max_range)   # (H, W) bool
        run = near[r0:]
        zs.append(hwk[..., -1].numpy()[run])
        ts.append(curb[r0:][run])
    if not zs:
        raise CurbnetInputError("calibration", "no frames to calibrate on")
    return np.concatenate(zs).astype(np.float32), np.concatenate(ts).astype(bool)


def fit_platt(z: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """(a, b) maximising the likelihood of truth t under sigmoid(a z + b) (Platt's smoothed targets).

    z : (N,) logits; t : (N,) bool. Raises CurbnetInputError without both classes.
    """
    from scipy.optimize import minimize
    n_pos, n_neg = int(t.sum()), int((~t).sum())
    if n_pos == 0 or n_neg == 0:
        raise CurbnetInputError("calibration", f"needs curb and non-curb cells ({n_pos} / {n_neg})")
    # Platt (1999): targets (n+ + 1) / (n+ + 2) and 1 / (n- + 2) keep the fit off the 0 / 1 asymptotes
    y = np.where(t, (n_pos + 1.0) / (n_pos + 2.0), 1.0 / (n_neg + 2.0))
    z = z.astype(np.float64)

    def nll(ab):
        u = ab[0] * z + ab[1]
        # -[y log s(u) + (1 - y) log(1 - s(u))] = log(1 + e^u) - y u
        f = np.logaddexp(0.0, u) - y * u
        s = 1.0 / (1.0 + np.exp(-u))
        g = s - y
        return f.mean(), np.array([(g * z).mean(), g.mean()])

    res = minimize(nll, np.array([1.0, 0.0]), jac=True, method="L-BFGS-B", bounds=[(1e-3, 100.0), (-50.0, 50.0)])
    return float(res.x[0]), float(res.x[1])


def sigmoid(u: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.asarray(u, np.float64)))


def reliability(p: np.ndarray, t: np.ndarray, bins: int = 10) -> dict:
    """Reliability of probabilities p against truth t: per bin of p (equal width), the mean p, the
    share that is curb and the count; and the expected calibration error (count-weighted |gap|)."""
    edges = np.linspace(0.0, 1.0, bins + 1)
    k = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    n = np.bincount(k, minlength=bins)
    mean_p = np.bincount(k, p, minlength=bins) / np.maximum(n, 1)
    freq = np.bincount(k, t.astype(float), minlength=bins) / np.maximum(n, 1)
    ece = float((n * np.abs(mean_p - freq)).sum() / max(n.sum(), 1))
    return {"edges": edges.tolist(), "mean_p": mean_p.tolist(), "freq": freq.tolist(), "count": n.tolist(), "ece": ece}


def reliability_png(path: str | Path, curves: dict[str, tuple[np.ndarray, np.ndarray]], title: str = "") -> Path:
    """One reliability diagram (and the count per bin) per named (p, truth) set; returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..io.atomic import atomic_path
    fig, (ax, axn) = plt.subplots(2, 1, figsize=(7, 8), gridspec_kw={"height_ratios": [3, 1]}, sharex=True)
    ax.plot([0, 1], [0, 1], "k:", lw=1, label="perfectly calibrated")
    for name, (p, t) in curves.items():
        r = reliability(p, t)
        ok = np.asarray(r["count"]) > 0
        centre = 0.5 * (np.asarray(r["edges"][:-1]) + np.asarray(r["edges"][1:]))
        ax.plot(np.asarray(r["mean_p"])[ok], np.asarray(r["freq"])[ok], "o-",
                label=f"{name}: ECE {r['ece']:.3f}, AP {average_precision(p, t):.3f}, {int(t.sum())} curb cells")
        axn.semilogy(centre[ok], np.asarray(r["count"])[ok], "o-")
    ax.set_ylabel("share of cells that are curb")
    ax.set_title(title or "curb score reliability")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    axn.set_xlabel("calibrated curb probability (bin mean)")
    axn.set_ylabel("cells")
    axn.grid(alpha=0.3)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, bbox_inches="tight", format="png")
    plt.close(fig)
    return path


def validation_frames(pandaset_root: str | Path, frames: str, sim_scenarios: tuple[str, ...], sim_frames: int,
                      sim_stride: int, sim_seed: int, variation: str) -> Iterable:
    """(scan, truth) of the validation frames: PandaSet frames and synthetic validation streets
    (seeds sim_seed + 1000 i, every sim_stride-th of sim_frames frames)."""
    from ..config import parse_frames
    from ..io.pandaset import PandasetSequence
    from ..truth import curb_truth
    seq = PandasetSequence(pandaset_root)
    keep = set(parse_frames(frames))
    for i, name in enumerate(seq.names):
        if name.isdigit() and int(name) in keep:
            scan = seq[i]
            yield scan, curb_truth(scan)
    from .. import sim
    from ..sim.generate import _frame_rng
    for i, sc in enumerate(sim_scenarios):
        seed = sim_seed + 1000 * i
        scene = sim.build_scene(sc, seed, sim_frames, variation)
        for k in range(0, sim_frames, sim_stride):
            yield sim.render(scene, k, _frame_rng(sc, seed, k))


def calibrate_checkpoint(src: str | Path, dest: str | Path, frames: Iterable, threads: int = 2) -> dict:
    """Fit Platt scaling of src's curb logit on `frames` and write dest (src with its calibration)."""
    import torch
    from .checkpoint import read_checkpoint
    from .predict import LabelPredictor
    from ..io.atomic import atomic_path
    torch.set_num_threads(threads)
    pred = LabelPredictor.from_checkpoint(src, precision="fp32", calibration=(1.0, 0.0))
    z, t = curb_logits(pred, frames)
    a, b = fit_platt(z, t)
    p = sigmoid(a * z + b)
    cal = {"method": "platt", "a": a, "b": b, "cells": int(z.size), "curb_cells": int(t.sum()),
           "ece_before": reliability(sigmoid(z), t)["ece"], "ece_after": reliability(p, t)["ece"],
           "ap": average_precision(p, t)}
    blob = read_checkpoint(src)
    blob["calibration"] = cal
    with atomic_path(dest) as tmp:
        torch.save(blob, tmp)
    return cal


def main(argv: list[str] | None = None) -> int:
    from ..io import data_root
    ap = argparse.ArgumentParser(description="calibrate RangeNet's curb score on validation frames (Platt scaling)")
    ap.add_argument("checkpoint")
    ap.add_argument("--out", required=True, help="calibrated checkpoint to write (may be the input)")
    ap.add_argument("--pandaset", default=None, help="PandaSet sequence (default $CURBNET_DATA/pandaset/002)")
    ap.add_argument("--frames", default="45-49", help="its validation frames (never 50-79, the test frames)")
    ap.add_argument("--sim", nargs="*", default=["straight", "curve", "intersection", "parked-driveways"],
                    help="synthetic validation scenarios")
    ap.add_argument("--sim-seed", type=int, default=50000)
    ap.add_argument("--variation", default="train")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)
    from ..config import parse_frames
    if set(parse_frames(a.frames)) & set(range(50, 80)):
        print("calibrate: error: frames 50-79 are PandaSet 002's test frames", flush=True)
        return 2
    root = a.pandaset or str(data_root() / "pandaset" / "002")
    try:
        cal = calibrate_checkpoint(a.checkpoint, a.out, validation_frames(root, a.frames, tuple(a.sim), 20, 4,
                                                                           a.sim_seed, a.variation), a.threads)
    except CurbnetInputError as exc:
        print(f"calibrate: error: {exc}")
        return 2
    print(f"{a.out}: curb p = sigmoid({cal['a']:.3f} z + {cal['b']:.3f}) on {cal['cells']} validation cells "
          f"({cal['curb_cells']} curb): ECE {cal['ece_before']:.4f} -> {cal['ece_after']:.4f}, AP {cal['ap']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
