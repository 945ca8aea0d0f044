"""Stage 4: curb feature points from on-road cells, along the rings and across them.

The on-road cells of the road rows, taken row by row, give each ring's points in azimuth order
with off-road cells skipped; taken column by column they give the points across the rings, where
a curb beside the ego (which the rings run parallel to) is crossed. Each line goes through the
height-step test (`height_step`: the road-line step of `road_line` on metric windows, the
paper's deviation and smoothness tests), whose peaks are *crossings* of a curb: their band, their
foot (`curb_foot`, the points the fits use) and lower face. Crossings from rings and columns
then need neighbours that agree on a line (`agreement`). A ring that runs along a low curb's
face instead of crossing it (the lowest ring beside a near curb) gives a face run (`face_runs`),
a line by itself.
"""
from __future__ import annotations

from concurrent.futures import Executor, Future
from dataclasses import replace
from typing import Callable, NamedTuple

import numpy as np

from .agreement import line_agreement
from .config import FeatureConfig
from .curb_foot import spread_cells
from .face_runs import face_runs
from .height_step import LineCrossings, line_candidates
from .kernels import line_entries
from ...worker import beside
from .ring_continuity import sorted_search, step_jumps, vertical_continuity
from ..roi import road_rows

__all__ = ["CurbFeatures", "FeatureConfig", "LineCrossings", "curb_features", "face_runs", "line_agreement", "line_candidates",
           "road_beyond", "sorted_search", "step_jumps", "vertical_continuity"]


class CurbFeatures(NamedTuple):
    """The feature stage's output for one scan."""

    curb: np.ndarray        # (H, W) bool, every candidate curb cell (of crossings that agree on a line)
    foot: np.ndarray        # (H, W) bool, the points the fits use: feet and lower faces (subset of curb)
    foot_ring: np.ndarray   # (H, W) bool, those found along rings (dense; a column's lie up to a ring gap off)
    cross_xy: np.ndarray    # (P, 2) float64 m, sensor frame, the foot of each kept crossing
    cross_rising: np.ndarray  # (P,) bool, the crossing rises away from the ego (its feet are in `foot`)
    cross_cells: np.ndarray   # (K,) int64 flat (H*W) cells of the kept crossings...
    cross_of: np.ndarray      # (K,) int64 ...and the crossing (0..P-1) each belongs to
    found: np.ndarray | None = None   # (H, W) bool, `curb` before the strip: the crossings' and face runs' cells


def limit_scale(score: np.ndarray, cfg: FeatureConfig) -> np.ndarray:
    """Per-cell factor on the feature tests' lower limits from the CNN's curb score (same shape).

    Linear from limit_at_min at score_min to limit_at_confident at score_confident, constant
    beyond: where the (calibrated) network is sure, a weaker height step suffices. With
    limit_at_min 1 (the default) a low or uninformative score changes nothing.
    """
    return np.interp(score, [cfg.score_min, max(cfg.score_confident, cfg.score_min + 1e-6)],
                     [cfg.limit_at_min, cfg.limit_at_confident])


def road_beyond(drivable: np.ndarray) -> np.ndarray:
    """(h, W) bool, the drivable cells whose column's next farther row is drivable too.

    The road a column's ground walk went on beyond (rows highest first: the farther row is the one
    above). A curb's lower face and its foot are the last drivable cells of their columns (the
    walk stops at the step above them), so a ring that runs up a smeared face keeps its raised
    side off this road, while a crown or a cross-slope change lies inside it (features.road_both).
    Measured on the simulated parked-cars tuning seed: with the plain drivable cells road_both lost
    true curb cells at such faces (recall 0.289 -> 0.282); with these, none.
    """
    out = np.zeros_like(drivable)
    out[1:] = drivable[1:] & drivable[:-1]
    return out


def curb_features(xyz: np.ndarray, on_road: np.ndarray, cfg: FeatureConfig,
                  score: np.ndarray | None = None, raised: np.ndarray | None = None,
                  drivable: np.ndarray | None = None, road: np.ndarray | None = None,
                  pool: Executor | None = None, face_raised: np.ndarray | None = None,
                  then: Callable[[], None] | None = None) -> CurbFeatures:
    """Curb candidate cells, their feet (the curb's bottom edge, the points the fits use) and crossings.

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    on_road : (H, W) bool, on-road cells inside the ROI
    score : optional (H, W) float in [0, 1], a per-cell curb probability that scales the tests'
        lower limits (`limit_scale`) and, with score_gate > 0, gates the candidates
    raised : optional (H, W) bool, cells whose class may be a curb's raised side (used with
        raised_share > 0)
    drivable : optional (H, W) bool, the split's drivable cells (a curb's low side); with it and
        `raised` (and features.face_runs) the faces a ring runs along are curb too (`face_runs`);
        with it and without `raised`, a step with drivable cells on both sides (those the walk
        went on beyond, `road_beyond`) is no curb (features.road_both)
    road : optional (H, W) bool, cells known to be road (the hybrid: what its network surely calls
        road); without `raised` it replaces `road_beyond(drivable)` in features.road_both's test
    pool : optional executor with a free worker (`curbnet.worker.second_thread`): the column search
        runs on it beside the ring search (the same outputs, bit for bit); None: in line
    face_raised : optional (H, W) bool, without `raised`: cells a network calls a curb's raised side,
        read by the face runs only (the crossings keep their geometric tests, so a network unsure on
        a scan unlike its training data removes none of them); ignored when `raised` is given
    then : optional job (`curbnet.worker.deferred`) for the second thread once the column search is
        done: while this thread checks the crossings' agreement and spreads them, the worker is
        free (the detector's road angles, which need only the split). Without a pool it runs in
        line before this returns.

    Returns
    -------
    CurbFeatures
    """
    h_all, w = on_road.shape
    rows = road_rows(on_road)
    sub = on_road[rows]                                         # (h, W) bool, road rows only
    h = sub.shape[0]
    r0 = rows.start or 0
    sub = np.ascontiguousarray(sub)
    sub_xyz = np.ascontiguousarray(xyz[rows])                   # (h, W, 3) m, sensor frame
    # The limit factor is read at the lines' entries only (on-road cells; 002: 14k of 87k cells),
    # so each pass computes it (`limit_scale`) at its own: the same cells in another order, the
    # same values. The column pass on the second thread then starts without waiting for the ring
    # pass's (0.55 ms on the SemanticKITTI frame's 79k entries, in the hybrid).
    flat_score = (np.asarray(score)[rows].reshape(-1)            # (h*W,) curb score of the road rows
                  if score is not None and (cfg.limit_at_min != 1 or cfg.limit_at_confident != 1) else None)

    def scale_at(cells: np.ndarray) -> np.ndarray | None:
        """(n,) limit factor at the flat sub cells `cells` (None: no score)."""
        return None if flat_score is None else limit_scale(flat_score[cells].astype(np.float64), cfg)
    up = None if raised is None else raised[rows].reshape(-1)    # (h*W,) bool
    rd = None                                                   # (h*W,) bool, the road for features.road_both
    if up is None and cfg.road_both > 0:
        if road is not None:
            rd = road[rows].reshape(-1)
        elif drivable is not None:
            rd = road_beyond(drivable[rows]).reshape(-1)

    def columns() -> tuple[LineCrossings, np.ndarray, np.ndarray]:
        """Column by column: the crossings, their entries' cells and lines (rings first, so h + column)."""
        cell, col_of, row_of, col_p = line_entries(sub, sub_xyz, False)   # (M,) cells, columns, rows; (3, M) m
        # Columns read the noise of their points' rings: a column holds too few points to measure its own.
        # Without classes nothing but the geometry guards them; column_height_min (off by default)
        # asks them for a larger step. Measured without labels (the hybrid), 5 cm -> 9 cm: against
        # 002's sequence truth F1 0.366 -> 0.491 on 00-44 and 0.494 -> 0.569 on 45-49 (the columns'
        # cells were 2/3 of the false curb cells on 00-44, nearly all Road); the six simulated
        # tuning streets 0.749 -> 0.745 (parked cars 0.677 -> 0.654). On the generalization sets
        # (one look, adoption rule fixed before it: the mean rises and no set loses over 0.01) it
        # lost: unseen parked-driveways 0.670 -> 0.633, intersection 0.699 -> 0.687, against
        # SemanticKITTI 0.223 -> 0.267 and 002 test 0.011 -> 0.012; so 0 (off) is the default.
        # What does guard them by default: a raised side that itself climbs is a ramp, not a curb
        # (column_rise_ratio, in line_candidates; docs/results.md, ramps along label-free columns).
        col_cfg = cfg if up is not None or cfg.column_height_min <= 0 else replace(
            cfg, height_min=max(cfg.height_min, cfg.column_height_min))
        col = line_candidates(col_p.T, col_of, col_of, w, False, col_cfg,
                              scale_at(cell), lambda: ring_noise.result()[row_of],
                              None if up is None else up[cell], None if rd is None else rd[cell])
        return col, cell, h + col_of[col.foot]

    # The column pass needs the rings' noise only at its height limits: on a second thread it
    # does everything before them while the ring pass runs (the kernels release the GIL), and
    # the rest once the ring pass has measured the noise. With classes the noise is ready early
    # (right after the rings' prefix sums), so the column pass goes first, before this thread
    # lists the ring entries, and the faces a ring runs along (each a line by itself: no
    # agreement needed) after it: features 8.94-9.24 -> 8.54-9.20 ms on the SemanticKITTI frame
    # with labels. Without classes the noise comes after the rings' windows, and that order
    # measured slower (the hybrid's features 13.1-15.6 -> 13.7-16.9 ms): the faces, if any, go
    # first and the column pass after the ring entries, as before.
    ring_noise: Future = Future()                               # (h,) m, each ring's noise
    with_columns = cfg.across_rings and h >= 3
    columns_first = with_columns and up is not None
    column_result = beside(pool, columns) if columns_first else None   # in line: called after the rings
    idx, ring_of, ring_col, ring_p = line_entries(sub, sub_xyz, True)   # (M,) cells, rows, columns; (3, M) m
    if idx.size < 3:
        if column_result is not None and pool is not None:
            ring_noise.set_result(np.zeros(h))     # as a ring pass that ends early: its result is dropped
            column_result()
        if then is not None:
            then()
        z2, zi = np.zeros((0, 2)), np.zeros(0, np.int64)
        return CurbFeatures(np.zeros((h_all, w), bool), np.zeros((h_all, w), bool), np.zeros((h_all, w), bool),
                            z2, np.zeros(0, bool), zi, zi, np.zeros((h_all, w), bool))
    face_up = up if up is not None or face_raised is None else face_raised[rows].reshape(-1)   # (h*W,) bool
    face_result = (beside(pool, face_runs, ring_p, ring_of, drivable[rows].reshape(-1)[idx],
                          None if face_up is None else face_up[idx], cfg)
                   if drivable is not None and cfg.face_runs else None)   # getter of (R, 2) entry ranges
    if with_columns and not columns_first:
        column_result = beside(pool, columns)
    if then is not None and pool is not None:
        pool.submit(then)                   # after the columns: the worker's free time at the end
    try:
        ring = line_candidates(ring_p.T, ring_of, ring_col, w, True, cfg,
                               scale_at(idx), None, None if up is None else up[idx],
                               None if rd is None else rd[idx], ring_noise.set_result)
    except BaseException as err:
        if not ring_noise.done():
            ring_noise.set_exception(err)   # the column thread waits on it: let it end too
        raise
    if not ring_noise.done():               # the ring search ended before measuring it
        ring_noise.set_result(ring.noise)
    parts = [(ring, idx, ring_of[ring.foot])]                   # (crossings, entry -> sub cell, line of each crossing)
    runs = face_result() if face_result is not None else np.zeros((0, 2), np.int64)   # (R, 2) entry ranges
    if column_result is not None:
        parts.append(column_result())
    # One list of crossings from rings and columns: positions, lines, cells.
    offset = np.cumsum([0] + [c.peak.size for c, _, _ in parts])
    foot_cell = np.concatenate([to_cell[c.foot] for c, to_cell, _ in parts])          # (P,) sub cells
    xy = sub_xyz.reshape(-1, 3)[foot_cell, :2].astype(np.float64)                                  # (P, 2) m
    keep = line_agreement(xy, np.concatenate([ln for _, _, ln in parts]), cfg)       # (P,) bool
    if cfg.back_edge_m > 0:   # steps on another's raised top (height_step.beyond_raised) go only now: the
                              # agreement saw them, so their neighbours keep the verdict they had with them
        keep &= ~np.concatenate([np.zeros(c.peak.size, bool) if c.beyond is None else c.beyond for c, _, _ in parts])
    cells = np.concatenate([to_cell[c.entries] for c, to_cell, _ in parts])          # (K,) sub cells
    of = np.concatenate([c.of_peak + o for (c, _, _), o in zip(parts, offset)])      # (K,) crossing
    fit = np.concatenate([c.fit for c, _, _ in parts])                               # (K,) bool
    from_ring = np.arange(cells.size) < ring.entries.size                            # (K,) bool
    rising = np.concatenate([c.rising for c, _, _ in parts])                         # (P,) bool
    face_cells = np.zeros(0, dtype=np.int64)                                        # (F,) sub cells on face runs
    if runs.shape[0]:
        # With face_fit each face run is one crossing whose cells are all fitted (its XY is the face),
        # rising away from the ego (the ray stopped on it); else its cells are curb only, and the fits'
        # inputs (feet, crossing weights) are those without face runs, bit for bit.
        length = runs[:, 1] - runs[:, 0]                                         # (R,) entries
        run_entry = np.concatenate([np.arange(a, b) for a, b in runs])           # (sum,) ring entries
        if not cfg.face_fit:
            face_cells = idx[run_entry]
        else:
            run_xy = (np.add.reduceat(ring_p[:2, run_entry].T, np.cumsum(length) - length)
                      / length[:, None])                                         # (R, 2) m, each run's centre
            of = np.concatenate([of, keep.size + np.repeat(np.arange(runs.shape[0]), length)])
            cells = np.concatenate([cells, idx[run_entry]])
            ones = np.ones(run_entry.size, dtype=bool)
            fit, from_ring = np.concatenate([fit, ones]), np.concatenate([from_ring, ones])
            xy = np.concatenate([xy, run_xy])
            keep = np.concatenate([keep, np.ones(runs.shape[0], dtype=bool)])
            rising = np.concatenate([rising, np.ones(runs.shape[0], dtype=bool)])
    if score is not None and cfg.score_gate > 0:   # the score is evidence: no gate unless asked for
        gate = np.asarray(score)[rows].reshape(-1) >= cfg.score_gate                 # (h*W,) bool
        ok = keep[of] & gate[cells]
        face_cells = face_cells[gate[face_cells]]
    else:
        ok = keep[of]
    img = np.zeros(sub.size, dtype=bool)
    low = np.zeros(sub.size, dtype=bool)
    low_ring = np.zeros(sub.size, dtype=bool)
    img[cells[ok]] = True
    img[face_cells] = True
    low[cells[ok & fit]] = True
    # The strip along the feet, and along the faces a ring ran along (a curb's lower face, as the
    # crossings' lower-face cells in `low`), which stay out of the fits' inputs.
    seeds = np.unique(np.concatenate([cells[ok & fit], face_cells]))             # (F,) sub cells, ascending
    found = np.zeros((h_all, w), dtype=bool)
    found[rows] = img.reshape(h, w)
    img = spread_cells(sub_xyz, sub, img.reshape(h, w), None, cfg, seeds, pool).reshape(-1)
    low_ring[cells[ok & fit & from_ring]] = True
    out, foot, foot_ring = (np.zeros((h_all, w), dtype=bool) for _ in range(3))
    out[rows], foot[rows], foot_ring[rows] = img.reshape(h, w), low.reshape(h, w), low_ring.reshape(h, w)
    # Kept crossings renumbered 0..P'-1; cells as flat (H*W) cells of the whole scan.
    new = np.cumsum(keep) - 1
    if then is not None and pool is None:
        then()
    return CurbFeatures(out, foot, foot_ring, xy[keep], rising[keep], cells[ok] + r0 * w, new[of[ok]], found)
