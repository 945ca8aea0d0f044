"""Scan: one organized lidar frame, (H, W) cells in the sensor frame, and its map to input points."""
from __future__ import annotations

import copy

from dataclasses import dataclass, field

import numpy as np

from .errors import CurbnetInputError


@dataclass
class Scan:
    """An organized range image.

    Sensor frame: x forward, y left, z up, metres, origin at the lidar's optical centre.
    Row 0 is the highest beam; columns follow azimuth (see `pandar64.column_azimuth_deg`).
    Cells without a return have ``valid == False`` and xyz == 0 (never NaN in memory).

    Every input point the scan was built from keeps its cell: ``point_cell[i]`` is the flat
    (row-major) cell index of input point i wherever ``point_has_cell[i]``; a cell holds the
    nearest of the points that fell into it, so several points may share one cell.
    """

    xyz: np.ndarray                  # (H, W, 3) float32 metres, sensor frame; 0 where no return
    intensity: np.ndarray            # (H, W) float32, canonical reflectivity 0..1 (curbnet.sensors.profile)
    valid: np.ndarray                # (H, W) bool, a return in this cell
    labels: np.ndarray | None = None  # (H, W) uint8 curbnet class ids 1..13, 0 where no return
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) float64 sensor -> world
    timestamp: float = 0.0           # seconds
    point_cell: np.ndarray | None = None      # (N,) int64 flat cell index of each input point
    point_has_cell: np.ndarray | None = None  # (N,) bool, the input point was placed in a cell
    name: str = ""                   # frame stem, e.g. "00"
    source: str = ""                 # file the scan was read from, for error messages
    sensor: str = ""                 # sensor profile name (curbnet.sensors), "" when not known

    def __post_init__(self) -> None:
        # Row-major memory for every per-cell array: the stages' whole-array passes (and the CNN's
        # input copy) run several times slower over strided views (a pypcd4 read is column-major).
        for name in ("xyz", "intensity", "valid", "labels"):
            a = getattr(self, name)
            if isinstance(a, np.ndarray) and not a.flags.c_contiguous:
                setattr(self, name, np.ascontiguousarray(a))
        self.validate()

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape  # type: ignore[return-value]

    @property
    def range(self) -> np.ndarray:
        """(H, W) float32 metres, Euclidean range from the optical centre; 0 where no return."""
        return np.linalg.norm(self.xyz, axis=-1)

    @property
    def num_points(self) -> int:
        """N, the number of input points (H*W for scans read from the organized layout)."""
        return int(self.point_cell.shape[0]) if self.point_cell is not None else self.valid.size

    def validate(self) -> None:
        """Raise CurbnetInputError on wrong shapes, dtypes or non-finite values."""
        src = self.source or self.name or None
        if self.valid.ndim != 2 or self.valid.dtype != np.bool_:
            raise CurbnetInputError(src, f"valid mask must be a 2-D bool array, got {self.valid.dtype} {self.valid.shape}")
        h, w = self.valid.shape
        if self.xyz.shape != (h, w, 3) or self.xyz.dtype != np.float32:
            raise CurbnetInputError(src, f"xyz must be float32 ({h}, {w}, 3), got {self.xyz.dtype} {self.xyz.shape}")
        if self.intensity.shape != (h, w) or self.intensity.dtype != np.float32:
            raise CurbnetInputError(src, f"intensity must be float32 ({h}, {w}), got {self.intensity.dtype} {self.intensity.shape}")
        self._validate_labels(src)
        if not np.isfinite(self.xyz[self.valid]).all() or not np.isfinite(self.intensity[self.valid]).all():
            raise CurbnetInputError(src, "non-finite xyz or intensity in a valid cell")
        if np.asarray(self.pose).shape != (4, 4) or not np.isfinite(self.pose).all():
            raise CurbnetInputError(src, "pose must be a finite 4x4 matrix")
        if (self.point_cell is None) != (self.point_has_cell is None):
            raise CurbnetInputError(src, "point_cell and point_has_cell go together")
        if self.point_cell is not None:
            if self.point_cell.shape != self.point_has_cell.shape or self.point_has_cell.dtype != np.bool_:
                raise CurbnetInputError(src, "point_cell and point_has_cell must be (N,) int and bool")
            placed = self.point_cell[self.point_has_cell]
            if placed.size and (placed.min() < 0 or placed.max() >= h * w):
                raise CurbnetInputError(src, "point_cell index out of range")

    def _validate_labels(self, src) -> None:
        h, w = self.valid.shape
        if self.labels is not None and (self.labels.shape != (h, w) or self.labels.dtype != np.uint8):
            raise CurbnetInputError(src, f"labels must be uint8 ({h}, {w}), got {self.labels.dtype} {self.labels.shape}")
        if self.labels is not None and self.labels.max(initial=0) > 13:
            raise CurbnetInputError(src, f"labels hold id {int(self.labels.max())}, curbnet ids are 0..13")

    def to_points(self, per_cell: np.ndarray, fill=0) -> np.ndarray:
        """Map a per-cell array (H, W, ...) to the input points (N, ...); `fill` where a point has no cell."""
        flat = per_cell.reshape((-1,) + per_cell.shape[2:])
        if self.point_cell is None:  # organized input: points are the cells, row-major
            return flat.copy()
        if per_cell.ndim == 2:   # one value a cell (the detector's curb): one compiled pass, 2.5x faster
            from .organize_kernels import cells_to_points
            out = np.empty(self.num_points, dtype=per_cell.dtype)
            cells_to_points(flat, self.point_cell, self.point_has_cell, np.array(fill, dtype=per_cell.dtype), out)
            return out
        out = np.full((self.num_points,) + per_cell.shape[2:], fill, dtype=per_cell.dtype)
        out[self.point_has_cell] = flat[self.point_cell[self.point_has_cell]]
        return out

    def with_labels(self, labels: np.ndarray | None) -> "Scan":
        """A copy sharing arrays, with other labels (for example a network's predictions).

        Only the new labels are checked: the shared arrays passed `validate` when this scan was
        made (its finiteness test alone costs ~10 ms a Pandar64 frame, once per frame is enough)."""
        new = copy.copy(self)
        new.labels = labels if labels is None or labels.flags.c_contiguous else np.ascontiguousarray(labels)
        new._validate_labels(self.source or self.name or None)
        return new
