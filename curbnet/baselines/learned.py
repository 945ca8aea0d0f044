"""Learned only: the range CNN's curb head, thresholded; no geometry.

curb = curb_score >= 0.5 on valid cells (`LabelPredictor.predict`). For the drift columns each
side also gets curbnet's RANSAC quadratic on those cells (left / right by the sign of y, the
innermost per 2 m of x, 0.15 m residual): the network itself outputs no curves. No tracking.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..stages.fitting import FitConfig
from ..scan import Scan
from .common import BaselineResult, score_detection, baseline_fit


@dataclass
class LearnedConfig:
    threshold: float = 0.5           # curb probability at or above which a cell is curb
    fitting: FitConfig = field(default_factory=baseline_fit)


class LearnedDetector:
    """Thresholded CNN curb score; `predictor` is a `LabelPredictor` (or anything with `.predict(scan)`)."""

    name = "learned only (CNN curb head)"

    def __init__(self, predictor=None, checkpoint=None, config: LearnedConfig | None = None):
        if predictor is None:
            from ..model.predict import LabelPredictor   # torch loads only when used
            predictor = LabelPredictor.from_checkpoint(checkpoint)
        self.predictor = predictor
        self.config = config or LearnedConfig()

    def reset(self) -> None:
        pass   # no state

    def process(self, scan: Scan) -> BaselineResult:
        return score_detection(scan, self.predictor, self.config.threshold, self.config.fitting, "cnn")
