"""Train tests/model's tiny RangeNet for a few steps, one process or DDP (test_ddp.py runs it).

    python tests/model/ddp_tiny.py OUT DEVICES BATCH [ACCUMULATE]

writes OUT/w0.pt (the initial weights) and OUT/t/last.pt. With DEVICES > 1 Lightning's "ddp"
strategy starts DEVICES - 1 more processes by running this script again (so it must be a script
with a main guard, not a test). SAMPLES samples per epoch, EPOCHS epochs: SAMPLES / BATCH / DEVICES
optimizer steps an epoch.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_model import _tiny_cfg, tiny_samples  # noqa: E402

SAMPLES, EPOCHS = int(os.environ.get("DDP_TINY_SAMPLES", 8)), int(os.environ.get("DDP_TINY_EPOCHS", 3))


def train_tiny(out: Path, devices: int, batch: int, accumulate: int = 1) -> Path:
    import lightning as L
    from curbnet.model.train import train
    cfg = _tiny_cfg(out, max_epochs=EPOCHS, devices=devices, strategy="ddp" if devices > 1 else "auto",
                    accumulate_grad_batches=accumulate)
    cfg.data.samples_per_epoch, cfg.data.batch_size = SAMPLES, batch
    out.mkdir(parents=True, exist_ok=True)
    if os.environ.get("LOCAL_RANK", "0") == "0":
        L.seed_everything(cfg.seed, workers=True, verbose=False)    # as fit() does before it builds the net
        torch.save(cfg.model.build().state_dict(), out / "w0.pt")
    return train(cfg, (tiny_samples(4), tiny_samples(2)))


if __name__ == "__main__":
    train_tiny(Path(sys.argv[1]), *map(int, sys.argv[2:]))
