"""Training RangeNet on the CPU: the typed config (`config`), the samples and their augmentation
(`data`), and the Lightning module and loop (`lightning`).

`train(cfg)` is the one entry point. Lightning is imported only when it runs, so importing the
config (and all of inference) needs torch alone.
"""
from __future__ import annotations

from pathlib import Path

from .config import AugmentConfig, DataConfig, LossConfig, OptimConfig, TrainConfig, TrainerConfig

__all__ = ["train", "TrainConfig", "DataConfig", "AugmentConfig", "LossConfig", "OptimConfig", "TrainerConfig"]


def train(cfg: TrainConfig, samples=None) -> Path:
    """Train RangeNet with Lightning; returns the path of the best curbnet checkpoint (run_dir/best.pt).

    `samples` = (train, val) lists of `data.Sample` replaces the configured data (tests).
    """
    from .lightning import fit
    return fit(cfg, samples)
