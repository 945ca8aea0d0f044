"""Voxel3DPredictor: per-cell classes and curb probability from a 3-D baseline checkpoint."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..model.inputs import raw_channels
from ..scan import Scan
from .checkpoint import WEIGHTS, load_checkpoint
from .points import point_inputs


class Voxel3DPredictor:
    """`predict(scan)` -> (labels (H, W) uint8, curb (H, W) float32); cells outside the grid: 0."""

    def __init__(self, model: torch.nn.Module, cfg, stats, info: dict | None = None):
        self.model, self.cfg, self.stats, self.info = model.eval(), cfg, stats, info or {}

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None, kind: str = "unet3d") -> "Voxel3DPredictor":
        """None = the shipped curbnet/weights/<kind>.pt."""
        model, cfg, stats, blob = load_checkpoint(WEIGHTS / f"{kind}.pt" if path is None else path, kind)
        return cls(model, cfg, stats, {k: blob.get(k) for k in ("code_version", "model", "metrics")})

    def point_logits(self, raw: np.ndarray):
        """(PointSet, (N, 14) logits) of raw (C, H, W) channels over the whole grid."""
        ps = point_inputs(raw, self.stats, self.cfg.grid)
        with torch.inference_mode():
            logits = self.model(torch.from_numpy(ps.feat), torch.from_numpy(ps.idx),
                                torch.zeros(len(ps.cells), dtype=torch.int64), 1, self.cfg.grid.dims)
        return ps, logits

    def predict(self, scan: Scan) -> tuple[np.ndarray, np.ndarray]:
        h, w = scan.shape
        ps, logits = self.point_logits(raw_channels(scan, self.stats.intensity_unit))
        labels = np.zeros(h * w, np.uint8)                                # (H*W,) ids, 0 = no prediction
        curb = np.zeros(h * w, np.float32)                                # (H*W,) probability
        labels[ps.cells] = (logits[:, :-1].argmax(1) + 1).numpy().astype(np.uint8)
        curb[ps.cells] = torch.sigmoid(logits[:, -1]).numpy()
        return labels.reshape(h, w), curb.reshape(h, w)
