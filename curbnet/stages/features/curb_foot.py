"""Stage 4c: the curb's foot (bottom edge) at each height-step peak: the points the fits use.

A ring that meets a curb at a shallow angle runs down the face over a metre or more, so a
height-step peak sits anywhere on it; the truth line (and what a planner needs) is the bottom
edge. Real roads fall towards the gutter, so the lowest point near a step lies inside the road,
not at the curb: the foot is where the profile leaves the road side's own line (see
`find_feet`, `foot_points`). Road-level points within foot_band_m of it join it, and so does the face's
lower part (below face_fraction of the step), which lies within a few cm of the bottom edge in
XY even on a sloped face. Distances are horizontal, not arc: a swept face has collapsed to zero
arc length (see ring_continuity.line_arc). `spread_cells` then marks the on-road cells of other
rings and columns that lie this close to a crossing's feet (`FeatureConfig.spread_m`).
"""
from __future__ import annotations

from concurrent.futures import Executor
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ...worker import in_halves
from .kernels import find_feet_kernel, foot_points_kernel, spread_candidates, spread_reach, spread_rows

if TYPE_CHECKING:
    from .config import FeatureConfig

FOOT_NEIGHBOURS = 8  # line entries either side of a foot searched for its road-level neighbours
FACE_TOP = 0.8       # 1, a point below this share of the step above the road line is on the face, not the top
FACE_REACH_M = 0.5   # m, the lower face lies this close (XY) to its foot: a ring crossing a 5 cm wide face
                     # at 3 deg runs through its lower fifth in 0.2 m
SPREAD_ROWS = 2      # rings either side of a marked cell searched by spread_cells...
SPREAD_COLS = 16     # ...and columns (0.19 deg each: 0.15 m at 2.7 m range)


class RoadLines(NamedTuple):
    """The road side's line z = mean_z + beta (u - mean_u) of P peaks."""

    mean_u: np.ndarray    # (P,) m
    mean_z: np.ndarray    # (P,) m
    beta: np.ndarray      # (P,) 1

    def above(self, z: np.ndarray, u: np.ndarray, jc: np.ndarray) -> np.ndarray:
        """(P, K) m, heights of entries jc (P, K) above their peak's road line."""
        return z[jc] - (self.mean_z[:, None] + self.beta[:, None] * (u[jc] - self.mean_u[:, None]))


def find_feet(p: np.ndarray, u: np.ndarray, line: np.ndarray, peak: np.ndarray, road_after: np.ndarray,
              road: RoadLines, tol: np.ndarray, cfg: FeatureConfig) -> tuple[np.ndarray, np.ndarray]:
    """The bottom of each peak's face, on the road's own line.

    Heights are read above the road side's line (`road_line.side_fit` of the peak's road window),
    so on a road that falls towards the gutter the foot is where the profile leaves that line,
    not the lowest point near the step (which lies inside the road). From each peak the walk goes
    towards the road side to the first point within `tol` of the line, then (a peak can sit on the
    road just before the face, where the far window holds all of the raised side) back towards the
    raised side while the points stay on the line: the last of them is the foot.

    Parameters
    ----------
    p : (M, 3) float64 metres, sensor frame, points ordered along lines; u (M,) m arc from the
        line start; line (M,) line id
    peak : (P,) entries; road_after (P,) bool, the road side lies after the peak
    tol : (P,) m, how far above the line a foot may lie

    Returns
    -------
    foot : (P,) int64 entries (the peak where no point of the road side is on the line)
    found : (P,) bool, a road-level point was found
    """
    # Both walks in one compiled loop per peak (kernels.find_feet_kernel).
    return find_feet_kernel(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                            np.ascontiguousarray(p[:, 2]), u, np.asarray(line, np.int64), np.asarray(peak, np.int64),
                            np.asarray(road_after, bool), road.mean_u, road.mean_z, road.beta,
                            np.asarray(tol, np.float64), int(cfg.max_window_points), float(cfg.side_far))


def foot_points(p: np.ndarray, u: np.ndarray, line: np.ndarray, foot: np.ndarray, found: np.ndarray,
                road_after: np.ndarray, road: RoadLines, step: np.ndarray, tol: np.ndarray, cfg: FeatureConfig,
                dense: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each foot's points for the fits, and whether it locates the bottom edge.

    Road-level points within foot_band_m of a foot join it, and so does the face up to
    face_fraction of the step. On a sparse line (a column, a far ring) that jumps from the road to
    a low face point more than foot_gap_m away, the face point is the foot (the edge lies nearer
    it). The edge is *located* only where the next point towards the raised side is within
    foot_gap_m, or (dense lines: rings) on the face below FACE_TOP of the step, since a vertical
    face's points stand on the bottom edge in XY however far along the curb the ring reaches them.
    Across a ring gap of a metre the curb lies anywhere in it; along columns the next point is a
    ring gap away, often on the sidewalk top, which a road line falling to the gutter makes look
    low, so there only a near point locates a foot.

    Parameters
    ----------
    foot, found : (P,) from `find_feet`; road_after (P,) bool; step (P,) m; tol (P,) m
    dense : the lines are rings (a point every few cm)

    Returns
    -------
    foot : (P,) int64, each peak's foot entry
    located : (P,) bool, the foot is the bottom edge, not just the last road point before a gap
    entries, of_peak : (K,) int64 each, the foot and face entries and the peak (0..P-1) they belong to
    """
    # One compiled loop per foot (kernels.foot_points_kernel).
    return foot_points_kernel(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                              np.ascontiguousarray(p[:, 2]), u, np.asarray(line, np.int64),
                              np.asarray(foot, np.int64), np.asarray(found, bool), np.asarray(road_after, bool),
                              road.mean_u, road.mean_z, road.beta, np.asarray(step, np.float64),
                              np.asarray(tol, np.float64), int(cfg.max_window_points), float(cfg.foot_gap_m),
                              float(cfg.face_fraction), FACE_TOP, FACE_REACH_M, float(cfg.foot_band_m),
                              FOOT_NEIGHBOURS, bool(dense))


def spread_cells(xyz: np.ndarray, on_road: np.ndarray, marked: np.ndarray, feet: np.ndarray | None,
                 cfg: FeatureConfig, feet_cells: np.ndarray | None = None, pool: Executor | None = None) -> np.ndarray:
    """(h, W) bool, the marked cells and the on-road cells within spread_m (XY) and spread_dz
    (height) of a foot (or lower-face) cell.

    A crossing marks points along its own line only, but the curb is a strip on the ground along
    its bottom edge: the top edge and the face seen by the next ring, a ring that runs along the
    curb between two that cross it, lie within a few cm of the feet in XY and on no crossing's
    line. The search is bounded in the range image (SPREAD_ROWS rings, SPREAD_COLS columns,
    azimuth wrapping), then exact in metres.

    Parameters
    ----------
    xyz : (h, W, 3) float32 metres, sensor frame; on_road, marked, feet : (h, W) bool (feet within
        marked within on_road)
    feet_cells : optional (F,) int64, the feet as flat cells, ascending and unique, in place of the
        `feet` image (then None): the feature stage has them (np.nonzero over the KITTI frame's 143k
        cells took 0.3 ms)
    pool : optional executor with a free worker: the two halves of the rows run side by side
        (kernels.spread_rows; the same bits as in line)

    Returns
    -------
    (h, W) bool, marked or within reach of a foot (on-road cells only)
    """
    if cfg.spread_m <= 0 or (feet_cells.size == 0 if feet_cells is not None else not feet.any()):
        return marked
    h, w = marked.shape
    # (F,) rows, columns of the feet (few), in row-major order
    fr, fc = np.nonzero(feet) if feet_cells is None else np.divmod(feet_cells, w)
    # Height scaled so one ball holds both limits: within spread_m in XY and spread_dz in height.
    kz = cfg.spread_m / max(cfg.spread_dz, 1e-6)
    at = xyz.reshape(-1, 3)[fr * w + fc].astype(np.float64)     # (F, 3) m, the feet
    order = np.argsort(at[:, 0], kind="mergesort")
    fx, fy, fz = at[order, 0], at[order, 1], at[order, 2] * kz   # (F,) each, by x (new arrays)
    out = marked.copy()
    # In two parts of the rows, split at the middle foot (the near rings, at the bottom, hold most
    # of them; halfway down the rows the worker's part took 2.5x this thread's): on the
    # SemanticKITTI frame (gt) 0.73 ms in line, 0.59 in halves, 0.40 split at the middle foot, where
    # the worker is free once the road angles are done.
    in_halves(pool, 0, h, spread_rows, np.asarray(fr, np.int64), np.asarray(fc, np.int64), fx, fy, fz,
              np.ascontiguousarray(xyz), np.ascontiguousarray(on_road), np.ascontiguousarray(marked), float(kz),
              float(cfg.spread_m), SPREAD_ROWS, SPREAD_COLS, out, mid=int(fr[fr.size // 2]))
    return out


def spread_cells_reference(xyz: np.ndarray, on_road: np.ndarray, marked: np.ndarray, feet: np.ndarray,
                           cfg: FeatureConfig) -> np.ndarray:
    """`spread_cells` as its candidates (spread_candidates) and then their reach (spread_reach): the
    tests' reference."""
    if cfg.spread_m <= 0 or not feet.any():
        return marked
    h, w = marked.shape
    fr, fc = np.nonzero(feet)
    # (C,) flat cells within the search, ascending: on-road, not yet marked (spread_candidates_numpy).
    cand = spread_candidates(fr, fc, np.ascontiguousarray(on_road), np.ascontiguousarray(marked), SPREAD_ROWS,
                             SPREAD_COLS)
    if cand.size == 0:
        return marked
    k = np.array([1.0, 1.0, cfg.spread_m / max(cfg.spread_dz, 1e-6)])
    flat = xyz.reshape(-1, 3)
    # (C,) bool, some foot within the ball (a KD-tree's answer, kernels.spread_reach: faster for few feet)
    near = spread_reach(flat[fr * w + fc].astype(np.float64) * k, flat[cand].astype(np.float64) * k,
                        float(cfg.spread_m))
    out = marked.copy()
    out.reshape(-1)[cand[near]] = True
    return out


def spread_candidates_numpy(fr: np.ndarray, fc: np.ndarray, on_road: np.ndarray, marked: np.ndarray) -> np.ndarray:
    """kernels.spread_candidates in NumPy (its reference in the tests): the cells around the feet
    (fr, fc) (F,), on-road and not marked, as ascending flat cells."""
    h, w = on_road.shape
    dr, dc = np.mgrid[-SPREAD_ROWS:SPREAD_ROWS + 1, -SPREAD_COLS:SPREAD_COLS + 1].reshape(2, 1, -1)
    r, c = fr[:, None] + dr[0], (fc[:, None] + dc[0]) % w      # (F, S) cells around each foot, azimuth wraps
    inside = (r >= 0) & (r < h)
    cand = np.unique(r[inside] * w + c[inside])                 # (C,) flat cells within the search
    return cand[on_road.reshape(-1)[cand] & ~marked.reshape(-1)[cand]]
