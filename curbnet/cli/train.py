"""`curbnet train --config FILE`: train RangeNet (needs the `train` extra: Lightning)."""
from __future__ import annotations

import argparse


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the range-image CNN (RangeNet) on CPU with Lightning",
                       description="Train RangeNet from a YAML config (see configs/train_rangenet.yaml).")
    p.add_argument("--config", required=True, help="training config YAML")
    p.add_argument("--resume", default=None, help="'last' or a Lightning .ckpt to continue from")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from .. import config
    from ..model.train import TrainConfig, train
    cfg = config.load(TrainConfig, args.config)
    if args.resume:
        cfg.resume = args.resume
    path = train(cfg)
    print(f"best checkpoint: {path}")
    return 0
