"""The drop-in detector: a raw scan in, curbs out. The range CNN labels the scan and scores each
cell's curb likelihood; the geometric pipeline runs on its classes, gated and weighted by the score.
"""
from __future__ import annotations

import time
from pathlib import Path

from .detector import CurbDetector, CurbResult, DetectorConfig
from .scan import Scan


class HybridDetector:
    """`CurbDetector` fed by `LabelPredictor`: needs no labels.

    Parameters
    ----------
    config : the geometric stages' config (defaults as in configs/default.yaml)
    checkpoint : a RangeNet checkpoint; None takes the one shipped in curbnet/weights/
    use_score : False keeps the CNN's classes but not its curb score (an ablation)
    predictor : a ready `LabelPredictor` (or anything with `.predict(scan)`); then `checkpoint`
        and `predictor_options` are not used
    predictor_options : keyword arguments of `LabelPredictor` (precision, threads,
        skip_above_deg); by default rows above the horizon are skipped and bfloat16 runs where the
        CPU has AMX (see curbnet.model.predict)
    """

    def __init__(self, config: DetectorConfig | None = None, checkpoint: str | Path | None = None,
                 use_score: bool = True, predictor=None, **predictor_options):
        from .model.predict import LabelPredictor  # torch loads only when the hybrid is used
        self.predictor = predictor or LabelPredictor.from_checkpoint(checkpoint, **predictor_options)
        self.detector = CurbDetector(config)
        self.use_score = use_score

    @property
    def config(self) -> DetectorConfig:
        return self.detector.config

    def reset(self) -> None:
        self.detector.reset()

    def process(self, scan: Scan) -> CurbResult:
        """Detect curbs in a scan; labels on the scan, if any, are not used (the CNN's are)."""
        t0 = time.perf_counter()
        pred_labels, score = self.predictor.predict(scan)                  # (H, W) uint8, (H, W) float32
        cnn_ms = (time.perf_counter() - t0) * 1e3
        result = self.detector.process(scan, pred_labels, score if self.use_score else None)
        result.timings = {"cnn": cnn_ms, **result.timings}
        return result
