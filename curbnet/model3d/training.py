"""Training the 3-D baselines (plain torch loop): `python train.py --config configs/unet3d.yaml`.

Same data, split, augmentation, curb truth and loss as RangeNet (`curbnet.model.train`): PandaSet 002
frames 00-44 plus synthetic scans train, 45-49 pick the best checkpoint (val score = (mIoU + curb
AP) / 2, as RangeNet), 50-79 are never seen. Augmentation is `model.data.augment` on the whole
ring, then a random window of `model.crop` voxels (centred on a curb point with probability
`augment.curb_crop_p`) keeps the dense 3-D convolutions affordable; inference runs on the whole grid.
"""
from __future__ import annotations

import csv
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from .. import config as cfgmod
from ..config import require
from ..errors import CurbnetInputError
from ..io.atomic import atomic_path
from ..config import parse_frames
from ..model.train.data import Sample, augment, class_frequencies, load_pandaset, load_sim
from ..model.evaluate_cnn import CnnMetrics
from ..model.inputs import compute_stats
from ..model.train.config import AugmentConfig, DataConfig, LossConfig, OptimConfig, default_pandaset_root
from .checkpoint import Model3DConfig, save_checkpoint
from .points import crop, point_inputs
from .predict import Voxel3DPredictor

log = logging.getLogger(__name__)


@dataclass
class Trainer3DConfig:
    max_steps: int = 1500
    max_minutes: float = 11.0      # wall-clock stop
    val_every: int = 100           # steps between validations (and at the end)
    threads: int = 2               # torch CPU threads

    def check(self) -> None:
        require(self.max_steps > 0 and self.max_minutes > 0 and self.val_every > 0, "trainer",
                "max_steps, max_minutes and val_every must be positive")


@dataclass
class Train3DConfig:
    name: str = "unet3d"
    out_dir: str = "runs/train"    # run folder out_dir/name/: config.yaml, log.csv, best.pt, last.pt
    seed: int = 0
    export: str = ""               # also copy best.pt here (e.g. curbnet/weights/unet3d.pt)
    init: str = ""                 # continue from this 3-D checkpoint's weights and normalization ("" = fresh)
    model: Model3DConfig = field(default_factory=Model3DConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: Trainer3DConfig = field(default_factory=Trainer3DConfig)

    @property
    def run_dir(self) -> Path:
        return Path(self.out_dir) / self.name


def _class_weights(freq: np.ndarray, power: float, cap: float) -> torch.Tensor:
    """(K,) (f + 1e-3) ** -power, mean 1 over points, capped (as RangeNet's `lit.class_weights`)."""
    w = (freq + 1e-3) ** -power
    return torch.tensor(np.minimum(w / max(float((w * freq).sum()), 1e-12), cap), dtype=torch.float32)


def _data(cfg: Train3DConfig) -> tuple[list[Sample], list[Sample], list[Sample]]:
    d = cfg.data
    root = d.pandaset_root or default_pandaset_root()
    real = load_pandaset(root, parse_frames(d.train_frames), d.cache_dir or None) if d.sim_ratio < 1 else []
    val = load_pandaset(root, parse_frames(d.val_frames), d.cache_dir or None)
    sim = (load_sim(tuple(d.sim_scenarios), d.sim_sequences, d.sim_frames, d.sim_stride, cfg.seed, d.cache_dir or None)
           if d.sim_ratio > 0 else [])
    return real, sim, val


def _batch(cfg: Train3DConfig, real, sim, stats, step: int):
    """One training batch: point features, voxel indices, batch ids, class targets (-100 = none), curb."""
    feats, idxs, bids, ys, cs = [], [], [], [], []
    for i in range(cfg.data.batch_size):
        rng = np.random.default_rng([cfg.seed, step, i])
        pool = sim if sim and (not real or rng.random() < cfg.data.sim_ratio) else real
        s = augment(pool[int(rng.integers(len(pool)))], rng, cfg.augment)
        ps = point_inputs(s.raw, stats, cfg.model.grid)
        curb = s.curb.reshape(-1)[ps.cells]
        ps = crop(ps, cfg.model.grid, cfg.model.crop, rng, curb if rng.random() < cfg.augment.curb_crop_p else None)
        lab = s.labels.reshape(-1)[ps.cells].astype(np.int64) - 1                 # (n,) 0..12, -1 = no label
        feats.append(ps.feat), idxs.append(ps.idx), bids.append(np.full(len(ps.cells), i))
        ys.append(np.where(lab < 0, -100, lab)), cs.append(s.curb.reshape(-1)[ps.cells])
    cat = lambda v: torch.from_numpy(np.concatenate(v))                           # noqa: E731
    return cat(feats), cat(idxs), cat(bids).long(), cat(ys), cat(cs).float()


def validate(pred: Voxel3DPredictor, val: list[Sample]) -> dict:
    """CnnMetrics over whole validation scans (cells outside the grid count as not curb)."""
    m = CnnMetrics()
    pred.model.eval()
    for s in val:
        ps, logits = pred.point_logits(s.raw)
        labels = np.zeros(s.labels.size, np.uint8)
        score = np.zeros(s.labels.size, np.float32)
        labels[ps.cells] = (logits[:, :-1].argmax(1) + 1).numpy()
        score[ps.cells] = torch.sigmoid(logits[:, -1]).numpy()
        m.add(s.labels, labels.reshape(s.labels.shape), s.curb, score.reshape(s.labels.shape), s.raw[-1] > 0)
    r = m.result()
    ap = 0.0 if np.isnan(r["curb_ap"]) else r["curb_ap"]
    return {"miou": r["miou"], "curb_ap": ap, "curb_f1": r["curb_f1"], "score": 0.5 * (r["miou"] + ap)}


def fit3d(cfg: Train3DConfig, samples=None) -> Path:
    """Train; returns run_dir/best.pt. `samples` = (train, val) lists of Samples replaces the data (tests)."""
    torch.set_num_threads(cfg.trainer.threads)
    torch.manual_seed(cfg.seed)
    run = cfg.run_dir
    run.mkdir(parents=True, exist_ok=True)
    cfgmod.save(cfg, run / "config.yaml")
    real, sim, val = (list(samples[0]), [], list(samples[1])) if samples is not None else _data(cfg)
    if not (real or sim) or not val:
        raise CurbnetInputError("training data", "needs at least one training and one validation scan")
    stats = compute_stats(s.raw for s in real + sim)
    cw = _class_weights(class_frequencies(real + sim), cfg.loss.class_weight_power, cfg.loss.max_class_weight)
    model = cfg.model.build()
    if cfg.init:   # a continued run: same architecture required, the first run's normalization kept
        from .checkpoint import load_checkpoint
        model, init_cfg, stats, _ = load_checkpoint(cfg.init, cfg.model.kind)
        require(cfgmod.to_dict(init_cfg) == cfgmod.to_dict(cfg.model), "init", f"{cfg.init} has another model config")
    pred = Voxel3DPredictor(model, cfg.model, stats)
    o, t = cfg.optim, cfg.trainer
    opt = torch.optim.AdamW(model.parameters(), lr=o.lr, weight_decay=o.weight_decay)
    warm = min(100, t.max_steps // 10)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda k: min((k + 1) / warm, 0.5 * (1 + np.cos(np.pi * min(k / t.max_steps, 1)))))
    pos_w = torch.tensor(cfg.loss.curb_pos_weight)
    best, rows, t0, step = -1.0, [], time.perf_counter(), 0
    dims = (cfg.model.grid.shape[2],) + tuple(cfg.model.crop)
    while True:
        model.train()
        x, idx, b, y, curb = _batch(cfg, real, sim, stats, step)
        z = model(x, idx, b, cfg.data.batch_size, dims)
        ce = F.cross_entropy(z[:, :-1], y, weight=cw, ignore_index=-100) if (y >= 0).any() else z.sum() * 0
        cl = F.binary_cross_entropy_with_logits(z[:, -1], curb, pos_weight=pos_w)
        loss = ce + cfg.loss.curb_weight * cl
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        step += 1
        minutes = (time.perf_counter() - t0) / 60
        done = step >= t.max_steps or minutes >= t.max_minutes
        row = {"step": step, "minutes": round(minutes, 3), "loss": loss.item(), "ce": ce.item(), "curb": cl.item()}
        if step % t.val_every == 0 or done:
            row.update(validate(pred, val))
            log.info("step %d %.1f min %s", step, minutes, row)
            print(f"step {step} {minutes:.1f} min loss {row['loss']:.3f} val {row['score']:.3f} "
                  f"(mIoU {row['miou']:.3f}, curb AP {row['curb_ap']:.3f}, F1 {row['curb_f1']:.3f})", flush=True)
            metrics = {**row, "params": sum(p.numel() for p in model.parameters())}
            if row["score"] > best:
                best = row["score"]
                save_checkpoint(run / "best.pt", model, cfg.model, stats, cfgmod.to_dict(cfg), metrics)
        rows.append(row)
        if done:
            break
    save_checkpoint(run / "last.pt", model, cfg.model, stats, cfgmod.to_dict(cfg), rows[-1])
    with atomic_path(run / "log.csv") as tmp, open(tmp, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        wr.writeheader()
        wr.writerows(rows)
    if cfg.export:
        with atomic_path(cfg.export) as tmp:
            shutil.copyfile(run / "best.pt", tmp)
    return run / "best.pt"
