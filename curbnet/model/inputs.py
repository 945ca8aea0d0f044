"""Network input and output: scan -> normalized (C, H, W) tensor; logits -> class ids and curb probability.

Six input channels per cell: x, y, z (metres, sensor frame), range (metres), intensity and the
valid mask. Each is standardized with a mean and std measured on the training scans and stored in
the checkpoint; cells without a return are 0 in every channel after normalization, so the valid
channel alone tells the network where there is nothing.

Intensity unit. Scans carry canonical reflectivity 0..1 (curbnet.sensors.profile); a network sees
intensity in the unit it was trained in, recorded with its normalization (`NormStats.intensity_unit`):
"pandaset 0..255" (canonical x 255, the default, and what checkpoints from before the unit was
recorded were trained on: PandaSet's raw intensity) or "reflectivity 0..1" (canonical as it is).
PandaSet's integer intensities survive i / 255 * 255 exactly, so the shipped RangeNet sees the
very values it was trained on.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import torch

from ..errors import CurbnetInputError
from ..scan import Scan

CHANNELS = ("x", "y", "z", "range", "intensity", "valid")
# intensity unit -> factor from canonical reflectivity (0..1) to that unit
INTENSITY_UNITS = {"pandaset 0..255": 255.0, "reflectivity 0..1": 1.0}
LEGACY_UNIT = "pandaset 0..255"   # what checkpoints without a recorded unit were trained on


def intensity_factor(unit: str, source: str = "normalization") -> float:
    """Factor from canonical reflectivity to `unit` (one of INTENSITY_UNITS)."""
    if unit not in INTENSITY_UNITS:
        raise CurbnetInputError(source, f"intensity unit {unit!r} is not one of {sorted(INTENSITY_UNITS)}")
    return INTENSITY_UNITS[unit]


def model_intensity(scan_intensity: np.ndarray, unit: str) -> np.ndarray:
    """float32 intensity in a network's unit from canonical reflectivity (same shape)."""
    f = intensity_factor(unit)
    return scan_intensity if f == 1.0 else (scan_intensity * np.float32(f)).astype(np.float32, copy=False)


@dataclass(frozen=True)
class NormStats:
    """Per-channel mean and std, one entry per name in CHANNELS."""

    mean: tuple[float, ...]
    std: tuple[float, ...]
    intensity_unit: str = LEGACY_UNIT  # the unit of the intensity channel (INTENSITY_UNITS)

    def __post_init__(self) -> None:
        intensity_factor(self.intensity_unit)
        if len(self.mean) != len(CHANNELS) or len(self.std) != len(CHANNELS):
            raise CurbnetInputError("normalization", f"needs {len(CHANNELS)} means and stds ({', '.join(CHANNELS)}), "
                                    f"got {len(self.mean)} and {len(self.std)}")
        if not all(np.isfinite(self.mean)) or not all(s > 0 and np.isfinite(s) for s in self.std):
            raise CurbnetInputError("normalization", "means must be finite and stds positive")

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(C, 1, 1) float32 mean and std, shaped to broadcast over (C, H, W)."""
        return (np.asarray(self.mean, np.float32)[:, None, None], np.asarray(self.std, np.float32)[:, None, None])

    def to_dict(self) -> dict:
        return {"channels": list(CHANNELS), "mean": list(self.mean), "std": list(self.std),
                "intensity_unit": self.intensity_unit}

    @classmethod
    def from_dict(cls, d: dict, source: str = "normalization") -> "NormStats":
        """From a checkpoint's dict; one without `intensity_unit` was trained on PandaSet's 0..255."""
        if list(d.get("channels", [])) != list(CHANNELS):
            raise CurbnetInputError(source, f"input channels {d.get('channels')} differ from curbnet's {list(CHANNELS)}")
        unit = str(d.get("intensity_unit", LEGACY_UNIT))
        intensity_factor(unit, source)
        return cls(tuple(float(v) for v in d["mean"]), tuple(float(v) for v in d["std"]), unit)


def raw_channels(scan: Scan, intensity_unit: str = LEGACY_UNIT) -> np.ndarray:
    """(C, H, W) float32 unnormalized channels in CHANNELS order, intensity in `intensity_unit`;
    0 where there is no return."""
    xyz = np.moveaxis(scan.xyz, -1, 0)                         # (3, H, W) m, sensor frame
    rng = np.sqrt((xyz * xyz).sum(0))                          # (H, W) m
    inten = model_intensity(scan.intensity, intensity_unit)    # (H, W) in the network's unit
    return np.concatenate([xyz, rng[None], inten[None], scan.valid[None]], 0).astype(np.float32)


def compute_stats(raws: Iterable[np.ndarray], intensity_unit: str = LEGACY_UNIT) -> NormStats:
    """Mean and std of each channel over the valid cells of (C, H, W) raw arrays (valid: over all cells);
    `intensity_unit` is the unit the raws' intensity channel is in (`raw_channels`)."""
    n = 0.0
    s = np.zeros(len(CHANNELS))
    s2 = np.zeros(len(CHANNELS))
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
    return NormStats(tuple(float(v) for v in mean), tuple(float(max(v, 1e-6)) for v in std), intensity_unit)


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
    """Index of the first row whose returns mostly lie at or below `max_elevation_deg`.

    Rows are highest beam first, so every row before it looks above that elevation (or has no
    return at all). Measured on every `col_step`-th column of the scan itself, so it holds for any
    sensor and mounting; returns H when no row qualifies.
    """
    xyz = scan.xyz[:, ::col_step]                                      # (H, W / step, 3) m, sensor frame
    v = scan.valid[:, ::col_step]                                      # (H, W / step) bool
    with np.errstate(invalid="ignore"):                                # invalid cells may hold anything
        up = xyz[..., 2] > np.float32(np.tan(np.radians(max_elevation_deg))) * np.hypot(xyz[..., 0], xyz[..., 1])
    n = v.sum(1)                                                       # (H,) returns per row
    low = (n > 0) & (2 * (up & v).sum(1) <= n)                         # (H,) bool, mostly at or below
    return int(np.argmax(low)) if low.any() else scan.shape[0]


def scan_to_tensor(scan: Scan, stats: NormStats, first_row: int = 0, out: torch.Tensor | None = None) -> torch.Tensor:
    """(C, H - first_row, W) float32 normalized network input of rows first_row.., channels-last in memory.

    Same values as `normalize(raw_channels(scan, stats.intensity_unit), stats)[:, first_row:]`, built cell-major in one buffer
    so the network gets its channels_last layout without another copy. The per-channel scale and
    shift run over whole rows (the channel vectors tiled W times): torch broadcasts a length-6
    inner axis slowly. Invalid cells are overwritten, not multiplied, so whatever they hold
    (even NaN) does not leak in.

    out : optional (H - first_row, W, C) float32 contiguous buffer to build into (reused by
        `LabelPredictor`); the result is a view of it.
    """
    h, w = scan.shape
    h -= first_row
    c = len(CHANNELS)
    buf = torch.empty((h, w, c)) if out is None else out                 # (h, W, C) cell-major
    xyz = torch.from_numpy(scan.xyz[first_row:])                           # (h, W, 3) m, sensor frame
    valid = torch.from_numpy(scan.valid[first_row:])                       # (h, W) bool
    rng = torch.linalg.vector_norm(xyz, dim=-1, keepdim=True)               # (h, W, 1) m
    inten = torch.from_numpy(model_intensity(scan.intensity[first_row:], stats.intensity_unit))  # (h, W)
    torch.cat([xyz, rng, inten[..., None], valid[..., None]], -1, out=buf)
    mean = np.asarray(stats.mean, np.float32)
    scale = (1.0 / np.asarray(stats.std, np.float32)).astype(np.float32)    # (C,)
    shift = -mean * scale                                                   # (C,)
    rows = buf.view(h, w * c)
    torch.addcmul(torch.from_numpy(np.tile(shift, w)), rows, torch.from_numpy(np.tile(scale, w)), out=rows)
    fill = np.zeros(c, np.float32)                                          # invalid: 0, valid channel (0 - mean) / std
    fill[-1] = shift[-1]
    buf[~valid] = torch.from_numpy(fill)
    return buf.permute(2, 0, 1)


def decode(logits: torch.Tensor, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell class ids and curb probability from one frame's (K+1, H, W) logits.

    Returns labels (H, W) uint8 curbnet ids 1..K, 0 where invalid, and curb probability
    (H, W) float32 in [0, 1], 0 where invalid.
    """
    return decode_rows(logits.permute(1, 2, 0), valid)


def decode_rows(hwk: torch.Tensor, valid: np.ndarray, first_row: int = 0,
                skipped_label: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Class ids and curb probability of a whole scan from the logits of its rows first_row.. .

    Parameters
    ----------
    hwk : (H - first_row, W, K+1) float logits, cell-major (the network's NHWC output)
    valid : (H, W) bool
    first_row : rows above it were not run; their valid cells get `skipped_label`, curb 0
    skipped_label : curbnet id of valid cells in skipped rows (default 1, Unlabelled)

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
    torch.sigmoid(hwk[..., -1], out=torch.from_numpy(curb[first_row:]))
    curb[first_row:][~v] = 0
    return labels, curb
