"""Train RangeNet: python train.py --config configs/train_rangenet.yaml [--resume last].

A config whose `model.kind` is unet3d or cylinder3d trains that 3-D baseline instead
(configs/unet3d.yaml, configs/cylinder3d.yaml; curbnet.model3d.training, no --resume).
"""
import argparse
import sys

from curbnet import config
from curbnet.errors import CurbnetInputError
from curbnet.model.train import TrainConfig, train


def _kind(path: str) -> str:
    """model.kind of a config YAML ("" when absent or unreadable: the RangeNet loader reports errors)."""
    import yaml
    try:
        data = yaml.safe_load(open(path)) or {}
    except (OSError, yaml.YAMLError):
        return ""
    model = data.get("model") if isinstance(data, dict) else None
    return str(model.get("kind", "")) if isinstance(model, dict) else ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", required=True, help="training config YAML (configs/*.yaml)")
    ap.add_argument("--resume", default=None, help="'last' or a Lightning .ckpt to continue from")
    args = ap.parse_args()
    try:
        if _kind(args.config) in ("unet3d", "cylinder3d"):
            from curbnet.model3d.training import Train3DConfig, fit3d
            print(f"best checkpoint: {fit3d(config.load(Train3DConfig, args.config))}")
            return 0
        cfg = config.load(TrainConfig, args.config)
        if args.resume:
            cfg.resume = args.resume
        print(f"best checkpoint: {train(cfg)}")
    except CurbnetInputError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
