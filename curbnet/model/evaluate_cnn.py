"""CNN accuracy: per-class IoU and mIoU over the 13 classes, curb average precision and P/R/F1.

Usage: python -m curbnet.model.evaluate_cnn [--checkpoint PT] [--data DIR] [--frames 50-79]
The default frames are the PandaSet 002 test split, never used in training.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ..classes import NAMES, NUM_CLASSES


@dataclass
class CnnMetrics:
    """Accumulates a confusion matrix and curb scores over frames; `result()` gives the numbers."""

    conf: np.ndarray = field(default_factory=lambda: np.zeros((NUM_CLASSES, NUM_CLASSES), np.int64))  # (true, pred)
    scores: list = field(default_factory=list)   # per frame (n,) float32 curb probability, valid cells
    truths: list = field(default_factory=list)   # per frame (n,) bool curb truth, valid cells
    frames: int = 0

    def add(self, labels_true: np.ndarray, labels_pred: np.ndarray, curb_true: np.ndarray,
            curb_score: np.ndarray, valid: np.ndarray) -> None:
        """One frame: (H, W) true / predicted ids (1..13), curb truth, curb probability, valid mask."""
        m = valid & (labels_true > 0) & (labels_pred > 0)
        t = labels_true[m].astype(np.int64) - 1
        p = labels_pred[m].astype(np.int64) - 1
        self.conf += np.bincount(t * NUM_CLASSES + p, minlength=NUM_CLASSES ** 2).reshape(NUM_CLASSES, NUM_CLASSES)
        self.scores.append(curb_score[valid].astype(np.float32))
        self.truths.append(curb_true[valid].astype(bool))
        self.frames += 1

    def result(self, threshold: float = 0.5) -> dict:
        tp = np.diag(self.conf).astype(float)
        union = self.conf.sum(0) + self.conf.sum(1) - tp
        iou = np.where(union > 0, tp / np.maximum(union, 1), np.nan)       # (13,) NaN: class absent and never predicted
        score = np.concatenate(self.scores) if self.scores else np.zeros(0, np.float32)
        truth = np.concatenate(self.truths) if self.truths else np.zeros(0, bool)
        pred = score >= threshold
        ctp = int((pred & truth).sum())
        prec = ctp / max(int(pred.sum()), 1)
        rec = ctp / max(int(truth.sum()), 1)
        return {
            "frames": self.frames,
            "iou": {NAMES[c + 1]: (None if np.isnan(iou[c]) else float(iou[c])) for c in range(NUM_CLASSES)},
            "miou": float(np.nanmean(iou)) if np.isfinite(iou).any() else 0.0,
            "classes_in_miou": int(np.isfinite(iou).sum()),
            "accuracy": float(tp.sum() / max(self.conf.sum(), 1)),
            "curb_ap": average_precision(score, truth),
            "curb_precision": prec, "curb_recall": rec,
            "curb_f1": 2 * prec * rec / max(prec + rec, 1e-12),
            "curb_points": int(truth.sum()), "threshold": threshold,
        }


def average_precision(score: np.ndarray, truth: np.ndarray) -> float:
    """Area under the precision-recall curve as a step sum over distinct score thresholds."""
    if truth.sum() == 0:
        return float("nan")
    order = np.argsort(-score, kind="stable")
    s, t = score[order], truth[order]
    tp = np.cumsum(t)
    fp = np.cumsum(~t)
    last = np.append(s[1:] != s[:-1], True)        # the last entry of each group of equal scores
    tp, fp = tp[last], fp[last]
    precision = tp / (tp + fp)
    recall = tp / truth.sum()
    return float(np.sum(np.diff(np.concatenate([[0.0], recall])) * precision))


def evaluate(predictor, frames: Iterable) -> dict:
    """Metrics of a LabelPredictor over (scan, curb_truth (H, W) bool) pairs of labelled scans."""
    acc = CnnMetrics()
    for scan, curb in frames:
        labels, score = predictor.predict(scan)
        acc.add(scan.labels, labels, curb, score, scan.valid)
    return acc.result()


def evaluate_pandaset(root, frames: str = "50-79", checkpoint=None) -> dict:
    """Metrics on the listed PandaSet frames (default: the 002 test split)."""
    from ..io.pandaset import PandasetSequence
    from ..truth import curb_truth
    from ..config import parse_frames
    from .predict import LabelPredictor
    pred = LabelPredictor.from_checkpoint(checkpoint, skip_above_deg=None)  # score the network on every row
    seq = PandasetSequence(root)
    want = set(parse_frames(frames))
    scans = (seq[i] for i, p in enumerate(seq.frame_paths) if seq.frame_index(p) in want)
    return evaluate(pred, ((s, curb_truth(s)) for s in scans))


def format_table(r: dict) -> str:
    """A markdown table of the metrics."""
    rows = ["| metric | value |", "|---|---|"]
    rows += [f"| IoU {k} | {'n/a' if v is None else f'{v:.3f}'} |" for k, v in r["iou"].items()]
    rows += [f"| **mIoU** ({r['classes_in_miou']} classes present) | **{r['miou']:.3f}** |",
             f"| cell accuracy | {r['accuracy']:.3f} |",
             f"| curb AP | {r['curb_ap']:.3f} |",
             f"| curb P / R / F1 @ {r['threshold']} | {r['curb_precision']:.3f} / {r['curb_recall']:.3f} / {r['curb_f1']:.3f} |"]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    from ..io import data_root
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=None, help="default: the shipped curbnet/weights/rangenet.pt")
    ap.add_argument("--data", default=str(data_root() / "pandaset" / "002"))
    ap.add_argument("--frames", default="50-79")
    ap.add_argument("--json", default=None, help="also write the metrics here")
    args = ap.parse_args(argv)
    r = evaluate_pandaset(args.data, args.frames, args.checkpoint)
    print(format_table(r))
    if args.json:
        from ..io.atomic import atomic_path
        with atomic_path(args.json) as tmp:
            tmp.write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
