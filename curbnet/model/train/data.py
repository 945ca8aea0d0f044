"""Training samples for RangeNet: PandaSet frames and synthetic scans, cached, and their augmentation.

A sample is the raw (unnormalized) input channels, the class ids and the curb target of one scan.
Converting a PandaSet frame (unpickling, organizing, curb truth) takes 1-2 s, so converted frames
are kept in memory and, optionally, in an .npz cache keyed by the source file and the code that
converts it. Augmentation works on raw channels so that the geometry stays consistent.
"""
from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import CurbnetInputError
from ...scan import Scan
from ..inputs import input_channels, raw_channels
from .config import AugmentConfig

log = logging.getLogger(__name__)


KINDS = ("points", "rangenet")   # sample layouts: inputs.POINT_CHANNELS (3-D baselines), inputs.CHANNELS (RangeNet)


@dataclass
class Sample:
    raw: np.ndarray      # (C, H, W) float32 unnormalized channels (inputs.POINT_CHANNELS or CHANNELS, by kind)
    labels: np.ndarray   # (H, W) uint8 curbnet ids, 0 = no return (ignored by the loss)
    curb: np.ndarray     # (H, W) bool curb target
    name: str = ""
    kind: str = "points"  # "points": x, y, z, range, intensity, valid; "rangenet": RangeNet's inputs


def sample_from_scan(scan: Scan, curb: np.ndarray, kind: str = "points") -> Sample:
    if scan.labels is None:
        raise CurbnetInputError(scan.source or scan.name, "training needs labelled scans")
    raw = input_channels(scan) if kind == "rangenet" else raw_channels(scan)
    return Sample(raw, scan.labels.copy(), np.asarray(curb, bool), scan.name, kind)


def _code_key() -> str:
    """Hash of the modules that turn a PandaSet frame into a scan and its truth, so a code change
    refreshes the cache (the cache holds scans; the input channels are computed when loading)."""
    from ... import organize, rings, truth
    from ...io import pandaset
    h = hashlib.sha1()
    for mod in (pandaset, organize, rings, truth):
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:10]


def _save_scans(path: Path, scans: list[Scan], curbs: list[np.ndarray]) -> None:
    from ...io.atomic import atomic_path
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, xyz=np.stack([s.xyz for s in scans]), intensity=np.stack([s.intensity for s in scans]),
                            valid=np.stack([s.valid for s in scans]), labels=np.stack([s.labels for s in scans]),
                            curb=np.stack(curbs))


def _load_scans(path: Path) -> list[tuple[Scan, np.ndarray]]:
    with np.load(path) as d:
        return [(Scan(x, i, v, lab), c) for x, i, v, lab, c in
                zip(d["xyz"], d["intensity"], d["valid"], d["labels"], d["curb"])]


def load_pandaset(root: str | Path, frames: list[int], cache_dir: str | Path | None = None,
                  kind: str = "points") -> list[Sample]:
    """Samples of the listed frame numbers of a PandaSet sequence (missing frame numbers are skipped)."""
    from ...io.pandaset import PandasetSequence
    from ...truth import curb_truth
    seq = PandasetSequence(root)
    index = {seq.frame_index(p): i for i, p in enumerate(seq.frame_paths)}
    key = _code_key() if cache_dir else ""
    out = []
    for k in frames:
        if k not in index:
            continue
        path = seq.frame_paths[index[k]]
        cached = None
        if cache_dir:
            st = path.stat()
            cached = Path(cache_dir) / f"{Path(root).name}_{k:02d}_scan_{key}_{st.st_size}_{int(st.st_mtime)}.npz"
        if cached is not None and cached.is_file():
            (scan, curb), = _load_scans(cached)
        else:
            scan = seq[index[k]]
            curb = curb_truth(scan)
            if cached is not None:
                _save_scans(cached, [scan], [curb])
        s = sample_from_scan(scan, curb, kind)
        s.name = f"{k:02d}"
        out.append(s)
    if not out:
        raise CurbnetInputError(root, f"none of frames {frames[:3]}... exist")
    log.info("loaded %d PandaSet frames from %s", len(out), root)
    return out


def load_sim(scenarios: tuple[str, ...], sequences: int, frames: int, stride: int, seed: int,
             cache_dir: str | Path | None = None, kind: str = "points", variation: str = "default",
             sensors: tuple[str, ...] = ("pandar64",)) -> list[Sample]:
    """Synthetic scans (curbnet.sim) with their exact curb truth.

    For each scenario (a name may repeat), `sequences` sequences of `frames` frames with their own
    seeds (seed + 1000 * i + q) of the given variation (curbnet.sim.scenarios.VARIATIONS); every
    `stride`-th frame is kept (and only those are rendered), so the samples are not near-duplicates.
    Sequence q is seen by sensor profile `sensors[q % len(sensors)]` (curbnet.sensors: "pandar64",
    "hdl64"). The cache holds the scans, keyed by the simulator's code and the sensor.
    """
    from ... import sim
    from ...sim.generate import _frame_rng
    key = f"{variation}_{sim.source_key()}" if cache_dir else ""
    out = []
    for i, name in enumerate(scenarios):
        for q in range(sequences):
            sseed = seed + 1000 * i + q
            sensor = sensors[q % len(sensors)]
            tag = "" if sensor == "pandar64" else f"_{sensor}"        # Pandar64 keeps its old cache names
            cached = Path(cache_dir) / f"sim_{name}_{sseed}_{frames}_{stride}_scans_{key}{tag}.npz" if cache_dir else None
            if cached is not None and cached.is_file():
                pairs = _load_scans(cached)
            else:
                scene = sim.build_scene(name, sseed, frames, variation)
                # each frame has its own generator, so the frames not kept need not be rendered
                pairs = [_truth_curb(sim.render(scene, k, _frame_rng(name, sseed, k), sensor))
                         for k in range(0, frames, stride)]
                if cached is not None:
                    _save_scans(cached, [p[0] for p in pairs], [p[1] for p in pairs])
            for j, (scan, curb) in enumerate(pairs):
                smp = sample_from_scan(scan, curb, kind)
                smp.name = f"sim-{name}-{sseed}{tag}-{j}"
                out.append(smp)
    log.info("simulated %d scans", len(out))
    return out


def _truth_curb(pair):
    scan, truth = pair
    return scan, truth.curb


def augment(s: Sample, rng: np.random.Generator, cfg: AugmentConfig) -> Sample:
    """A randomly rotated, cropped, mirrored, row-dropped, intensity-jittered copy of a sample.

    Rotation and crop are one column gather (rolling by k then cropping at `start` is the window
    start - k of the original), so the full ring is never copied when a crop is asked for.
    RangeNet's inputs do not depend on the heading, so a roll and a mirror only move columns;
    the points layout turns x, y with them (and shifts z by z_shift_m).
    """
    points = s.kind == "points"
    w = s.raw.shape[-1]
    kmax = int(round(cfg.yaw_deg * w / 360.0))
    k = int(rng.integers(-kmax, kmax + 1)) if kmax else 0
    crop = 0 < cfg.crop_width < w
    start = int(rng.integers(w)) if crop else 0
    if crop and cfg.curb_crop_p and rng.random() < cfg.curb_crop_p and s.curb.any():
        curb_cols = np.flatnonzero(s.curb.any(0))                        # columns holding a curb cell
        centre = int(curb_cols[rng.integers(curb_cols.size)])
        start = (centre + k - cfg.crop_width // 2 + int(rng.integers(-cfg.crop_width // 4, cfg.crop_width // 4 + 1))) % w
    cols = (start - k + np.arange(cfg.crop_width if crop else w)) % w     # (w',) source columns
    raw, labels, curb = s.raw[:, :, cols], s.labels[:, cols], s.curb[:, cols]
    if k and points:
        # rolling by k moves azimuth a to a - k * 360 / W: rotate the points by the same angle
        th = np.deg2rad(-k * 360.0 / w)
        x, y = raw[0].copy(), raw[1].copy()
        raw[0], raw[1] = np.cos(th) * x - np.sin(th) * y, np.sin(th) * x + np.cos(th) * y
    if rng.random() < cfg.mirror_p:
        # y -> -y maps azimuth a -> -a, i.e. column c -> W - 1 - c (pandar64.column_azimuth_deg)
        raw, labels, curb = raw[..., ::-1].copy(), labels[:, ::-1].copy(), curb[:, ::-1].copy()
        if points:
            raw[1] *= -1
    valid = raw[-1] > 0                                              # (H, w') bool
    if cfg.z_shift_m and points:
        raw[2] = np.where(valid, raw[2] + rng.uniform(-cfg.z_shift_m, cfg.z_shift_m), 0)
        raw[3] = np.sqrt(raw[0] ** 2 + raw[1] ** 2 + raw[2] ** 2)      # range follows the shifted point
    if cfg.intensity_scale or cfg.intensity_noise:
        gain = np.exp(rng.normal(0, cfg.intensity_scale))
        noise = cfg.intensity_noise if points else cfg.intensity_noise / 10.0   # RangeNet: a ratio (road 1)
        noisy = raw[4] * gain + rng.normal(0, noise, raw[4].shape)
        raw[4] = np.where(valid, np.clip(noisy, 0, None), 0)
    if cfg.intensity_drop_p and rng.random() < cfg.intensity_drop_p:
        # no intensity to go by: every return at the typical level (points: its mean)
        raw[4] = np.where(valid, 1.0 if not points else float(raw[4][valid].mean()) if valid.any() else 0.0, 0)
    if cfg.row_drop_p:
        drop = rng.random(raw.shape[1]) < cfg.row_drop_p              # (H,) bool
        raw[:, drop] = 0
        labels[drop] = 0
        curb[drop] = False
    return Sample(raw.astype(np.float32, copy=False), labels, curb, s.name, s.kind)


def match_intensity(sim: list[Sample], real: list[Sample], num_classes: int = 13, bins: int = 101) -> list[Sample]:
    """Synthetic samples with their intensities mapped, class by class, onto the real distribution.

    The simulator's reflectivities are guesses (its lane markings return ~40, PandaSet's ~4; its
    cars ~14, PandaSet's ~1), and a network that learns them takes wrong cues to real scans.
    Quantile mapping per class keeps each class's ordering (a marking stays brighter than its
    road where it was) and gives it PandaSet's levels; classes absent from `real` keep theirs.
    Returns new samples; the inputs are not changed.
    """
    q = np.linspace(0, 100, bins)
    ch = 4                                                           # inputs.CHANNELS: intensity

    def quantiles(samples):
        out = {}
        for c in range(1, num_classes + 1):
            vals = [s.raw[ch][s.labels == c] for s in samples]
            vals = np.concatenate(vals) if vals else np.zeros(0)
            if vals.size >= bins:
                out[c] = np.percentile(vals, q)                      # (bins,) sensor units
        return out

    qs, qr = quantiles(sim), quantiles(real)
    out = []
    for s in sim:
        raw = s.raw.copy()
        for c in set(qs) & set(qr):
            m = s.labels == c
            if m.any():
                # np.interp needs increasing x: ties in the sim quantiles (discrete levels) are spread
                xs = qs[c] + np.arange(bins) * 1e-6
                raw[ch][m] = np.interp(raw[ch][m], xs, qr[c])
        out.append(Sample(raw, s.labels, s.curb, s.name, s.kind))
    return out


def class_frequencies(samples: list[Sample], num_classes: int = 13) -> np.ndarray:
    """(K,) share of each class id 1..K among the labelled cells."""
    counts = np.zeros(num_classes + 1)
    for s in samples:
        counts += np.bincount(s.labels.reshape(-1), minlength=num_classes + 1)[: num_classes + 1]
    c = counts[1:]
    return c / max(c.sum(), 1)

