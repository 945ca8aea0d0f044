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
from ..inputs import raw_channels
from .config import AugmentConfig

log = logging.getLogger(__name__)


@dataclass
class Sample:
    raw: np.ndarray      # (C, H, W) float32 unnormalized channels (inputs.CHANNELS)
    labels: np.ndarray   # (H, W) uint8 curbnet ids, 0 = no return (ignored by the loss)
    curb: np.ndarray     # (H, W) bool curb target
    name: str = ""


def sample_from_scan(scan: Scan, curb: np.ndarray) -> Sample:
    if scan.labels is None:
        raise CurbnetInputError(scan.source or scan.name, "training needs labelled scans")
    return Sample(raw_channels(scan), scan.labels.copy(), np.asarray(curb, bool), scan.name)


def _code_key() -> str:
    """Hash of the modules that turn a PandaSet frame into a sample, so a code change refreshes the cache."""
    from ... import organize, rings, truth
    from ...io import pandaset
    h = hashlib.sha1()
    for mod in (pandaset, organize, rings, truth):
        h.update(Path(mod.__file__).read_bytes())
    return h.hexdigest()[:10]


def load_pandaset(root: str | Path, frames: list[int], cache_dir: str | Path | None = None) -> list[Sample]:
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
            cached = Path(cache_dir) / f"{Path(root).name}_{k:02d}_{key}_{st.st_size}_{int(st.st_mtime)}.npz"
            if cached.is_file():
                d = np.load(cached)
                out.append(Sample(d["raw"], d["labels"], d["curb"], f"{k:02d}"))
                continue
        scan = seq[index[k]]
        s = sample_from_scan(scan, curb_truth(scan))
        out.append(s)
        if cached is not None:
            from ...io.atomic import atomic_path
            with atomic_path(cached) as tmp:
                np.savez_compressed(tmp, raw=s.raw, labels=s.labels, curb=s.curb)
    if not out:
        raise CurbnetInputError(root, f"none of frames {frames[:3]}... exist")
    log.info("loaded %d PandaSet frames from %s", len(out), root)
    return out


def load_sim(scenarios: tuple[str, ...], sequences: int, frames: int, stride: int, seed: int,
             cache_dir: str | Path | None = None) -> list[Sample]:
    """Synthetic scans (curbnet.sim) with their exact curb truth.

    For each scenario (a name may repeat), `sequences` sequences of `frames` frames with their own
    seeds; every `stride`-th frame is kept, so the samples are not near-duplicates.
    """
    from ... import sim
    key = sim.source_key() if cache_dir else ""
    out = []
    for i, name in enumerate(scenarios):
        for q in range(sequences):
            sseed = seed + 1000 * i + q
            cached = Path(cache_dir) / f"sim_{name}_{sseed}_{frames}_{stride}_{key}.npz" if cache_dir else None
            if cached is not None and cached.is_file():
                d = np.load(cached)
                out += [Sample(r, l, c, f"sim-{name}-{sseed}-{j}") for j, (r, l, c) in
                        enumerate(zip(d["raw"], d["labels"], d["curb"]))]
                continue
            got = [sample_from_scan(scan, truth.curb) for k, (scan, truth) in
                   enumerate(sim.simulate(name, frames, sseed)) if k % stride == 0]
            for j, g in enumerate(got):
                g.name = f"sim-{name}-{sseed}-{j}"
            out += got
            if cached is not None:
                from ...io.atomic import atomic_path
                with atomic_path(cached) as tmp:
                    np.savez_compressed(tmp, raw=np.stack([g.raw for g in got]),
                                        labels=np.stack([g.labels for g in got]), curb=np.stack([g.curb for g in got]))
    log.info("simulated %d scans", len(out))
    return out


def augment(s: Sample, rng: np.random.Generator, cfg: AugmentConfig) -> Sample:
    """A randomly rotated, cropped, mirrored, row-dropped, intensity-jittered copy of a sample.

    Rotation and crop are one column gather (rolling by k then cropping at `start` is the window
    start - k of the original), so the full ring is never copied when a crop is asked for.
    """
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
    if k:
        # rolling by k moves azimuth a to a - k * 360 / W: rotate the points by the same angle
        th = np.deg2rad(-k * 360.0 / w)
        x, y = raw[0].copy(), raw[1].copy()
        raw[0], raw[1] = np.cos(th) * x - np.sin(th) * y, np.sin(th) * x + np.cos(th) * y
    if rng.random() < cfg.mirror_p:
        # y -> -y maps azimuth a -> -a, i.e. column c -> W - 1 - c (pandar64.column_azimuth_deg)
        raw, labels, curb = raw[..., ::-1].copy(), labels[:, ::-1].copy(), curb[:, ::-1].copy()
        raw[1] *= -1
    valid = raw[-1] > 0                                              # (H, w') bool
    if cfg.z_shift_m:
        raw[2] = np.where(valid, raw[2] + rng.uniform(-cfg.z_shift_m, cfg.z_shift_m), 0)
        raw[3] = np.sqrt(raw[0] ** 2 + raw[1] ** 2 + raw[2] ** 2)      # range follows the shifted point
    if cfg.intensity_scale or cfg.intensity_noise:
        gain = np.exp(rng.normal(0, cfg.intensity_scale))
        noisy = raw[4] * gain + rng.normal(0, cfg.intensity_noise, raw[4].shape)
        raw[4] = np.where(valid, np.clip(noisy, 0, None), 0)
    if cfg.row_drop_p:
        drop = rng.random(raw.shape[1]) < cfg.row_drop_p              # (H,) bool
        raw[:, drop] = 0
        labels[drop] = 0
        curb[drop] = False
    return Sample(raw.astype(np.float32, copy=False), labels, curb, s.name)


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
        out.append(Sample(raw, s.labels, s.curb, s.name))
    return out


def class_frequencies(samples: list[Sample], num_classes: int = 13) -> np.ndarray:
    """(K,) share of each class id 1..K among the labelled cells."""
    counts = np.zeros(num_classes + 1)
    for s in samples:
        counts += np.bincount(s.labels.reshape(-1), minlength=num_classes + 1)[: num_classes + 1]
    c = counts[1:]
    return c / max(c.sum(), 1)

