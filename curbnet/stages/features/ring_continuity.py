"""Stage 4a: the points of each line (ring, or column across the rings) and their continuity.

Horizontal continuity: the gap to the next point on a ring is below k * r * dtheta (Wang 2021),
except that a run of gaps with a curb-like net height change counts as continuous (a ring that
crosses a curb steeply jumps in range between road and sidewalk; that jump is the curb, not an
occlusion), and such a run collapses to one place along the line so the windows span both sides.
Vertical continuity (`vertical_continuity`, the Sun 2019 baseline's): a candidate needs another one
in an adjacent ring nearby; the detector itself uses line agreement (`agreement`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .kernels import line_arc_kernel

if TYPE_CHECKING:
    from .config import FeatureConfig

LINE_BREAK = 100.0  # m, arc length between lines: no window (at most 4 side_far) spans two of them


def sorted_search(s: np.ndarray, q: np.ndarray, side: str) -> np.ndarray:
    """np.searchsorted(s, q, side) for sorted s and sorted q, by one stable merge.

    Stable argsort of the two concatenated sorted runs is a single timsort merge; ties put q
    before s ("left") or after it ("right").
    """
    c = np.concatenate([q, s] if side == "left" else [s, q])
    order = np.argsort(c, kind="stable")
    rank = np.empty(c.size, dtype=np.int64)
    rank[order] = np.arange(c.size)
    rq = rank[:q.size] if side == "left" else rank[s.size:]
    return rq - np.arange(q.size)


def step_jumps(brk: np.ndarray, dxy: np.ndarray, dz: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """Which gaps are a curb step: runs of consecutive gaps with a curb-like net height change.

    A ring sweeping a curb face at range leaves a run of sparse points on the face (each gap a few
    cm of height and tenths of a metre of range), so the step is judged over the whole run.

    Parameters
    ----------
    brk : (M-1,) bool, the gap to the next point on the same line is discontinuous
    dxy, dz : (M-1,) m, horizontal length and height change of each gap

    Returns
    -------
    (M-1,) bool; only the few discontinuous gaps are visited.
    """
    k = np.flatnonzero(brk)                                     # (B,) the discontinuous gaps
    out = np.zeros(brk.shape[0], dtype=bool)
    if k.size == 0:
        return out
    run = np.cumsum(np.concatenate([[True], k[1:] != k[:-1] + 1])) - 1   # (B,) run id of each gap
    n_run = int(run[-1]) + 1
    net_dz = np.bincount(run, dz[k], n_run)                     # (R,) m, height change over the run
    length = np.bincount(run, dxy[k], n_run)                    # (R,) m
    ok = (np.abs(net_dz) >= cfg.step_min) & (np.abs(net_dz) <= cfg.step_max) & (length <= cfg.jump_max)
    out[k[ok[run]]] = True
    return out


def line_arc(p: np.ndarray, line: np.ndarray, col: np.ndarray, width: int, ring: bool,
             cfg: FeatureConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuity and arc length of points ordered along lines.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame; line (M,) line id; col (M,) column (rings only)
    ring : the lines are rings (else columns, whose gaps are bounded by column_gap_max)

    Returns
    -------
    same : (M-1,) bool, consecutive entries on the same line
    pair_ok : (M-1,) bool, the gap is continuous (or a curb step)
    s : (M,) m, horizontal arc length, LINE_BREAK between lines, steps collapsed to zero

    A collapsed run also shortens the height windows of the points beyond it: up to side_far past
    a barrier's shadow the windows reach the road before it and read a step on flat ground
    (simulated curve 101). Windows that stop at such runs were measured and not kept (docs/results.md,
    "Windows that stop at a collapsed face").
    """
    # One compiled pass (kernels.line_arc_kernel; step_jumps is its runs-of-gaps rule, in NumPy).
    return line_arc_kernel(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                           np.ascontiguousarray(p[:, 2]), np.asarray(line, np.int64), np.asarray(col, np.int64),
                           int(width), bool(ring), float(cfg.continuity_k), float(cfg.continuity_slack),
                           float(cfg.column_gap_max), float(cfg.step_min), float(cfg.step_max),
                           float(cfg.jump_max), LINE_BREAK)


def vertical_continuity(cand: np.ndarray, cols: int) -> np.ndarray:
    """Keep candidates with another candidate in an adjacent ring within +-cols columns.

    Parameters
    ----------
    cand : (h, W) bool
    """
    if cand.shape[0] < 2:
        return np.zeros_like(cand)
    c = np.concatenate([np.zeros((cand.shape[0], 1), np.int32), np.cumsum(cand, axis=1, dtype=np.int32)], axis=1)
    w = cand.shape[1]
    j = np.arange(w)
    near = (c[:, np.minimum(j + cols + 1, w)] - c[:, np.maximum(j - cols, 0)]) > 0   # (h, W) bool
    above = np.concatenate([np.zeros((1, w), bool), near[:-1]])
    below = np.concatenate([near[1:], np.zeros((1, w), bool)])
    return cand & (above | below)
