"""Network input and output: scan -> normalized (C, H, W) tensor; logits -> class ids and curb probability.

RangeNet's six input channels per cell (CHANNELS) mean the same on any sensor and mounting:

    range      metres from the optical centre
    height     metres above the ground in front of the cell in its column (the ground model,
               curbnet.stages.ground): 0 on the road wherever the sensor sits, a curb's height on
               its face, an obstacle's height on it
    slope      dz / (|dr| + 5 cm) to the return one row below (the next beam down), clipped to +-5:
               ~0 on flat ground, large on faces
    ground     1 on ground, 0.5 on weak ground (a step), 0 elsewhere (the ground model)
    intensity  the return's intensity over the median intensity of the scan's ground (1 on a typical
               road): no sensor unit (PandaSet 0..255, KITTI 0..1) survives the ratio
    valid      1 where there is a return

Each is standardized with a mean and std measured on the training scans and stored in the
checkpoint; cells without a return are 0 in every channel after normalization, so the valid
channel alone tells the network where there is nothing. The 3-D baselines (curbnet.model3d) voxelize
points and keep their own layout, POINT_CHANNELS (`raw_channels`).

Intensity unit. Scans carry canonical reflectivity 0..1 (curbnet.sensors.profile). RangeNet's
intensity channel is a ratio within the scan (INTENSITY_RATIO): no unit at all. The points layout
sees intensity in the unit its network was trained in, recorded with its normalization
(`NormStats.intensity_unit`): "pandaset 0..255" (canonical x 255, the default, and what checkpoints
from before the unit was recorded were trained on: PandaSet's raw intensity) or "reflectivity 0..1".
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np
import torch

from ..errors import CurbnetInputError
from ..scan import Scan
from ..stages import ground as ground_mod
from ..worker import in_halves

CHANNELS = ("range", "height", "slope", "ground", "intensity", "valid")
POINT_CHANNELS = ("x", "y", "z", "range", "intensity", "valid")   # curbnet.model3d's point features
LAYOUTS = (CHANNELS, POINT_CHANNELS)
# intensity unit of the points layout -> factor from canonical reflectivity (0..1) to that unit
INTENSITY_UNITS = {"pandaset 0..255": 255.0, "reflectivity 0..1": 1.0}
LEGACY_UNIT = "pandaset 0..255"      # what checkpoints without a recorded unit were trained on
INTENSITY_RATIO = "ratio to the scan's ground median"   # RangeNet's (CHANNELS) intensity: unit-free


def intensity_factor(unit: str, source: str = "normalization") -> float:
    """Factor from canonical reflectivity to `unit` (one of INTENSITY_UNITS)."""
    if unit not in INTENSITY_UNITS:
        raise CurbnetInputError(source, f"intensity unit {unit!r} is not one of {sorted(INTENSITY_UNITS)}")
    return INTENSITY_UNITS[unit]


def model_intensity(scan_intensity: np.ndarray, unit: str) -> np.ndarray:
    """float32 intensity in a network's unit from canonical reflectivity (same shape)."""
    f = intensity_factor(unit)
    return scan_intensity if f == 1.0 else (scan_intensity * np.float32(f)).astype(np.float32, copy=False)


def default_unit(channels: tuple[str, ...]) -> str:
    """The intensity unit a layout's network sees unless recorded otherwise."""
    return INTENSITY_RATIO if tuple(channels) == CHANNELS else LEGACY_UNIT


SLOPE_DR_M = 0.05        # m, added to |dr| in the slope channel (a vertical face: dz / 5 cm)
SLOPE_MAX = 5.0          # 1, |slope| clip
INTENSITY_MAX = 20.0     # 1, clip of the intensity ratio


@dataclass(frozen=True)
class NormStats:
    """Per-channel mean and std, one entry per name in `channels` (CHANNELS or POINT_CHANNELS)."""

    mean: tuple[float, ...]
    std: tuple[float, ...]
    intensity_unit: str | None = None   # the points layout's unit (INTENSITY_UNITS); CHANNELS: INTENSITY_RATIO; None: the layout's default
    channels: tuple[str, ...] = field(default=POINT_CHANNELS)

    def __post_init__(self) -> None:
        if tuple(self.channels) not in LAYOUTS:
            raise CurbnetInputError("normalization", f"unknown input channels {list(self.channels)}")
        if self.intensity_unit is None:
            object.__setattr__(self, "intensity_unit", default_unit(self.channels))
        if tuple(self.channels) == CHANNELS:
            if self.intensity_unit != INTENSITY_RATIO:
                raise CurbnetInputError("normalization", f"RangeNet's intensity is the {INTENSITY_RATIO}, not {self.intensity_unit!r}")
        else:
            intensity_factor(self.intensity_unit)
        if len(self.mean) != len(self.channels) or len(self.std) != len(self.channels):
            raise CurbnetInputError("normalization", f"needs {len(self.channels)} means and stds ({', '.join(self.channels)}), "
                                    f"got {len(self.mean)} and {len(self.std)}")
        if not all(np.isfinite(self.mean)) or not all(s > 0 and np.isfinite(s) for s in self.std):
            raise CurbnetInputError("normalization", "means must be finite and stds positive")

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(C, 1, 1) float32 mean and std, shaped to broadcast over (C, H, W)."""
        return (np.asarray(self.mean, np.float32)[:, None, None], np.asarray(self.std, np.float32)[:, None, None])

    def to_dict(self) -> dict:
        return {"channels": list(self.channels), "mean": list(self.mean), "std": list(self.std),
                "intensity_unit": self.intensity_unit}

    @classmethod
    def from_dict(cls, d: dict, source: str = "normalization", channels: tuple[str, ...] | None = None) -> "NormStats":
        """From a checkpoint's dict; `channels` (if given) is the layout the caller needs."""
        names = tuple(d.get("channels", []))
        if names not in LAYOUTS or (channels is not None and names != tuple(channels)):
            want = list(channels) if channels is not None else [list(c) for c in LAYOUTS]
            raise CurbnetInputError(source, f"input channels {list(names)} differ from curbnet's {want} "
                                            "(a checkpoint of an older release: retrain it with `curbnet train`)")
        unit = str(d.get("intensity_unit", default_unit(names)))   # none recorded: PandaSet's 0..255
        if names != CHANNELS:
            intensity_factor(unit, source)
        return cls(tuple(float(v) for v in d["mean"]), tuple(float(v) for v in d["std"]), unit, names)


def raw_channels(scan: Scan, intensity_unit: str = LEGACY_UNIT) -> np.ndarray:
    """(C, H, W) float32 unnormalized POINT_CHANNELS (x, y, z, range, intensity, valid), intensity in
    `intensity_unit`; 0 where there is no return."""
    xyz = np.moveaxis(scan.xyz, -1, 0)                         # (3, H, W) m, sensor frame
    rng = np.sqrt((xyz * xyz).sum(0))                          # (H, W) m
    inten = model_intensity(scan.intensity, intensity_unit)    # (H, W) in the network's unit
    return np.concatenate([xyz, rng[None], inten[None], scan.valid[None]], 0).astype(np.float32)


def input_rows(scan: Scan, ground: ground_mod.GroundModel | None = None, first_row: int = 0,
               out: np.ndarray | None = None) -> np.ndarray:
    """(H - first_row, W, C) float32 unnormalized CHANNELS of rows first_row.., cell-major; 0 where no return.

    ground : the scan's ground model (computed with the default GroundConfig when None)
    out : optional (H - first_row, W, C) float32 buffer to fill
    """
    if ground is None:
        ground = ground_mod.column_ground(scan.xyz, scan.valid, ground_mod.GroundConfig())
    h, w = scan.shape
    n = h - first_row
    buf = np.empty((n, w, len(CHANNELS)), np.float32) if out is None else out
    valid = scan.valid[first_row:]                                          # (n, W) bool
    xyz = scan.xyz[first_row:]
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    r2 = x * x
    r2 += y * y                                                             # (n, W) m^2, horizontal
    buf[..., 0] = np.sqrt(r2 + z * z)                                       # range, m
    buf[..., 1] = np.clip(ground.height[first_row:], -3.0, 5.0)             # height above the ground, m
    # slope to the row below: dz / (|dr| + SLOPE_DR_M), where both cells have a return
    r = np.sqrt(r2)
    slope = buf[..., 2]
    slope[-1] = 0                                                           # the lowest row has none below
    below = scan.xyz[first_row + 1:]                                        # (n - 1, W, 3) the next beam down
    dz = z[:-1] - below[..., 2]
    dz /= np.abs(r[:-1] - np.hypot(below[..., 0], below[..., 1])) + np.float32(SLOPE_DR_M)
    np.clip(dz, -SLOPE_MAX, SLOPE_MAX, out=dz)
    slope[:-1] = np.where(scan.valid[first_row + 1:], dz, 0)              # (no return below: 0, NaN-proof)
    g = ground.ground[first_row:]
    buf[..., 3] = g
    buf[..., 3] -= 0.5 * ground.weak[first_row:]                            # 1 ground, 0.5 weak, 0 else
    buf[..., 4] = scan.intensity[first_row:] * np.float32(1.0 / scan_intensity_unit(scan, ground))
    np.clip(buf[..., 4], 0, INTENSITY_MAX, out=buf[..., 4])
    buf[..., 5] = valid
    buf[~valid] = 0
    return buf


def scan_intensity_unit(scan: Scan, ground: ground_mod.GroundModel) -> float:
    """The scan's typical ground intensity (median over its ground cells, or all returns), > 0."""
    src = ground.ground if ground.ground.sum() >= 100 else scan.valid
    vals = scan.intensity[src][::7]                                         # a subsample: the median of ~10k
    med = float(np.median(vals)) if vals.size else 0.0
    if med <= 0:
        pos = vals[vals > 0]
        med = float(np.median(pos)) if pos.size else 1.0
    return med


def input_channels(scan: Scan, ground: ground_mod.GroundModel | None = None) -> np.ndarray:
    """(C, H, W) float32 unnormalized CHANNELS of the whole scan (the training samples' `raw`)."""
    return np.ascontiguousarray(np.moveaxis(input_rows(scan, ground), -1, 0))


def compute_stats(raws: Iterable[np.ndarray], intensity_unit: str | None = None,
                  channels: tuple[str, ...] = POINT_CHANNELS) -> NormStats:
    """Mean and std of each channel over the valid cells of (C, H, W) raw arrays (valid: over all cells).

    intensity_unit : the unit of the raws' intensity channel (points layout: `raw_channels`);
        None: the layout's default. channels : the layout (CHANNELS for RangeNet's `input_channels`)."""
    n = 0.0
    s = np.zeros(len(channels))
    s2 = np.zeros(len(channels))
    nall = 0.0
    vsum = 0.0
    for raw in raws:
        valid = raw[-1] > 0                                    # (H, W) bool
        v = raw[:, valid].astype(np.float64)                   # (C, n_valid)
        n += v.shape[1]
        s += v.sum(1)
        s2 += (v * v).sum(1)
        nall += valid.size
        vsum += valid.sum()
    if n == 0:
        raise CurbnetInputError("training scans", "no valid cell to measure normalization on")
    mean = s / n
    std = np.sqrt(np.maximum(s2 / n - mean ** 2, 1e-12))
    p = vsum / nall                                            # share of valid cells
    mean[-1], std[-1] = p, max(np.sqrt(p * (1 - p)), 1e-3)
    return NormStats(tuple(float(v) for v in mean), tuple(float(max(v, 1e-6)) for v in std),
                     intensity_unit or default_unit(channels), tuple(channels))


def normalize(raw: np.ndarray, stats: NormStats) -> np.ndarray:
    """(C, H, W) raw -> standardized float32; the first C-1 channels are 0 where invalid."""
    mean, std = stats.arrays()
    out = (raw - mean) / std
    out[:-1] *= raw[-1] > 0
    return out.astype(np.float32, copy=False)


def denormalize(norm: np.ndarray, stats: NormStats) -> np.ndarray:
    """Inverse of `normalize` (invalid cells come back as 0)."""
    mean, std = stats.arrays()
    valid = (norm[-1] * std[-1, 0, 0] + mean[-1, 0, 0]) > 0.5  # (H, W) bool
    out = norm * std + mean
    out[:-1] *= valid
    out[-1] = valid
    return out.astype(np.float32, copy=False)


def first_row_below(scan: Scan, max_elevation_deg: float, col_step: int = 8) -> int:
    """Index of the first row whose returns mostly lie at or below `max_elevation_deg`
    (curbnet.stages.ground.first_row_below on the scan's points)."""
    return ground_mod.first_row_below(scan.xyz, scan.valid, max_elevation_deg, col_step)


def scan_to_tensor(scan: Scan, stats: NormStats, first_row: int = 0, out: torch.Tensor | None = None,
                   ground: ground_mod.GroundModel | None = None, compiled: bool = True, pool=None) -> torch.Tensor:
    """(C, H - first_row, W) float32 normalized network input of rows first_row.., channels-last in memory.

    Same values as `normalize(input_channels(scan, ground))[:, first_row:]`, built cell-major in one
    buffer so the network gets its channels_last layout without another copy. The per-channel
    scale and shift run over whole rows (the channel vectors tiled W times): torch broadcasts a
    length-6 inner axis slowly. Invalid cells are overwritten, not multiplied, so whatever they hold
    (even NaN) does not leak in.

    out : optional (H - first_row, W, C) float32 contiguous buffer to build into (reused by
        `LabelPredictor`); the result is a view of it.
    ground : the scan's ground model (computed with the default GroundConfig when None)
    compiled : build it in one numba pass (`kernels.build_input`, ~1 ms); False: the NumPy and torch
        passes below (the reference; equal to float32 rounding)
    pool : optional executor with a free worker (`curbnet.worker.second_thread`): with `compiled`,
        the lower half of the rows is built on it (the same values: each cell is built on its own)
    """
    if tuple(stats.channels) != CHANNELS:
        raise CurbnetInputError("network input", f"normalization is for channels {list(stats.channels)}, RangeNet reads {list(CHANNELS)}")
    h, w = scan.shape
    h -= first_row
    c = len(CHANNELS)
    buf = torch.empty((h, w, c)) if out is None else out                 # (h, W, C) cell-major
    mean = np.asarray(stats.mean, np.float32)
    scale = (1.0 / np.asarray(stats.std, np.float32)).astype(np.float32)    # (C,)
    shift = -mean * scale                                                   # (C,)
    if compiled:
        from .kernels import build_input   # numba compiles (or loads its cache) on first use
        if ground is None:
            ground = ground_mod.column_ground(scan.xyz, scan.valid, ground_mod.GroundConfig())
        f = np.float32
        args = (scan.xyz, scan.valid, ground.height, ground.ground, ground.weak, scan.intensity, first_row,
                f(1.0 / scan_intensity_unit(scan, ground)), f(SLOPE_DR_M), f(SLOPE_MAX), f(INTENSITY_MAX),
                scale, shift, buf.numpy())
        in_halves(pool, first_row, first_row + h, build_input, *args)      # rows in two halves
        return buf.permute(2, 0, 1)
    input_rows(scan, ground, first_row, buf.numpy())
    rows = buf.view(h, w * c)
    torch.addcmul(torch.from_numpy(np.tile(shift, w)), rows, torch.from_numpy(np.tile(scale, w)), out=rows)
    fill = np.zeros(c, np.float32)                                          # invalid: 0, valid channel (0 - mean) / std
    fill[-1] = shift[-1]
    buf[torch.from_numpy(~scan.valid[first_row:])] = torch.from_numpy(fill)
    return buf.permute(2, 0, 1)


def decode(logits: torch.Tensor, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell class ids and curb probability from one frame's (K+1, H, W) logits.

    Returns labels (H, W) uint8 curbnet ids 1..K, 0 where invalid, and curb probability
    (H, W) float32 in [0, 1], 0 where invalid.
    """
    return decode_rows(logits.permute(1, 2, 0), valid)


def decode_rows(hwk: torch.Tensor, valid: np.ndarray, first_row: int = 0,
                skipped_label: int = 1, calibration: tuple[float, float] = (1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Class ids and curb probability of a whole scan from the logits of its rows first_row.. .

    Parameters
    ----------
    hwk : (H - first_row, W, K+1) float logits, cell-major (the network's NHWC output)
    valid : (H, W) bool
    first_row : rows above it were not run; their valid cells get `skipped_label`, curb 0
    skipped_label : curbnet id of valid cells in skipped rows (default 1, Unlabelled)
    calibration : (a, b) of the curb probability sigmoid(a * logit + b) (Platt scaling, fitted on
        validation frames: `curbnet.model.calibrate`); (1, 0) is the raw sigmoid

    Returns labels (H, W) uint8, 0 where invalid, and curb probability (H, W) float32, 0 where invalid.
    """
    h, w = valid.shape
    labels = np.zeros((h, w), np.uint8)                                 # (H, W) curbnet ids
    curb = np.zeros((h, w), np.float32)                                 # (H, W) probability
    labels[:first_row] = valid[:first_row] * np.uint8(skipped_label)
    if first_row >= h:
        return labels, curb
    v = valid[first_row:]                                               # (h, W) bool
    ids = hwk[..., :-1].max(-1).indices                                 # (h, W) int64; max() beats argmax() here
    labels[first_row:] = (ids + 1).to(torch.uint8).numpy() * v
    a, b = calibration
    z = hwk[..., -1] if (a, b) == (1.0, 0.0) else hwk[..., -1] * a + b
    torch.sigmoid(z, out=torch.from_numpy(curb[first_row:]))
    curb[first_row:][~v] = 0
    return labels, curb


def class_confidence(hwk: torch.Tensor, where: np.ndarray, first_row: int = 0) -> np.ndarray:
    """(H, W) float32 softmax probability of each cell's most likely class, at `where` cells only.

    hwk : (H - first_row, W, K+1) logits (the curb logit last); where : (H, W) bool, the cells
    to compute (0 elsewhere: the softmax over all cells would cost more than the decode)
    """
    out = np.zeros(where.shape, np.float32)
    sel = where[first_row:]
    if first_row >= where.shape[0] or not sel.any():
        return out
    z = hwk[..., :-1][torch.from_numpy(sel)]                            # (M, K) class logits
    out[first_row:][sel] = torch.softmax(z.float(), -1).max(-1).values.numpy()
    return out
