"""Stages 1-2: the region of interest around the ego and the on-road / off-road split.

The ROI is a box in the sensor frame, as wide as the 30 m range on which curb truth is scored, so
curbs at corners and cross streets are searched too (the quadratics later keep to the ego road).

The split comes from labels (`split_from_labels`: the paper's on-road classes) or, without labels,
from the ground model (`split_from_ground`, curbnet.stages.ground) refined by a network's classes
where the network is sure: it may take back *weak* ground (a step the geometry cannot tell from
an obstacle's foot) that it sees as a vehicle, a wall or anything else off-road, and it tells the
road from the sidewalk for the road angles; ground the geometry supports on its own stays.
"""
from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..classes import DRIVABLE_IDS, GROUND, ON_ROAD_IDS, SIDEWALK
from ..config import require
from ..worker import in_halves


@dataclass
class RoiConfig:
    x_min: float = -30.0      # m, sensor frame, behind the ego
    x_max: float = 30.0       # m, ahead
    y_min: float = -30.0      # m, right
    y_max: float = 30.0       # m, left
    z_min: float = -5.0       # m, below the sensor (road far below on a downhill)
    z_max: float = 3.0        # m, above the sensor (off-road obstacles for the beam model)
    min_range: float = 2.0    # m, horizontal; closer returns hit the ego vehicle

    def check(self) -> None:
        require(self.x_min < self.x_max and self.y_min < self.y_max and self.z_min < self.z_max,
                "roi", "each *_min must be below its *_max")
        require(self.min_range >= 0, "roi", "min_range must be >= 0 m")


def roi_mask(xyz: np.ndarray, valid: np.ndarray, cfg: RoiConfig, pool: Executor | None = None) -> np.ndarray:
    """Cells inside the ROI box.

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    valid : (H, W) bool, a return in the cell
    pool : optional executor with a free worker (`curbnet.worker.second_thread`): the rows in two
        halves, one on it (the same bits)

    Returns
    -------
    (H, W) bool
    """
    xyz = np.ascontiguousarray(xyz)
    valid = np.ascontiguousarray(valid, dtype=bool)
    f = xyz.dtype.type   # the box in the points' dtype, as NumPy compares a float32 array with a Python float
    out = np.empty(valid.shape, dtype=bool)
    in_halves(pool, 0, valid.shape[0], roi_kernel, xyz, valid, f(cfg.x_min), f(cfg.x_max), f(cfg.y_min),
              f(cfg.y_max), f(cfg.z_min), f(cfg.z_max), f(cfg.min_range ** 2), out)
    return out


@njit(cache=True, nogil=True)
def roi_kernel(xyz, valid, x_min, x_max, y_min, y_max, z_min, z_max, r2_min, out, r0, r1) -> None:
    """Rows r0..r1-1 of out (H, W) bool: valid cells inside the box and at least min_range away, in
    one pass (float32 throughout):

        x_min <= x <= x_max,  y_min <= y <= y_max,  z_min <= z <= z_max,  x^2 + y^2 >= min_range^2
    """
    w = valid.shape[1]
    for r in range(r0, r1):
        for c in range(w):
            x, y, z = xyz[r, c, 0], xyz[r, c, 1], xyz[r, c, 2]
            out[r, c] = (valid[r, c] and x >= x_min and x <= x_max and y >= y_min and y <= y_max
                         and z >= z_min and z <= z_max and x * x + y * y >= r2_min)


def split_on_off(labels: np.ndarray, roi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """On-road (Ground, Road, Road Marking, Sidewalk) and off-road cells inside the ROI.

    Parameters
    ----------
    labels : (H, W) uint8 curbnet ids, 0 = no return
    roi : (H, W) bool

    Returns
    -------
    on_road, off_road : (H, W) bool each; no-return cells are in neither
    """
    on = class_mask(labels, ON_ROAD_IDS)
    return roi & on, roi & ~on & (labels != 0)


def road_rows(on_road: np.ndarray) -> slice:
    """Rows from the highest one holding an on-road cell to the bottom; only these see the road."""
    rows = np.flatnonzero(on_road.any(axis=1))
    return slice(int(rows[0]), on_road.shape[0]) if rows.size else slice(0, 0)


def class_mask(labels: np.ndarray, ids: tuple) -> np.ndarray:
    """(H, W) bool, cells whose label is one of `ids` (labels (H, W) uint8 curbnet ids).

    Consecutive ids (on-road: Ground .. Sidewalk; drivable: Road, Road Marking) are one wrapping
    uint8 subtraction and compare, ~20x faster than a lookup table indexed by the labels; two or
    three scattered ids (a curb's raised side: Ground, Sidewalk) one compare each, OR-ed (0.016
    against 0.13 ms through the table on a 64 x 2240 scan); other id sets use the table through
    np.take (still ~3x faster than table[labels]).
    """
    lo, n = min(ids), len(set(ids))
    if labels.dtype == np.uint8 and max(ids) - lo + 1 == n:
        return np.subtract(labels, lo, dtype=np.uint8) < n      # ids below lo wrap to >= 256 - lo
    if labels.dtype == np.uint8 and n <= 3 and all(0 <= i < 256 for i in ids):
        first, *rest = sorted(set(ids))
        out = labels == first
        for i in rest:
            out |= labels == i
        return out
    lut = np.zeros(256, dtype=bool)                             # (256,) curbnet id -> in ids
    lut[list(ids)] = True
    return np.take(lut, labels)


def drivable_cells(labels: np.ndarray, roi: np.ndarray) -> np.ndarray:
    """(H, W) bool, Road / Road Marking cells inside the ROI (for the road angles' road extent)."""
    return roi & class_mask(labels, DRIVABLE_IDS)


def cell_points(xyz: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(n, 3) points of the mask cells, row-major, as xyz[mask] (np.compress: ~5-15x faster).

    xyz : (H, W, 3) metres; mask : (H, W) bool
    """
    return np.compress(mask.reshape(-1), xyz.reshape(-1, xyz.shape[-1]), axis=0)


@dataclass
class SplitConfig:
    """How a network's classes refine the ground model's split (`split_from_ground`)."""

    veto_confidence: float = 0.3      # 1, class probability above which an off-road class takes back weak ground
                                      # (chosen on validation data: 002 frames 45-49, sim seeds 50000-50003)
    sidewalk_confidence: float = 0.6  # 1, Sidewalk / Ground probability above which ground is not drivable
    road_confidence: float = 0.0      # 1, Road / Road Marking probability at or above which a cell is surely
                                      # road (`sure_road`): a step with such road on both sides is no curb
                                      # (0: off; see docs/results.md, issue 11, for 0.7)
    road_share: float = 0.5           # 1, ...on both sides: both side windows hold at least this share of it
    raised_confidence: float = 0.0    # 1, Sidewalk / Ground probability at or above which a cell is the raised side
                                      # of the faces a ring runs along (features.face_runs; the crossings keep their
                                      # geometric tests; 0: off, no face runs without classes)

    def check(self) -> None:
        require(0 < self.veto_confidence <= 1 and 0 < self.sidewalk_confidence <= 1, "split",
                "veto_confidence and sidewalk_confidence lie in (0, 1]")
        require(0 <= self.road_confidence <= 1 and 0 < self.road_share <= 1, "split",
                "road_confidence lies in [0, 1] (0: off) and road_share in (0, 1]")
        require(0 <= self.raised_confidence <= 1, "split", "raised_confidence lies in [0, 1] (0: off)")


@dataclass
class RoadSplit:
    """The on/off-road split the later stages use."""

    on_road: np.ndarray    # (H, W) bool, on-road cells (road, sidewalk, ground) inside the ROI
    off_road: np.ndarray   # (H, W) bool, other valid cells inside the ROI
    drivable: np.ndarray   # (H, W) bool, road surface (subset of on_road), for the road angles' road extent


def split_from_labels(labels: np.ndarray, roi: np.ndarray) -> RoadSplit:
    """The split by class: on-road classes, other labelled cells, Road / Road Marking (labels (H, W) uint8)."""
    on_road, off_road = split_on_off(labels, roi)
    return RoadSplit(on_road, off_road, drivable_cells(labels, roi))


def sure_road(labels: np.ndarray, confidence: np.ndarray, on_road: np.ndarray, min_confidence: float) -> np.ndarray:
    """(H, W) bool, on-road cells a network calls Road / Road Marking with at least `min_confidence`.

    The features reject a step whose both sides are surely road (features.road_both's test read
    on this road): a crown or a cross-slope change, the no-label detector's main false curbs on
    real streets. Where the network is unsure (a scan unlike its training data) nothing is sure
    road, and the step stands on the geometry alone, as without a network.

    labels : (H, W) uint8 predicted curbnet ids; confidence : (H, W) float, their probability;
    on_road : (H, W) bool, the split's on-road cells
    """
    return on_road & (confidence >= min_confidence) & class_mask(labels, DRIVABLE_IDS)


def raised_cells(labels: np.ndarray, confidence: np.ndarray, min_confidence: float) -> np.ndarray:
    """(H, W) bool, cells a network calls Sidewalk / Ground with at least `min_confidence`: a curb's
    possible raised side (labels (H, W) uint8 predicted curbnet ids, confidence (H, W) their probability)."""
    return (confidence >= min_confidence) & class_mask(labels, (GROUND, SIDEWALK))


def split_from_ground(ground, valid: np.ndarray, roi: np.ndarray, labels: np.ndarray | None = None,
                      confidence: np.ndarray | None = None, cfg: SplitConfig = SplitConfig()) -> RoadSplit:
    """The label-free split: the ground model's ground, refined by a network's classes where it is sure.

    Parameters
    ----------
    ground : curbnet.stages.ground.GroundModel of the scan
    valid, roi : (H, W) bool
    labels : optional (H, W) uint8 curbnet ids predicted by a network
    confidence : (H, W) float in [0, 1], the probability of each predicted label (with labels)
    cfg : the refinement thresholds

    Returns
    -------
    RoadSplit; without labels every ground cell in the ROI is on-road, and the ground model's
    road (no step up from the sensor) drivable; with them, what the network surely calls road is
    drivable too, and what it surely calls sidewalk or ground is not
    """
    on_road = ground.ground & roi
    drivable = ground.road & roi
    if labels is not None:
        sure = confidence >= cfg.veto_confidence                         # (H, W) bool
        on_road = on_road & ~(ground.weak & sure & ~class_mask(labels, ON_ROAD_IDS))
        told = confidence >= cfg.sidewalk_confidence
        side = raised_cells(labels, confidence, cfg.sidewalk_confidence)
        drivable = on_road & (drivable | (told & class_mask(labels, DRIVABLE_IDS))) & ~side
    return RoadSplit(on_road, roi & valid & ~on_road, drivable)
