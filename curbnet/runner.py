"""A detector over a whole sequence: OUT/<frame>.npz per frame, OUT/summary.json and OUT/map.png.

What `curbnet detect` and `curbnet demo` share: the detector built from the command's choice of
labels, the loop over the frames, and the per-stage median timings.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import config as config_mod
from .detector import CurbDetector, DetectorConfig
from .errors import CurbnetInputError
from .io.atomic import atomic_path
from .truth import curb_truth
from .viz.sequence_map import SequenceMap

log = logging.getLogger(__name__)
GEOMETRIC_EXCLUDES = ("registration", "cnn")   # reported apart from the geometric stages


def make_detector(kind: str, cfg: DetectorConfig, checkpoint: Path | None, threads: int):
    """The geometric detector on ground-truth labels ("gt"), or the hybrid on RangeNet's predictions ("model")."""
    if kind == "gt":
        return CurbDetector(cfg)
    import torch
    from .hybrid import HybridDetector
    torch.set_num_threads(threads)
    return HybridDetector(cfg, checkpoint)


def median_ms(timings: list[dict[str, float]]) -> dict[str, float]:
    """Median ms per stage over frames, plus `geometric` (all but GEOMETRIC_EXCLUDES) and `total`."""
    stages = list(timings[0]) if timings else []
    med = {k: float(np.median([t[k] for t in timings])) for k in stages}
    med["geometric"] = float(np.median([sum(v for k, v in t.items() if k not in GEOMETRIC_EXCLUDES) for t in timings])) if timings else float("nan")
    med["total"] = float(np.median([sum(t.values()) for t in timings])) if timings else float("nan")
    return med


def side_fields(r) -> dict[str, np.ndarray]:
    """The per-side npz fields beyond the fits: support (2,), tracked covariance (3, 3), confidence ()."""
    out = {}
    for side in ("left", "right"):
        out[f"{side}_support"] = np.asarray(getattr(r, f"{side}_support"), np.float64)
        out[f"{side}_cov"] = np.asarray(getattr(r, f"{side}_cov"), np.float64)
        out[f"{side}_conf"] = np.float64(getattr(r, f"{side}_conf"))
    return out


def segment_arrays(segments: list) -> dict[str, np.ndarray]:
    """The extra curb segments as npz arrays: `segments` (V, 2) float64 vertices (m, sensor frame),
    `segment_id` (V,) int64, the polyline each vertex belongs to (0.., vertices in order)."""
    if not segments:
        return {"segments": np.zeros((0, 2)), "segment_id": np.zeros(0, np.int64)}
    return {"segments": np.concatenate(segments).astype(np.float64),
            "segment_id": np.repeat(np.arange(len(segments)), [len(s) for s in segments]).astype(np.int64)}


def detect_sequence(seq, det, out: Path, labels: str, config, data_name: str, with_map: bool = True) -> dict:
    """Run `det` over every frame of `seq`: OUT/<frame>.npz, OUT/summary.json and OUT/map.png.

    Returns the summary (frames, names, median ms per stage, map counts, the resolved config).
    """
    timings: list[dict[str, float]] = []
    names: list[str] = []
    segments: dict[str, list] = {}   # frame -> its extra curb segments, lists of [x, y] (m, sensor frame)
    seq_map = SequenceMap() if with_map else None
    for scan in tqdm(seq, total=len(seq), desc="detect", unit="frame", disable=len(seq) < 5):
        if labels == "gt" and scan.labels is None:
            raise CurbnetInputError(scan.source or scan.name, "no labels for this frame (--labels gt needs them)")
        r = det.process(scan)
        if seq_map is not None:  # truth drawn where the data has labels (the hybrid does not use them)
            seq_map.add(scan, r, curb_truth(scan) if scan.labels is not None else None)
        with atomic_path(out / f"{scan.name}.npz") as tmp:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, curb=r.curb_points.astype(bool), left=r.left, right=r.right,
                                    left_tracked=r.left_tracked, right_tracked=r.right_tracked,
                                    **side_fields(r), **segment_arrays(r.segments))
        timings.append(r.timings)
        names.append(scan.name)
        segments[scan.name] = [np.round(seg, 2).tolist() for seg in r.segments]
    summary = {"data": data_name, "labels": labels, "frames": len(names), "names": names,
               "median_ms": median_ms(timings), "segments": segments, "config": config_mod.to_dict(config)}
    if seq_map is not None:
        summary["map"] = seq_map.counts()   # frames with a fit / track per side, points drawn
        seq_map.save(out / "map.png", f"curbnet detect --labels {labels}: {Path(data_name).name}, "
                     f"{len(names)} frames (world frame)")
    with atomic_path(out / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1))
    return summary
