"""The report's figures: analogues of the paper's Fig. 6 (input, off-road and on-road clouds), Fig. 7
(candidate and tracked curb points over a sequence) and Fig. 8 (drift and jitter along x)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..io.atomic import atomic_path
from ..metrics import DRIFT_X, curve_xy, scored_cells

def figure_out(frame_out: dict) -> dict:
    """What the figures need of one frame's results (hybrid and seed; kept small)."""
    keep = {}
    for m in ("hybrid", "seed"):
        if m in frame_out:
            r = frame_out[m]
            keep[m] = {"curb": np.asarray(r.curb, bool).copy(),
                       "left": np.asarray(r.left, float), "right": np.asarray(r.right, float),
                       "left_tracked": np.asarray(getattr(r, "left_tracked", np.full(3, np.nan)), float),
                       "right_tracked": np.asarray(getattr(r, "right_tracked", np.full(3, np.nan)), float)}
    return keep


def figure_frame(scan, truth, curb_truth, out: dict) -> dict:
    """One frame of the first sequence for the figures: the scan, its truth and `figure_out`'s results."""
    return {"scan": scan, "truth": truth, "curb_truth": curb_truth, "out": out}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save_fig(fig, path: Path) -> None:
    plt = _plt()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, bbox_inches="tight", format="png")
    plt.close(fig)


def fig6(path: Path, fig: dict, ds: dict) -> bool:
    """Input cloud (classes), off-road and on-road clouds of the middle frame (ground-truth split)."""
    from ..classes import COLORS
    from ..stages.roi import RoiConfig, roi_mask, split_on_off
    plt = _plt()
    f = fig["frames"][len(fig["frames"]) // 2]
    scan = f["scan"]
    if scan.labels is None:
        return False
    roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
    on, off = split_on_off(scan.labels, roi)
    x, y = scan.xyz[..., 0], scan.xyz[..., 1]
    rgb = COLORS[scan.labels] / 255.0
    out, axes = plt.subplots(1, 3, figsize=(18, 6.4))
    for ax, mask, title in zip(axes, (roi, off, on), ("input (classes)", "off-road", "on-road")):
        ax.set_facecolor("black")
        ax.scatter(-y[mask], x[mask], c=rgb[mask], s=0.5, linewidths=0)
        if title == "on-road":
            c = f["curb_truth"] & scan.valid
            ax.scatter(-y[c], x[c], color="red", s=3, linewidths=0, label="curb truth")
            ax.legend(loc="lower left", fontsize=8)
        ax.set_xlim(-30, 30)
        ax.set_ylim(-30, 30)
        ax.set_aspect("equal")
        ax.set_title(f"{ds['describe'].split(':')[0]} frame {scan.name}: {title}")
        ax.set_xlabel("-y (m)")
        ax.set_ylabel("x (m, forward)")
    _save_fig(out, path)
    return True


def _to_world(pose: np.ndarray, xy: np.ndarray, z: float = 0.0) -> np.ndarray:
    p = np.column_stack([xy, np.full(len(xy), z), np.ones(len(xy))])
    return (p @ pose.T)[:, :2]


def fig7(path: Path, fig: dict, ds: dict) -> bool:
    """Candidate (curb) points and tracked curves of every frame of one sequence, in the world frame."""
    plt = _plt()
    m = "hybrid" if "hybrid" in fig["frames"][0]["out"] else ("seed" if "seed" in fig["frames"][0]["out"] else None)
    if m is None:
        return False
    out, ax = plt.subplots(figsize=(10, 10))
    origin = np.asarray(fig["frames"][0]["scan"].pose, float)
    to_local = np.linalg.inv(origin)       # world -> the first frame's sensor frame, so axes read in metres
    first, seen = True, set()
    for f in fig["frames"]:
        scan, r = f["scan"], f["out"][m]
        pose = to_local @ np.asarray(scan.pose, float)
        near = scored_cells(scan.xyz, scan.valid)   # (H, W) the scored range
        cand = _to_world(pose, scan.xyz[r["curb"] & near][:, :2].astype(np.float64))
        ax.scatter(cand[:, 1] * -1, cand[:, 0], s=1, color="tab:orange", alpha=0.4, linewidths=0,
                   label="candidate curb points" if first else None)
        tt = _to_world(pose, scan.xyz[f["curb_truth"] & near][:, :2].astype(np.float64))
        ax.scatter(-tt[:, 1], tt[:, 0], s=1, color="tab:green", alpha=0.3, linewidths=0, label="curb truth points" if first else None)
        for side, col in (("left", "tab:blue"), ("right", "tab:red")):
            coef = r[f"{side}_tracked"] if np.isfinite(r[f"{side}_tracked"]).all() else None
            if coef is not None:
                w = _to_world(pose, curve_xy(coef, np.linspace(0, 30, 31)))
                ax.plot(-w[:, 1], w[:, 0], color=col, lw=0.7, alpha=0.6, label=None if side in seen else f"{side} tracked")
                seen.add(side)
        first = False
    ax.set_aspect("equal")
    ax.set_xlabel("-y of the first frame (m)")
    ax.set_ylabel("x of the first frame (m)")
    ax.set_title(f"{m}: candidate and tracked curb points over '{fig['seq']}' ({len(fig['frames'])} frames)")
    ax.legend(loc="upper left", fontsize=8, markerscale=6)
    _save_fig(out, path)
    return True


def fig8(path: Path, fig: dict, ds: dict) -> bool:
    """Drift and jitter along x, tracked (filtered) against fitted (unfiltered): seed and hybrid."""
    if not ds["lines"]:
        return False
    plt = _plt()
    out, axes = plt.subplots(2, 2, figsize=(13, 8), sharex=True)
    for m, ls in (("hybrid", "-"), ("seed", "--")):
        s = ds["methods"].get(m)
        if s is None:
            continue
        for j, side in enumerate(("left", "right")):
            for k, col in (("fit", "tab:gray"), ("tracked", "tab:blue")):
                d = s["drift_along_x"].get(f"{side}_{k}")
                if d is not None:
                    axes[0, j].plot(DRIFT_X, d, ls, color=col, label=f"{m} {'unfiltered (fit)' if k == 'fit' else 'filtered (tracked)'}")
                q = s["jitter_along_x"].get(f"{side}_{k}")
                if q is not None:
                    axes[1, j].plot(DRIFT_X, q, ls, color=col, label=f"{m} {k}")
            axes[0, j].set_title(f"{side}: mean lateral drift |dy| vs true curb")
            axes[1, j].set_title(f"{side}: mean frame-to-frame jitter |dy|")
    for ax in axes.ravel():
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("x ahead (m)")
    _save_fig(out, path)
    return True
