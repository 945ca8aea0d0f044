"""Lightning training of RangeNet (training only: inference never imports this module)."""
from __future__ import annotations

import logging
import re
import shutil
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset, Sampler, Subset

from ... import config as cfgmod
from ...errors import CurbnetInputError
from ...io.atomic import atomic_path
from ..checkpoint import ModelConfig, save_checkpoint
from ...config import parse_frames
from .data import Sample, augment, class_frequencies, load_pandaset, load_sim, match_intensity
from ..evaluate_cnn import CnnMetrics
from ..inputs import CHANNELS, NormStats, compute_stats, normalize
from .config import default_pandaset_root

log = logging.getLogger(__name__)
IGNORE = -100
_CACHE: dict = {}  # converted samples kept across runs in one process


def to_batch(s: Sample, stats: NormStats):
    """Tensors of one sample: x (C, H, W) normalized, class target (H, W) int64, curb (H, W) float."""
    x = torch.from_numpy(normalize(s.raw, stats))
    y = torch.from_numpy(s.labels.astype(np.int64) - 1)
    y[torch.from_numpy(s.labels == 0)] = IGNORE
    return x, y, torch.from_numpy(s.curb.astype(np.float32))


class TrainSet(Dataset):
    """samples_per_epoch augmented samples, real or synthetic by `sim_ratio`, seeded by (seed, epoch, index)."""

    def __init__(self, real: list[Sample], sim: list[Sample], cfg, stats: NormStats):
        self.real, self.sim, self.cfg, self.stats, self.epoch = real, sim, cfg, stats, 0

    def __len__(self) -> int:
        return self.cfg.data.samples_per_epoch

    def __getitem__(self, i: int):
        rng = np.random.default_rng([self.cfg.seed, self.epoch, i])
        use_sim = bool(self.sim) and (not self.real or rng.random() < self.cfg.data.sim_ratio)
        pool = self.sim if use_sim else self.real
        return to_batch(augment(pool[int(rng.integers(len(pool)))], rng, self.cfg.augment), self.stats)


class FrameSet(Dataset):
    def __init__(self, samples: list[Sample], stats: NormStats):
        self.samples, self.stats = samples, stats

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int):
        return to_batch(self.samples[i], self.stats)


class StepShardSampler(Sampler):
    """DDP sharding by optimizer step: in step k process r of N takes the b samples from
    (k N + r) b on (b = its batch size; the last step wraps around to the epoch's first samples).

    So N processes see in one step exactly the micro-batches that one process accumulating N
    batches of b sees (trainer.accumulate_grad_batches = N), in the same groups: BatchNorm's batch
    statistics and the loss normalization are then the same, and so is the update (the DDP test).
    """

    def __init__(self, n: int, world: int, rank: int, batch: int):
        self.n, self.world, self.rank, self.batch = n, world, rank, batch
        self.steps = -(-n // (world * batch))      # every process gets the same number of batches

    def __len__(self) -> int:
        return self.steps * self.batch

    def __iter__(self):
        for k in range(self.steps):
            first = (k * self.world + self.rank) * self.batch
            yield from ((first + j) % self.n for j in range(self.batch))


class RangeNetData(L.LightningDataModule):
    """Loads (once per process) and serves the training and validation samples.

    With DDP (world size N > 1) the training samples are sharded by StepShardSampler (the global
    batch is N x data.batch_size) and process r validates frames r, r + N, ... (each frame once;
    RangeNetModule gathers the metrics); with fewer validation frames than processes every process
    validates all of them.
    """

    def __init__(self, cfg, samples=None):
        super().__init__()
        self.cfg = cfg
        if samples is not None:
            train, self.val = samples
            self.real, self.sim = list(train), []
        else:
            d = cfg.data
            root = d.pandaset_root or default_pandaset_root()
            key = (root, d.train_frames, d.val_frames)
            if key not in _CACHE:
                _CACHE[key] = (load_pandaset(root, parse_frames(d.train_frames), d.cache_dir or None, "rangenet"),
                               load_pandaset(root, parse_frames(d.val_frames), d.cache_dir or None, "rangenet"))
            self.real, self.val = _CACHE[key]
            self.sim = []
            if d.sim_ratio > 0:
                skey = (tuple(d.sim_scenarios), d.sim_sequences, d.sim_frames, d.sim_stride, cfg.seed, d.sim_variation,
                        tuple(d.sim_sensors))
                if skey not in _CACHE:
                    _CACHE[skey] = load_sim(tuple(d.sim_scenarios), d.sim_sequences, d.sim_frames,
                                            d.sim_stride, cfg.seed, d.cache_dir or None, "rangenet", d.sim_variation,
                                            tuple(d.sim_sensors))
                self.sim = _CACHE[skey]
            if d.sim_val_scenarios:
                vkey = ("val", tuple(d.sim_val_scenarios), d.sim_frames, d.sim_stride, d.sim_val_seed, d.sim_variation)
                if vkey not in _CACHE:
                    _CACHE[vkey] = load_sim(tuple(d.sim_val_scenarios), 1, d.sim_frames, d.sim_stride,
                                            d.sim_val_seed, d.cache_dir or None, "rangenet", d.sim_variation)
                self.val = self.val + _CACHE[vkey]
                if d.sim_intensity_match and self.real:
                    self.sim = match_intensity(self.sim, self.real)
            if d.sim_ratio == 1.0:
                self.real = []
        train_pool = self.real + self.sim
        if not train_pool or not self.val:
            raise CurbnetInputError("training data", "needs at least one training and one validation scan")
        if any(s.kind != "rangenet" for s in train_pool + self.val):
            raise CurbnetInputError("training data", "RangeNet trains on samples of kind 'rangenet' (data.sample_from_scan(..., kind='rangenet'))")
        self.stats = compute_stats((s.raw for s in train_pool), channels=CHANNELS)
        self.class_freq = class_frequencies(train_pool)
        self.train_set = TrainSet(self.real, self.sim, cfg, self.stats)

    def _world(self) -> tuple[int, int]:
        """(world size, global rank) of the trainer this module serves (1, 0 before it is attached)."""
        t = self.trainer
        return (t.world_size, t.global_rank) if t is not None else (1, 0)

    @property
    def val_sharded(self) -> bool:
        world, _ = self._world()
        return world > 1 and len(self.val) >= world

    def train_dataloader(self):
        world, rank = self._world()
        b = self.cfg.data.batch_size
        sampler = StepShardSampler(len(self.train_set), world, rank, b) if world > 1 else None
        return DataLoader(self.train_set, batch_size=self.cfg.data.batch_size, shuffle=False, sampler=sampler, num_workers=0)

    def val_dataloader(self):
        world, rank = self._world()
        frames = FrameSet(self.val, self.stats)
        if self.val_sharded:
            frames = Subset(frames, range(rank, len(self.val), world))
        return DataLoader(frames, batch_size=1, num_workers=0)


def class_weights(freq: np.ndarray, power: float, cap: float) -> np.ndarray:
    """(K,) weights (f + 1e-3) ** -power, scaled so the mean weight over cells is 1, capped."""
    w = (freq + 1e-3) ** -power
    w = w / max(float((w * freq).sum()), 1e-12)
    return np.minimum(w, cap).astype(np.float32)


class RangeNetModule(L.LightningModule):
    def __init__(self, model: dict, weights: list, loss: dict, optim: dict, max_epochs: int, max_minutes: float = 0.0):
        super().__init__()
        self.save_hyperparameters()
        self.net = cfgmod.from_dict(ModelConfig, model).build()
        self.register_buffer("class_w", torch.tensor(weights, dtype=torch.float32))
        self.metrics = CnnMetrics()

    def losses(self, logits, y, curb):
        lc = self.hparams.loss
        ce = F.cross_entropy(logits[:, :-1], y, weight=self.class_w, ignore_index=IGNORE)
        valid = y != IGNORE
        z, t = logits[:, -1][valid], curb[valid]
        if lc["curb_loss"] == "bce":
            cl = F.binary_cross_entropy_with_logits(z, t, pos_weight=torch.tensor(lc["curb_pos_weight"]))
        else:
            p = torch.sigmoid(z)
            bce = F.binary_cross_entropy_with_logits(z, t, reduction="none")
            pt = torch.where(t > 0, p, 1 - p)
            alpha = torch.where(t > 0, lc["focal_alpha"], 1 - lc["focal_alpha"])
            cl = (alpha * (1 - pt) ** lc["focal_gamma"] * bce).mean()
        return ce, cl

    def configure_model(self):
        # about 30 % faster convolutions on CPU; here, before DDP wraps the module, so that its
        # gradient buckets are laid out like the gradients
        self.net.to(memory_format=torch.channels_last)

    def training_step(self, batch, _):
        x, y, curb = batch
        x = x.contiguous(memory_format=torch.channels_last)
        ce, cl = self.losses(self.net(x), y, curb)
        loss = ce + self.hparams.loss["curb_weight"] * cl
        self.log_dict({"train/loss": loss, "train/ce": ce, "train/curb": cl}, prog_bar=True, on_step=True, on_epoch=True,
                      sync_dist=True)   # DDP: the mean over the processes' half batches
        return loss

    def on_train_epoch_start(self):
        dm = self.trainer.datamodule
        if dm is not None:
            dm.train_set.epoch = self.current_epoch

    def on_validation_epoch_start(self):
        self.metrics = CnnMetrics()

    def validation_step(self, batch, _):
        x, y, curb = batch
        logits = self.net(x)
        ce, cl = self.losses(logits, y, curb)
        self.log("val/loss", ce + self.hparams.loss["curb_weight"] * cl, batch_size=1, sync_dist=True)
        valid = (y[0] != IGNORE).numpy()
        labels = (logits[0, :-1].argmax(0) + 1).numpy().astype(np.uint8)
        self.metrics.add((y[0] + 1).clamp(min=0).numpy().astype(np.uint8), labels, curb[0].numpy() > 0.5,
                         torch.sigmoid(logits[0, -1]).numpy(), valid)

    def on_validation_epoch_end(self):
        dm = self.trainer.datamodule
        metrics = gather_metrics(self.metrics, self.trainer.world_size) if dm is not None and dm.val_sharded else self.metrics
        r = metrics.result()
        ap = 0.0 if np.isnan(r["curb_ap"]) else r["curb_ap"]
        # the score that picks the best epoch: classes and curbs count alike (the same on every process)
        self.log_dict({"val/miou": r["miou"], "val/curb_ap": ap, "val/curb_f1": r["curb_f1"],
                       "val/score": 0.5 * (r["miou"] + ap)}, prog_bar=True, sync_dist=True)

    def configure_optimizers(self):
        o = self.hparams.optim
        opt = torch.optim.AdamW(self.parameters(), lr=o["lr"], weight_decay=o["weight_decay"])
        total = max(int(self.trainer.estimated_stepping_batches), 1)
        steps_per_epoch = max(total // max(self.hparams.max_epochs, 1), 1)
        warm = min(o["warmup_epochs"] * steps_per_epoch, total // 2)

        budget = 60.0 * self.hparams.max_minutes if o.get("by_time") else 0.0   # s, the wall-clock budget
        start = time.monotonic()

        def factor(step: int) -> float:
            if step < warm:
                return (step + 1) / warm
            done = (step - warm) / max(total - warm, 1)
            if budget:   # the fit stops at max_minutes: anneal by then, however fast the machine is
                done = max(done, (time.monotonic() - start) / budget)
            return 0.5 * (1 + np.cos(np.pi * min(done, 1.0)))
        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}


def gather_metrics(mine: CnnMetrics, world: int) -> CnnMetrics:
    """Every process's CnnMetrics of its validation frames (r, r + N, ...) joined in frame order:
    the metrics one process would have of all the frames."""
    parts: list = [None] * world
    torch.distributed.all_gather_object(parts, mine)
    out = CnnMetrics()
    out.conf = sum(p.conf for p in parts)
    n = sum(p.frames for p in parts)
    for i in range(n):                        # frame i was validated by process i % N, as its (i // N)-th
        p = parts[i % world]
        out.scores.append(p.scores[i // world])
        out.truths.append(p.truths[i // world])
    out.frames = n
    return out


def _export(ckpt_path: str, dest: Path, cfg, stats: NormStats, metrics: dict) -> Path:
    """A Lightning .ckpt -> curbnet checkpoint (weights_only-loadable, no Lightning needed)."""
    # our own .ckpt, just written by this run (Lightning stores callback state that needs pickle)
    blob = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    model = cfg.model.build()
    model.load_state_dict({k[len("net."):]: v for k, v in blob["state_dict"].items() if k.startswith("net.")})
    return save_checkpoint(dest, model, cfg.model, stats, cfgmod.to_dict(cfg), metrics)


def fit(cfg, samples=None) -> Path:
    """See curbnet.model.train.train."""
    from lightning.pytorch.callbacks import ModelCheckpoint, TQDMProgressBar
    from lightning.pytorch.loggers import CSVLogger

    torch.set_num_threads(cfg.trainer.threads)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    run = cfg.run_dir
    run.mkdir(parents=True, exist_ok=True)
    cfgmod.save(cfg, run / "config.yaml")
    dm = RangeNetData(cfg, samples)
    weights = class_weights(dm.class_freq, cfg.loss.class_weight_power, cfg.loss.max_class_weight)
    module = RangeNetModule(cfgmod.to_dict(cfg.model), weights.tolist(), cfgmod.to_dict(cfg.loss),
                            cfgmod.to_dict(cfg.optim), cfg.trainer.max_epochs, cfg.trainer.max_minutes)
    t = cfg.trainer
    ckpt_cb = ModelCheckpoint(dirpath=run / "checkpoints", filename="best-{epoch:02d}", monitor="val/score",
                              mode="max", save_top_k=1, save_last=True)
    trainer = L.Trainer(
        accelerator=t.accelerator, devices=t.devices, strategy=t.strategy, num_nodes=t.num_nodes,
        precision=t.precision, max_epochs=t.max_epochs, max_time={"minutes": t.max_minutes},
        accumulate_grad_batches=t.accumulate_grad_batches,
        deterministic=t.deterministic, fast_dev_run=t.fast_dev_run or False,
        log_every_n_steps=t.log_every_n_steps, logger=CSVLogger(run, name="logs"),
        callbacks=[ckpt_cb, TQDMProgressBar(refresh_rate=5)], enable_model_summary=False,
        use_distributed_sampler=False,   # RangeNetData shards itself (each validation frame once)
        default_root_dir=run)
    resume = None
    if cfg.resume:
        resume = str(run / "checkpoints" / "last.ckpt") if cfg.resume == "last" else cfg.resume
        if not Path(resume).is_file():
            raise CurbnetInputError(resume, "resume checkpoint not found")
    # A resume .ckpt loads with weights_only=True like every checkpoint: tensors and plain containers,
    # plus the numpy scalars and dtypes Lightning's callbacks store (ModelCheckpoint's best score); a
    # file naming any other global is refused before Lightning opens it.
    resume_globals = [np._core.multiarray.scalar, np.dtype, *(getattr(np.dtypes, n) for n in np.dtypes.__all__)]
    with torch.serialization.safe_globals(resume_globals):
        if resume:
            try:
                torch.load(resume, map_location="cpu", weights_only=True)
            except Exception as exc:  # UnpicklingError for a refused global, others for a corrupt file
                refused = re.search(r"(?:Unsupported global: GLOBAL|unsupported GLOBAL) ([\w.]+)", str(exc))
                raise CurbnetInputError(resume, f"cannot resume: the checkpoint wants {refused.group(1)}, which "
                                        "a Lightning checkpoint does not need (refused)" if refused else
                                        f"cannot resume: corrupt checkpoint ({type(exc).__name__})") from None
        trainer.fit(module, datamodule=dm, ckpt_path=resume, weights_only=True if resume else None)
    if not trainer.is_global_zero:    # DDP: process 0 writes the checkpoints
        return run / "best.pt"
    if t.fast_dev_run:  # no checkpoints are written: export the weights in memory
        dest = run / "best.pt"
        return save_checkpoint(dest, module.net, cfg.model, dm.stats, cfgmod.to_dict(cfg), {"fast_dev_run": True})
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    best = ckpt_cb.best_model_path or ckpt_cb.last_model_path
    best_score = ckpt_cb.best_model_score
    metrics["best_val_score"] = float(best_score) if best_score is not None else float("nan")
    metrics["best_epoch_ckpt"] = Path(best).name
    dest = _export(best, run / "best.pt", cfg, dm.stats, metrics)
    _export(ckpt_cb.last_model_path, run / "last.pt", cfg, dm.stats, metrics)
    if cfg.export:
        with atomic_path(cfg.export) as tmp:
            shutil.copyfile(dest, tmp)
        log.info("exported %s -> %s", dest, cfg.export)
    return dest
