"""The drop-in detector: a raw scan in, curbs out, no labels needed.

Per frame: the ground model (curbnet.stages.ground) splits the scan into ground and the rest, with
no training and so on any sensor; RangeNet, reading inputs that mean the same on any sensor (the
ground model's height among them), labels every cell and scores its curb likelihood; the split is
refined by the CNN's classes where the CNN is sure (weak ground that is a vehicle or a wall goes
off-road, sidewalk is told from road for the road angles; ground the geometry supports on its own
stays); the geometric stages run on that split, with the calibrated curb score as evidence: it
weights the fits and relaxes the feature limits where it is confident, it never gates.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .detector import CurbDetector, CurbResult, DetectorConfig
from .scan import Scan
from .stages.roi import raised_cells, split_from_ground, sure_road


class HybridDetector:
    """`CurbDetector` on the ground model's split, refined and scored by `LabelPredictor`: needs no labels.

    Parameters
    ----------
    config : the geometric stages' config (defaults as in configs/default.yaml); its `ground`
        and `split` sections set the ground model and the CNN's refinement
    checkpoint : a RangeNet checkpoint; None takes the one shipped in curbnet/weights/
    use_score : False ignores the CNN's curb score (an ablation)
    use_classes : False keeps the ground model's split as it is (an ablation: no CNN classes)
    use_ground : False splits by the CNN's classes alone, as releases before the ground model
        did (an ablation: no ground model)
    predictor : a ready `LabelPredictor` (or anything with `.predict_all(scan, ground, confidence_at)`
        or `.predict(scan)`); then `checkpoint` and `predictor_options` are not used
    predictor_options : keyword arguments of `LabelPredictor` (precision, threads,
        skip_above_deg); by default rows above the horizon are skipped and bfloat16 runs where the
        CPU has AMX (see curbnet.model.predict)
    """

    def __init__(self, config: DetectorConfig | None = None, checkpoint: str | Path | None = None,
                 use_score: bool = True, predictor=None, use_classes: bool = True, use_ground: bool = True,
                 **predictor_options):
        from .model.predict import LabelPredictor  # torch loads only when the hybrid is used
        self.predictor = predictor or LabelPredictor.from_checkpoint(checkpoint, **predictor_options)
        self.detector = CurbDetector(config)
        self.use_score, self.use_classes, self.use_ground = use_score, use_classes, use_ground

    @property
    def config(self) -> DetectorConfig:
        return self.detector.config

    def reset(self) -> None:
        self.detector.reset()

    def predict(self, scan: Scan, ground):
        """(labels, curb probability, class confidence) of the CNN, each (H, W)."""
        if hasattr(self.predictor, "predict_all"):
            p = self.predictor.predict_all(scan, ground, ground.ground)
            return p.labels, p.curb, p.confidence
        labels, curb = self.predictor.predict(scan)   # a predictor without confidences: taken as sure
        return labels, curb, np.ones(scan.shape, np.float32)

    def process(self, scan: Scan) -> CurbResult:
        """Detect curbs in a scan; labels on the scan, if any, are not used."""
        cfg = self.config
        t0 = time.perf_counter()
        ground = self.detector.ground_of(scan)
        t1 = time.perf_counter()
        labels, score, confidence = self.predict(scan, ground)           # (H, W) uint8, float32, float32
        t2 = time.perf_counter()
        score = score if self.use_score else None
        if self.use_ground:
            split = split_from_ground(ground, scan.valid, scan.valid, labels if self.use_classes else None,
                                      confidence, cfg.split)
            road = None
            if self.use_classes and cfg.split.road_confidence > 0:
                road = sure_road(labels, confidence, split.on_road, cfg.split.road_confidence)
            face_raised = None
            if self.use_classes and cfg.split.raised_confidence > 0:
                face_raised = raised_cells(labels, confidence, cfg.split.raised_confidence)
            unlabelled = scan.with_labels(None)
            t3 = time.perf_counter()
            result = self.detector.process(unlabelled, None, score, split, road, face_raised)
        else:
            t3 = t2
            result = self.detector.process(scan, labels, score)
        refine = (t3 - t2) * 1e3                                         # the CNN's refinement of the split
        result.timings = {"ground": (t1 - t0) * 1e3, "cnn": (t2 - t1) * 1e3, **result.timings}
        result.timings["split"] = result.timings.get("split", 0.0) + refine
        return result
