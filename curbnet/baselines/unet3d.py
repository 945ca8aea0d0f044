"""3D U-Net baseline (the paper's table row; curbnet.model3d.net_unet3d): a dense voxel
encoder-decoder over a 60.8 x 60.8 x 4 m box at 0.4 x 0.4 x 0.25 m, each voxel predicting the 13
classes plus curb, every cell taking its voxel's curb probability. curb = probability >= 0.5 on
valid cells in the grid; curves are curbnet's RANSAC quadratic per side on those cells, as for
the learned-only row (the network outputs no curves). No tracking. Weights:
curbnet/weights/unet3d.pt (`python train.py --config configs/unet3d.yaml`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..stages.fitting import FitConfig
from ..scan import Scan
from .common import BaselineResult, score_detection, baseline_fit


@dataclass
class Voxel3DConfig:
    threshold: float = 0.5           # curb probability at or above which a cell is curb
    threads: int = 2                 # torch CPU threads
    fitting: FitConfig = field(default_factory=baseline_fit)


class Unet3dDetector:
    """Thresholded 3D U-Net curb head; `checkpoint` None = curbnet/weights/unet3d.pt."""

    name = "3D U-Net (voxel curb head)"
    kind = "unet3d"

    def __init__(self, checkpoint: str | Path | None = None, config: Voxel3DConfig | None = None, predictor=None):
        import torch                                   # loads only when a 3-D baseline is used
        from ..model3d.predict import Voxel3DPredictor
        self.config = config or Voxel3DConfig()
        torch.set_num_threads(self.config.threads)
        self.predictor = predictor or Voxel3DPredictor.from_checkpoint(checkpoint, self.kind)

    def reset(self) -> None:
        pass   # no state

    def process(self, scan: Scan) -> BaselineResult:
        return score_detection(scan, self.predictor, self.config.threshold, self.config.fitting, "net3d")
