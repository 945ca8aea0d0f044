"""Exact curb truth of a simulated scan: the curb mask and the ego road's left and right curb lines.

Curb lines are the curbs' bottom edges sampled every 0.5 m of arc length from 10 m behind to
40 m ahead of the ego, in the scan's sensor frame. A gap (junction opening or driveway cut)
splits a line: `left_segment` / `right_segment` give each vertex's segment number, and a new
number starts after every gap, so `SimTruth.segments("left")` returns the separate polylines.
A side with no curb in range has a (0, 2) array. Side-road curbs are in the mask, not the lines.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CurbnetInputError
from ..io.atomic import atomic_path
from .scene import Scene

BEHIND_M, AHEAD_M, SPACING_M = 10.0, 40.0, 0.5
MASK_TOL_M = 0.1


@dataclass
class SimTruth:
    curb: np.ndarray   # (H, W) bool, return on a curb face or within 0.1 m of its top/bottom edge
    left: np.ndarray   # (K, 2) float64 metres, sensor-frame xy of the left curb's bottom edge
    right: np.ndarray  # (K, 2) float64 metres, the right curb
    left_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))   # (K,) int64
    right_segment: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (K,) int64

    def segments(self, side: str) -> list[np.ndarray]:
        """The side's ("left" or "right") curb line split at gaps: a list of (k, 2) polylines."""
        pts, seg = (self.left, self.left_segment) if side == "left" else (self.right, self.right_segment)
        return [pts[seg == k] for k in np.unique(seg)]


def curb_lines(scene: Scene, s_ego: float, world_to_sensor: np.ndarray) -> tuple[np.ndarray, ...]:
    """Left and right curb lines (K, 2) sensor xy and their (K,) segment numbers."""
    out = []
    for side, sgn in ((1, 1.0), (0, -1.0)):
        s = np.arange(s_ego - BEHIND_M, s_ego + AHEAD_M + 1e-9, SPACING_M)
        ends = [e for g in scene.gaps if g.side == side for e in (g.centre - g.half, g.centre + g.half)]
        s = np.unique(np.concatenate([s, [e for e in ends if s[0] <= e <= s[-1]]]))
        opening = np.zeros(s.shape, bool)  # inside a gap (open interval: the curb ends exactly at its edge)
        between = np.zeros(max(s.size - 1, 0), bool)  # a gap lies between consecutive samples
        mid = 0.5 * (s[1:] + s[:-1])
        for g in scene.gaps:
            if g.side == side:
                opening |= np.abs(s - g.centre) < g.half - 1e-9
                between |= np.abs(mid - g.centre) < g.half - 1e-9
        keep = ~opening
        seg_all = np.concatenate([[0], np.cumsum(between)])
        hw, crown = scene.sides[side, 0], scene.sides[side, 1]
        xy = scene.road.to_world(s[keep], np.full(keep.sum(), sgn * hw))
        edge = float(scene.edge_height(np.array(side == 1), np.array(hw), np.array(crown)))
        world = np.column_stack([xy, np.full(len(xy), edge), np.ones(len(xy))])  # (K, 4) homogeneous
        sensor = (world @ world_to_sensor.T)[:, :2]
        seg = seg_all[keep]
        seg = np.unique(seg, return_inverse=True)[1].astype(np.int64) if seg.size else seg.astype(np.int64)
        out += [sensor.astype(np.float64).reshape(-1, 2), seg]
    return tuple(out)


def write_truth(path: str | Path, truth: SimTruth) -> None:
    """OUT/truth/NNN.npz with curb, left, right, left_segment, right_segment; atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, curb=truth.curb, left=truth.left, right=truth.right,
                                left_segment=truth.left_segment, right_segment=truth.right_segment)


def read_truth(out_dir: str | Path, name: str, scan=None) -> SimTruth:
    """The SimTruth of frame `name` written by `write_sequence` (or `write_kitti_sequence`) under `out_dir`.

    A SemanticKITTI folder's truth flags the .bin points, (N,); given the frame's `scan`, it comes
    back per cell, (H, W): a cell is curb where one of its points is."""
    path = Path(out_dir) / "truth" / f"{name}.npz"
    if not path.is_file():
        raise CurbnetInputError(path, "truth file not found")
    try:
        with np.load(path) as z:
            t = SimTruth(z["curb"].astype(bool), z["left"].astype(np.float64), z["right"].astype(np.float64),
                         z["left_segment"].astype(np.int64), z["right_segment"].astype(np.int64))
    except Exception as exc:
        raise CurbnetInputError(path, f"corrupt truth file ({type(exc).__name__})") from None
    if t.left.ndim != 2 or t.left.shape[1:] != (2,) or t.right.ndim != 2 or t.right.shape[1:] != (2,):
        raise CurbnetInputError(path, "curb lines must be (K, 2) arrays")
    if scan is not None and t.curb.ndim == 1 and scan.point_cell is not None:
        if t.curb.shape[0] != scan.num_points:
            raise CurbnetInputError(path, f"{t.curb.shape[0]} curb flags for {scan.num_points} points")
        cells = np.zeros(scan.valid.size, bool)
        cells[scan.point_cell[t.curb & scan.point_has_cell]] = True
        t.curb = cells.reshape(scan.shape)
    return t
