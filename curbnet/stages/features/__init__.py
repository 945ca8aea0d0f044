"""Stage 4: curb feature points from on-road cells, along the rings (and across them).

The on-road cells of the road rows, taken row by row, give each ring's points in azimuth order
with off-road cells skipped; taken column by column they give the points across the rings, where
a curb beside the ego (which the rings run parallel to) is crossed. Each line goes through the
height-step test (`height_step`: the paper's height difference, deviation and smoothness tests
on metric windows), whose peaks give the curb band and the curb's foot (`curb_foot`, the points
the fits use); ring candidates need vertical continuity (`ring_continuity`).
"""
from __future__ import annotations

import numpy as np

from .config import FeatureConfig
from .height_step import line_candidates
from .ring_continuity import sorted_search, step_jumps, vertical_continuity, vertical_continuity_xy
from ..roi import road_rows

__all__ = ["FeatureConfig", "curb_features", "line_candidates", "sorted_search", "step_jumps",
           "vertical_continuity", "vertical_continuity_xy"]


def limit_scale(score: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """Per-cell factor on the feature tests' lower limits from the CNN's curb score (same shape).

    Linear from limit_at_min at score_min to limit_at_confident at score_confident, constant
    beyond: where the (calibrated) network is sure, a weaker height step suffices. With
    limit_at_min 1 (the default) a low or uninformative score changes nothing.
    """
    return np.interp(score, [cfg.score_min, max(cfg.score_confident, cfg.score_min + 1e-6)],
                     [cfg.limit_at_min, cfg.limit_at_confident])


def curb_features(xyz: np.ndarray, on_road: np.ndarray, cfg: FeatureConfig,
                  score: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Curb candidate cells, and their feet (the curb's bottom edge, the points the fits use).

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    on_road : (H, W) bool, on-road cells inside the ROI
    score : optional (H, W) float in [0, 1], a per-cell curb probability that scales the tests'
        lower limits (`limit_scale`) and, with score_gate > 0, gates the candidates

    Returns
    -------
    curb : (H, W) bool, every candidate curb cell
    foot : (H, W) bool, the points the fits use: each step's foot and lower face (subset of curb)
    """
    h_all, w = on_road.shape
    out = np.zeros((h_all, w), dtype=bool)
    foot = np.zeros((h_all, w), dtype=bool)
    rows = road_rows(on_road)
    sub = on_road[rows]                                         # (h, W) bool, road rows only
    h = sub.shape[0]
    sub_xyz = xyz[rows].reshape(-1, 3)                          # (h*W, 3) m, sensor frame
    idx = np.flatnonzero(sub)                                   # (M,) flat cells, ring by ring
    if idx.size < 3:
        return out, foot
    img = np.zeros(sub.size, dtype=bool)
    low = np.zeros(sub.size, dtype=bool)
    scale = None                                                # (h*W,) limit factor per cell
    if score is not None and (cfg.limit_at_min != 1 or cfg.limit_at_confident != 1):
        scale = limit_scale(np.asarray(score, dtype=np.float64)[rows].reshape(-1), cfg)
    ring_of = np.repeat(np.arange(h), sub.sum(axis=1))          # (M,) row of each cell (no int division)
    ring, ring_low = line_candidates(sub_xyz[idx].astype(np.float64), ring_of, idx - ring_of * w, w, True, cfg,
                                     None if scale is None else scale[idx])
    img[idx[ring]] = True
    low[idx[ring_low]] = True
    img = img.reshape(h, w)
    if cfg.vertical_m > 0:
        img = vertical_continuity_xy(img, xyz[rows], cfg.vertical_m)
    else:
        img = vertical_continuity(img, cfg.vertical_cols)
    low = low.reshape(h, w) & img
    if cfg.across_rings and h >= 3:
        tidx = np.flatnonzero(sub.T)                            # (M,) flat cells of (W, h), column by column
        col_of = np.repeat(np.arange(w), sub.sum(axis=0))       # (M,) column of each cell
        cell = (tidx - col_of * h) * w + col_of                 # back to (h, W) flat cells
        col, col_low = line_candidates(sub_xyz[cell].astype(np.float64), col_of, col_of, w, False, cfg,
                                       None if scale is None else scale[cell])
        img.reshape(-1)[cell[col]] = True
        low.reshape(-1)[cell[col_low]] = True
    if score is not None and cfg.score_gate > 0:
        gate = np.asarray(score)[rows] >= cfg.score_gate
        img &= gate
        low &= gate
    out[rows], foot[rows] = img, low
    return out, foot
