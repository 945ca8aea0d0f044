"""The rows of the table: every method as a detector with `reset()` / `process(scan)`, and what the
CurbNet paper reports for it (on SemanticKITTI / 3D-Curb, not our data)."""
from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from .. import config as config_mod
from ..baselines import LearnedDetector, SeedDetector, SunDetector, WangDetector, ZhangDetector
from ..detector import DetectorConfig, LabelFreeDetector

WEIGHTS_DIR = Path(__file__).resolve().parents[1] / "weights"
REPORTED = "reported on SemanticKITTI/3D-Curb (CurbNet paper)"
# method key -> (row label, reported precision, reported recall); None: the paper has no such row.
METHODS = {
    "seed": ("seed: geometric pipeline, GT labels (the paper's method)", 0.8782, 0.8695),
    "zhang2018": ("Zhang 2018 style (own road segmentation)", 0.6854, 0.6564),
    "wang2021": ("Wang 2021 style (GT labels)", 0.7209, 0.7013),
    "sun2019": ("Sun 2019 style (GT labels)", 0.6878, 0.6864),
    "learned": ("learned only: CNN curb head >= 0.5", None, None),
    "hybrid": ("no labels: hybrid (ground model + CNN + geometric, curbnet)", None, None),
    "hybrid_no_score": ("ablation: hybrid w/o curb score", None, None),
    "hybrid_no_ground": ("ablation: hybrid w/o ground model (split by CNN classes)", None, None),
    "hybrid_no_classes": ("ablation: hybrid w/o CNN classes (ground model split)", None, None),
    "ground_only": ("no labels, no CNN: geometric on the ground model", None, None),
    "hybrid_no_tracking": ("ablation: hybrid w/o tracking", None, None),
    "hybrid_no_queue": ("ablation: hybrid w/o candidate queue", None, None),
    "unet3d": ("3D U-Net (dense voxels, CPU scale)", 0.7695, 0.7492),
    "cylinder3d": ("Cylinder3D (dense cylinder voxels, CPU scale)", 0.8049, 0.8038),
}

VOXEL3D = ("unet3d", "cylinder3d")   # learned 3-D baselines (curbnet.model3d); weights curbnet/weights/<key>.pt

NOT_RUN = {METHODS[m][0]: METHODS[m][1:] for m in VOXEL3D}   # their rows when not measured: label -> reported (P, R)

PAPER_DRIFT_MAX = {"left": 1.62, "right": 0.87}   # m, the paper's max lateral drift

CNN_METHODS = ("learned", "hybrid", "hybrid_no_score", "hybrid_no_ground", "hybrid_no_classes", "hybrid_no_queue")
HYBRID_ABLATIONS = {   # method -> HybridDetector switches
    "hybrid": {}, "hybrid_no_queue": {}, "hybrid_no_score": {"use_score": False},
    "hybrid_no_ground": {"use_ground": False}, "hybrid_no_classes": {"use_classes": False},
}
TRUE_LABEL, NO_LABEL = "seed", "hybrid"   # the generalization table's pair (table.generalization_table)


class SharedPredictor:
    """Runs the CNN once per scan for all the methods that use it; `ms` is the last real run's time.

    Every hybrid row computes the same ground model (the same config), so the first call's
    prediction serves them all."""

    def __init__(self, predictor):
        self.predictor, self.scan, self.out, self.ms = predictor, None, None, 0.0

    def predict_all(self, scan, ground=None, confidence_at=None):
        if self.scan is not scan:
            t0 = time.perf_counter()
            self.out = self.predictor.predict_all(scan, ground, confidence_at)
            self.ms, self.scan = (time.perf_counter() - t0) * 1e3, scan
        return self.out

    def predict(self, scan):
        p = self.predict_all(scan)
        return p.labels, p.curb


# Methods run in lockstep within one evaluation task (curbnet.evaluate.run): the CNN rows share one
# forward per scan; the geometric ones are cheap beside loading the scans, so they share the loading;
# each learned 3-D net is heavy enough to be a task of its own.
GROUPS = (CNN_METHODS, ("seed", "ground_only", "zhang2018", "wang2021", "sun2019")) + tuple((m,) for m in VOXEL3D)


def method_status(cfg: EvaluateConfig) -> dict[str, str]:
    """Why a configured method cannot run (its weights are missing), by method key; nothing is loaded."""
    status: dict[str, str] = {}
    if any(m in CNN_METHODS for m in cfg.methods):
        from ..model.predict import DEFAULT_CHECKPOINT
        ckpt = Path(cfg.checkpoint) if cfg.checkpoint else DEFAULT_CHECKPOINT
        if not ckpt.is_file():
            status.update({m: "no checkpoint" for m in cfg.methods if m in CNN_METHODS + ("hybrid_no_tracking",)})
    for m in VOXEL3D:
        if m in cfg.methods and not (WEIGHTS_DIR / f"{m}.pt").is_file():
            status[m] = "no checkpoint"
    return status


def runnable(cfg: EvaluateConfig, status: dict[str, str]) -> list[str]:
    """The detectors to run, in the configured order (hybrid_no_tracking is scored from the hybrid's run)."""
    return [m for m in cfg.methods if m != "hybrid_no_tracking" and m not in status]


def method_groups(methods: list[str]) -> list[tuple[str, ...]]:
    """`methods` split into GROUPS (in GROUPS order), each group one task per sequence; empty ones dropped."""
    groups = [tuple(m for m in g if m in methods) for g in GROUPS]
    return [g for g in groups if g]


def build_methods(cfg: EvaluateConfig, methods: list[str] | tuple[str, ...], threads: int | None = None
                  ) -> tuple[dict, SharedPredictor | None]:
    """Detectors by method key for `methods` (all runnable: see method_status), and the CNN they
    share (or None); `threads` torch CPU threads (default cfg.threads)."""
    det_cfg = config_mod.load(DetectorConfig, cfg.detector_config or None)
    threads = cfg.threads if threads is None else threads
    shared = None
    if any(m in CNN_METHODS for m in methods):
        import torch
        from ..model.predict import DEFAULT_CHECKPOINT, LabelPredictor
        torch.set_num_threads(threads)
        shared = SharedPredictor(LabelPredictor.from_checkpoint(Path(cfg.checkpoint) if cfg.checkpoint else DEFAULT_CHECKPOINT))
    dets = {}
    for m in methods:
        if m in VOXEL3D:
            from ..baselines.cylinder3d import Cylinder3dDetector
            from ..baselines.unet3d import Unet3dDetector, Voxel3DConfig
            det_cls = Unet3dDetector if m == "unet3d" else Cylinder3dDetector
            dets[m] = det_cls(WEIGHTS_DIR / f"{m}.pt", Voxel3DConfig(threads=threads))
        elif m == "seed":
            dets[m] = SeedDetector(det_cfg)
        elif m == "zhang2018":
            dets[m] = ZhangDetector()
        elif m == "wang2021":
            dets[m] = WangDetector()
        elif m == "sun2019":
            dets[m] = SunDetector()
        elif m == "learned":
            dets[m] = LearnedDetector(predictor=shared)
        elif m == "ground_only":
            dets[m] = LabelFreeDetector(det_cfg)   # the `ground_only` row: no labels, no CNN
        else:
            from ..hybrid import HybridDetector
            c = replace(det_cfg, queue_frames=1, queue_hold_frames=1, queue_hold_m=0.0) if m == "hybrid_no_queue" else det_cfg
            dets[m] = HybridDetector(c, predictor=shared, **HYBRID_ABLATIONS[m])
    return dets, shared
