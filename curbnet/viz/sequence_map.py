"""A bird's-eye map of a whole run in the world frame: every frame's curb points, fits and tracks.

One scan's BEV shows a frame; a perception engineer judging a detector over a sequence wants to
see where along the drive the curbs were found, whether the fits follow the same curb frame after
frame, and where the tracker held on or let go. `SequenceMap` collects that per frame (poses from
the data) and draws it once at the end.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..detector import CurbResult  # the per-frame output it draws
from ..scan import Scan

CURVE_X = np.linspace(0.0, 20.0, 21)     # (21,) m ahead of the sensor where tracked curves are drawn


def fit_x(support: np.ndarray) -> np.ndarray:
    """(X,) m, x where a fit is drawn: over its support (2,) x range, where it has data; CURVE_X
    when the support is unknown (NaN)."""
    if not np.isfinite(support).all():
        return CURVE_X
    return np.linspace(float(support[0]), float(support[1]), 41)


def to_world(pose: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """(N, 3) sensor-frame points -> (N, 3) world frame by the (4, 4) sensor->world pose."""
    return xyz @ pose[:3, :3].T + pose[:3, 3]


def curve_points(coef: np.ndarray, x: np.ndarray = CURVE_X) -> np.ndarray:
    """(len(x), 3) sensor-frame points of y = a x^2 + b x + c at height 0; empty when coef is NaN."""
    if not np.isfinite(coef).all():
        return np.zeros((0, 3))
    return np.stack([x, np.polyval(coef, x), np.zeros_like(x)], axis=1)


def _lowest_per_voxel(pts: np.ndarray, voxel: float) -> np.ndarray:
    """(V, 3) the lowest of the (N, 3) points in each XY voxel: the ground shows, not the trees."""
    key = np.floor(pts[:, :2] / voxel).astype(np.int64)                # (N, 2) voxel index
    order = np.lexsort((pts[:, 2], key[:, 1], key[:, 0]))              # by voxel, then by height
    key = key[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = (key[1:] != key[:-1]).any(axis=1)
    return pts[order[first]]


class SequenceMap:
    """Accumulates a run frame by frame (`add`), then draws it (`save`).

    Parameters
    ----------
    context_every : every how many frames the scan's points are kept as background
    voxel : m, background points are thinned to one per voxel of this size (bounded memory)
    """

    def __init__(self, context_every: int = 5, voxel: float = 0.25):
        self.context_every, self.voxel = context_every, voxel
        self.frames = 0
        self.context = np.zeros((0, 3))                  # (V, 3) m world, lowest point per XY voxel
        self.curb: list[np.ndarray] = []                 # (M_i, 2) m world XY, detected curb points
        self.truth: list[np.ndarray] = []                # (T_i, 2) m world XY, curb truth
        self.path: list[np.ndarray] = []                 # (3,) m world, sensor positions
        self.curves: dict[str, list[np.ndarray]] = {k: [] for k in ("left", "right", "left_tracked", "right_tracked")}
        self.segments: list[np.ndarray] = []             # (K, 2) m world XY, extra curb segments (all frames)
        self.segment_frames = 0                          # frames with at least one

    def add(self, scan: Scan, result: CurbResult, truth: np.ndarray | None = None) -> None:
        """Add one frame: its detected curb cells, fits and tracks, and (optionally) (H, W) bool truth."""
        pose = np.asarray(scan.pose, dtype=np.float64)                 # (4, 4) sensor -> world
        if self.frames % self.context_every == 0:
            pts = to_world(pose, scan.xyz[scan.valid].astype(np.float64))   # (N, 3) m world
            near = np.hypot(*(pts[:, :2] - pose[:2, 3]).T) < 40.0
            self.context = _lowest_per_voxel(np.concatenate([self.context, pts[near]]), self.voxel)
        self.curb.append(to_world(pose, scan.xyz[result.curb & scan.valid].astype(np.float64))[:, :2])
        if truth is not None:
            self.truth.append(to_world(pose, scan.xyz[truth & scan.valid].astype(np.float64))[:, :2])
        self.path.append(pose[:3, 3].copy())
        for k in ("left", "right"):
            # A fit is drawn where it has data (its support); the tracked curves over 0-20 m ahead.
            self.curves[k].append(to_world(pose, curve_points(getattr(result, k), fit_x(getattr(result, f"{k}_support"))))[:, :2])
        for k in ("left_tracked", "right_tracked"):
            self.curves[k].append(to_world(pose, curve_points(getattr(result, k)))[:, :2])
        segs = getattr(result, "segments", [])
        for seg in segs:
            self.segments.append(to_world(pose, np.column_stack([seg, np.zeros(len(seg))]))[:, :2])
        self.segment_frames += bool(len(segs))
        self.frames += 1

    def counts(self) -> dict[str, int]:
        """Frames with a fit / a track per side, and curb and truth points collected."""
        out = {k: sum(len(c) > 0 for c in v) for k, v in self.curves.items()}
        out.update(frames=self.frames, curb_points=int(sum(len(c) for c in self.curb)),
                   truth_points=int(sum(len(t) for t in self.truth)), segment_frames=self.segment_frames,
                   segments=len(self.segments))
        return out

    def save(self, path: str | Path, title: str = "") -> None:
        """Write the map PNG (atomically): background by height, truth, detections, curves, path."""
        import matplotlib.pyplot as plt
        from .bev import _save
        fig, ax = plt.subplots(figsize=(11, 11))
        ax.set_facecolor("black")
        if len(self.context):
            xy, z = self.context[:, :2], self.context[:, 2]
            lo, hi = np.percentile(z, [2, 60])
            # ground mid-grey, anything standing on it brighter
            ax.scatter(xy[:, 0], xy[:, 1], c=z, cmap="gray", vmin=lo - 1.0, vmax=hi + 1.0, s=1.0, linewidths=0)
        if self.truth and sum(len(t) for t in self.truth):
            t = np.concatenate(self.truth)
            ax.scatter(t[:, 0], t[:, 1], s=16, facecolors="none", edgecolors="lime", lw=0.7, label="curb truth")
        if self.curb and sum(len(c) for c in self.curb):
            c = np.concatenate(self.curb)
            ax.scatter(c[:, 0], c[:, 1], s=3, color="red", linewidths=0, label="detected curb points")
        style = {"left": ("cyan", 0.35, "left fit"), "right": ("magenta", 0.35, "right fit"),
                 "left_tracked": ("yellow", 0.6, "left tracked"), "right_tracked": ("orange", 0.6, "right tracked")}
        for k, curves in self.curves.items():
            colour, alpha, label = style[k]
            n = sum(len(c) > 0 for c in curves)
            for i, cv in enumerate(c for c in curves if len(c)):
                ax.plot(cv[:, 0], cv[:, 1], color=colour, lw=0.8, alpha=alpha,
                        label=f"{label} ({n} frames)" if i == 0 else None)
            if n == 0:
                ax.plot([], [], color=colour, label=f"{label} (no frame)")
        for i, seg in enumerate(self.segments):
            ax.plot(seg[:, 0], seg[:, 1], color="deepskyblue", lw=1.4, alpha=0.8,
                    label=f"other curb segments ({self.segment_frames} frames)" if i == 0 else None)
        if self.path:
            p = np.array(self.path)
            ax.plot(p[:, 0], p[:, 1], color="white", lw=1.0, label="sensor path")
            ax.plot(p[-1, 0], p[-1, 1], marker="^", color="white", ms=7)
        ax.set_aspect("equal")
        ax.set_xlabel("world x (m)")
        ax.set_ylabel("world y (m)")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.7)
        ax.set_title(title or f"{self.frames} frames")
        _save(fig, path, dpi=80)
