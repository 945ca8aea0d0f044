"""A detector over a whole sequence: OUT/<frame>.npz per frame, OUT/summary.json and OUT/map.png.

What `curbnet detect` and `curbnet demo` share: the detector built from the command's choice of
labels, the loop over the frames, and the per-stage median timings.
"""
from __future__ import annotations

import json
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import config as config_mod
from .detector import CurbDetector, DetectorConfig, LabelFreeDetector
from .errors import CurbnetInputError
from .io.atomic import RUN_MARKER, run_folder  # noqa: F401  (RUN_MARKER: re-exported)
from .label_modes import LABEL_MODES
from .truth import curb_truth
from .viz.sequence_map import SequenceMap

log = logging.getLogger(__name__)
GEOMETRIC_EXCLUDES = ("registration", "cnn")   # reported apart from the geometric stages


def make_detector(kind: str, cfg: DetectorConfig, checkpoint: Path | None, threads: int):
    """The geometric detector on ground-truth labels ("gt"), the hybrid on RangeNet's predictions
    ("model"), or the geometric detector on the ground model's split, without labels or network ("none").

    threads : the CNN's threads; the geometric stages use at most this many too (config.threads,
        at most 2: with 1, as in a process pool's workers, they run in line)
    """
    if kind not in LABEL_MODES:
        raise ValueError(f"labels must be one of {LABEL_MODES}, got {kind!r}")
    cfg = replace(cfg, threads=max(1, min(cfg.threads, threads)))
    if kind == "gt":
        return CurbDetector(cfg)
    if kind == "none":
        return LabelFreeDetector(cfg)
    import torch
    from .hybrid import HybridDetector
    torch.set_num_threads(threads)
    return HybridDetector(cfg, checkpoint)


def median_ms(timings: list[dict[str, float]]) -> dict[str, float]:
    """Median ms per stage over frames, plus `geometric` (all but GEOMETRIC_EXCLUDES) and `total`."""
    return _per_stage(timings, np.median)


def percentile_ms(timings: list[dict[str, float]], q: float) -> dict[str, float]:
    """The q-th percentile (0-100) of ms per stage over frames, with `geometric` and `total` as in
    `median_ms`: a detector in a stack is judged by its slow frames too."""
    return _per_stage(timings, lambda v: np.percentile(v, q))


def _per_stage(timings: list[dict[str, float]], stat) -> dict[str, float]:
    stages = list(timings[0]) if timings else []
    out = {k: float(stat([t[k] for t in timings])) for k in stages}
    out["geometric"] = float(stat([sum(v for k, v in t.items() if k not in GEOMETRIC_EXCLUDES) for t in timings])) if timings else float("nan")
    out["total"] = float(stat([sum(t.values()) for t in timings])) if timings else float("nan")
    return out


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


def detect_sequence(seq, det, out: Path, labels: str, config, data_name: str, with_map: bool = True, *,
                    sinks=(), progress: bool = True, inputs=None) -> dict:
    """Run `det` over every frame of `seq`: OUT/<frame>.npz, OUT/summary.json and OUT/map.png.

    OUT is written as a whole (`io.atomic.run_folder`): a temp folder beside it replaces it at the
    end, so a failed or killed run leaves OUT as it was. `inputs` (default: the sequence's root
    folder) are folders OUT may not equal, contain or lie inside.
    sinks: more per-frame consumers of the results (the MQTT stream, an MCAP log): each has
    add(scan, result), called after each frame, and close(summary), called in order at the end
    before summary.json is written (a sink may add its own keys). On failure the caller aborts them.
    A sink that writes files into OUT has an attribute `run_folder`: it is set to the folder the run
    writes (the temp folder that becomes OUT), so those files are replaced with the rest.
    `progress=False` hides the per-frame bar (curbnet.fleet's workers run many sequences at once).
    Returns the summary (frames, names, median ms per stage, map counts, the resolved config).
    """
    if inputs is None:
        inputs = [seq.root] if getattr(seq, "root", None) is not None else []
    with run_folder(out, inputs, marker=RUN_MARKER) as tmp:
        for sink in sinks:
            if hasattr(sink, "run_folder"):
                sink.run_folder = tmp
        timings: list[dict[str, float]] = []
        names: list[str] = []
        segments: dict[str, list] = {}   # frame -> its extra curb segments, lists of [x, y] (m, sensor frame)
        seq_map = SequenceMap() if with_map else None
        for scan in tqdm(seq, total=len(seq), desc="detect", unit="frame", disable=True if not progress or len(seq) < 5 else None):
            if labels == "gt" and scan.labels is None:
                raise CurbnetInputError(scan.source or scan.name, "no labels for this frame (--labels gt needs them)")
            r = det.process(scan)
            for sink in sinks:   # first: a live stream's latency counts from here
                sink.add(scan, r)
            if seq_map is not None:  # truth drawn where the data has labels (the hybrid does not use them)
                seq_map.add(scan, r, curb_truth(scan) if scan.labels is not None else None)
            with open(tmp / f"{scan.name}.npz", "wb") as fh:
                np.savez_compressed(fh, curb=r.curb_points.astype(bool), left=r.left, right=r.right,
                                    left_tracked=r.left_tracked, right_tracked=r.right_tracked,
                                    **side_fields(r), **segment_arrays(r.segments))
            timings.append(r.timings)
            names.append(scan.name)
            segments[scan.name] = [np.round(seg, 2).tolist() for seg in r.segments]
        summary = {"data": data_name, "labels": labels, "frames": len(names), "names": names,
                   "median_ms": median_ms(timings), "p90_ms": percentile_ms(timings, 90), "segments": segments,
                   "config": config_mod.to_dict(config)}
        if seq_map is not None:
            summary["map"] = seq_map.counts()   # frames with a fit / track per side, points drawn
            seq_map.save(tmp / "map.png", f"curbnet detect --labels {labels}: {Path(data_name).name}, "
                         f"{len(names)} frames (world frame)")
        for sink in sinks:
            sink.close(summary)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
    return summary
