"""The training config: data split, augmentation, loss, optimizer and trainer, checked in one place.

Data split of PandaSet 002 (configs/train_rangenet.yaml): frames 00-44 train, 45-49 validate (choose
the best epoch), 50-79 test (never seen in training; `DataConfig.check()` refuses overlap).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ...config import parse_frames, require
from ...io import data_root
from ..checkpoint import ModelConfig


@dataclass
class AugmentConfig:
    mirror_p: float = 0.5          # mirror in y
    yaw_deg: float = 10.0          # max |yaw| of a random rotation (columns rolled)
    row_drop_p: float = 0.03       # each beam row dropped (no return) with this probability
    intensity_scale: float = 0.15  # log-normal sigma of a per-scan intensity gain
    intensity_noise: float = 2.0   # per-cell additive intensity noise std (sensor units)
    crop_width: int = 0            # random circular crop of this many columns; 0 = whole ring
    curb_crop_p: float = 0.0       # with this probability a crop is centred on a curb cell (curbs are rare)
    z_shift_m: float = 0.0         # max |shift| of all heights (points layout only: RangeNet's heights are relative)
    intensity_drop_p: float = 0.0  # probability that a sample's intensity is replaced by its typical level


def default_pandaset_root() -> str:
    """$CURBNET_DATA/pandaset/002, the real sequence the shipped weights train on."""
    return str(data_root() / "pandaset" / "002")


@dataclass
class DataConfig:
    pandaset_root: str = ""               # "" = $CURBNET_DATA/pandaset/002 (CURBNET_DATA defaults to ../shared/data)
    train_frames: str = "0-44"
    val_frames: str = "45-49"
    test_frames: str = "50-79"            # held out; listed only so the split can be checked
    sim_scenarios: tuple[str, ...] = ()   # curbnet.sim scenario names (may repeat: other seeds)
    sim_sequences: int = 1                # sequences per scenario entry, each with its own seed
    sim_frames: int = 0                   # frames simulated per sequence...
    sim_stride: int = 1                   # ...of which every sim_stride-th is kept
    sim_ratio: float = 0.0                # share of training samples drawn from synthetic scans
    sim_intensity_match: bool = False     # map synthetic intensities per class onto the real training
                                          # frames' distribution (data.match_intensity)
    sim_variation: str = "default"        # curbnet.sim.scenarios.VARIATIONS: "train" is the domain randomization
    sim_sensors: tuple[str, ...] = ("pandar64",)  # sensor profiles of the synthetic sequences, in turn (q mod n)
    sim_val_scenarios: tuple[str, ...] = ()  # synthetic validation sequences (with the epoch choice and
    sim_val_seed: int = 50000                # the calibration), seeds sim_val_seed + i: never trained on
    samples_per_epoch: int = 400
    batch_size: int = 8                   # per process: with DDP on N devices a step sees N x batch_size
    cache_dir: str = "runs/cache"         # converted PandaSet frames (.npz); "" = memory only

    def check(self) -> None:
        train, val, test = (set(parse_frames(s)) for s in (self.train_frames, self.val_frames, self.test_frames))
        require(not (train & test), "data", f"train and test frames overlap: {sorted(train & test)}")
        require(not (val & test), "data", f"validation and test frames overlap: {sorted(val & test)}")
        require(0.0 <= self.sim_ratio <= 1.0, "data", "sim_ratio must lie in [0, 1]")
        require(len(self.sim_sensors) >= 1, "data", "sim_sensors names at least one sensor profile (pandar64, hdl64)")
        require(self.sim_ratio == 0 or (self.sim_scenarios and self.sim_frames > 0), "data",
                "sim_ratio > 0 needs sim_scenarios and sim_frames")
        require(self.batch_size > 0 and self.samples_per_epoch >= self.batch_size, "data",
                "samples_per_epoch must be >= batch_size > 0")


@dataclass
class LossConfig:
    class_weight_power: float = 0.5   # class weight = (frequency + 1e-3) ** -power, mean 1 over cells
    max_class_weight: float = 20.0
    curb_loss: str = "bce"            # "bce" (weighted) or "focal"
    curb_pos_weight: float = 3.0      # bce: weight of curb cells (about 1 % of cells)
    focal_gamma: float = 2.0
    focal_alpha: float = 0.75
    curb_weight: float = 1.0          # curb term relative to the class term

    def check(self) -> None:
        require(self.curb_loss in ("bce", "focal"), "loss", "curb_loss must be 'bce' or 'focal'")


@dataclass
class OptimConfig:
    lr: float = 3e-3
    weight_decay: float = 1e-4
    warmup_epochs: int = 1            # then cosine decay to 0 at max_epochs...
    by_time: bool = False             # ...or at trainer.max_minutes, whichever comes first (the
                                      # schedule then depends on the machine's speed: not bit-reproducible)


@dataclass
class TrainerConfig:
    max_epochs: int = 30
    max_minutes: float = 17.0         # wall-clock stop (Lightning max_time)
    accelerator: str = "cpu"
    devices: int | str = 1            # Lightning devices / strategy / num_nodes: devices 2, strategy "ddp" is
    strategy: str = "auto"            # DDP on the CPU (gloo; tests/model/test_ddp.py); num_nodes > 1 for a
    num_nodes: int = 1                # cluster (not tested here)
    threads: int = 2                  # torch CPU threads per process (DDP: cores / processes)
    precision: str = "32-true"
    accumulate_grad_batches: int = 1  # batches per optimizer step: N on one process = DDP on N processes
    deterministic: bool = True
    fast_dev_run: int = 0             # >0: run that many batches of train and val, no checkpoints
    log_every_n_steps: int = 10

    def check(self) -> None:
        require(self.max_epochs > 0 and self.max_minutes > 0, "trainer", "max_epochs and max_minutes must be positive")
        require(self.accumulate_grad_batches >= 1, "trainer", "accumulate_grad_batches must be >= 1")


@dataclass
class TrainConfig:
    name: str = "rangenet"
    out_dir: str = "runs/train"       # run folder: out_dir/name/ (CSV logs, Lightning ckpts, best.pt, last.pt)
    seed: int = 0
    resume: str = ""                  # "" fresh, "last" = out_dir/name/checkpoints/last.ckpt, or a .ckpt path
    export: str = ""                  # also copy the best checkpoint here (e.g. curbnet/weights/rangenet.pt)
    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)

    def check(self) -> None:
        mult = 2 ** len(self.model.widths)
        require(self.augment.crop_width % mult == 0, "augment", f"crop_width must be a multiple of {mult}")

    @property
    def run_dir(self) -> Path:
        return Path(self.out_dir) / self.name
