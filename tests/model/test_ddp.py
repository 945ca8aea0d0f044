"""Lightning DDP on the CPU (2 processes, gloo) gives the same weights as one process.

What "the same" means here: DDP on N processes with per-process batch b takes, in each optimizer
step, the N micro-batches that one process accumulating N batches of b takes (StepShardSampler),
so BatchNorm normalizes the same groups (its batch statistics are per process on the CPU:
SyncBatchNorm needs a GPU) and the loss is normalized per micro-batch alike. DDP averages the N
gradients, accumulation adds each gradient / N: for N = 2 both are exact in binary floating point,
so the parameters agree to the bit; the tolerance, 1e-6 of the update's norm, leaves room for
another all-reduce order only. One process with batch N b (not the same groups) is the control: it
lands far outside (about 0.8 of the update), so the test can fail. BatchNorm's running statistics
are not compared: under DDP they are process 0's, updated from its micro-batches only.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import torch

from ddp_tiny import EPOCHS, SAMPLES, train_tiny

HERE = Path(__file__).resolve().parent
TOL = 1e-6


def _params(run: Path) -> dict[str, torch.Tensor]:
    from curbnet.model.checkpoint import load_checkpoint
    model, _, _ = load_checkpoint(run / "t" / "last.pt")
    return {k: p.detach().double() for k, p in model.named_parameters()}


def _rel(a: dict, b: dict, w0: dict) -> float:
    """|a - b| / |b - w0| over all parameters: the difference as a share of b's whole update."""
    d = torch.cat([(a[k] - b[k]).flatten() for k in b])
    u = torch.cat([(b[k] - w0[k].double()).flatten() for k in b])
    return float(d.norm() / u.norm())


def _last_val(run: Path) -> dict:
    rows = list(csv.DictReader(open(next((run / "t" / "logs").rglob("metrics.csv")))))
    return [r for r in rows if r.get("val/miou")][-1]


def test_ddp_two_processes_match_one_accumulating(tmp_path):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, str(HERE / "ddp_tiny.py"), str(tmp_path / "ddp"), "2", "2"],
                       capture_output=True, text=True, env=env, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "ddp" / "t" / "best.pt").is_file() and (tmp_path / "ddp" / "t" / "last.pt").is_file()
    train_tiny(tmp_path / "acc", devices=1, batch=2, accumulate=2)
    train_tiny(tmp_path / "big", devices=1, batch=4)
    w0 = torch.load(tmp_path / "acc" / "w0.pt", weights_only=True)
    ddp, acc, big = (_params(tmp_path / k) for k in ("ddp", "acc", "big"))
    steps = EPOCHS * SAMPLES // 4
    assert steps == 6
    assert _rel(ddp, acc, w0) < TOL                     # same update, 6 steps on
    assert _rel(big, acc, w0) > 100 * TOL               # the control: another grouping is far off
    # The validation metrics are gathered from both processes (frame 0 on one, frame 1 on the
    # other): they are those of the exported weights on both frames.
    from test_model import tiny_samples
    from curbnet.model.checkpoint import load_checkpoint
    from curbnet.model.evaluate_cnn import CnnMetrics
    from curbnet.model.train.lightning import to_batch
    model, stats, _ = load_checkpoint(tmp_path / "ddp" / "t" / "last.pt")
    model.eval()
    m = CnnMetrics()
    with torch.no_grad():
        for s in tiny_samples(2):
            x, y, curb = to_batch(s, stats)
            logits = model(x[None])[0]
            m.add((y + 1).clamp(min=0).numpy().astype(np.uint8), (logits[:-1].argmax(0) + 1).numpy().astype(np.uint8),
                  curb.numpy() > 0.5, torch.sigmoid(logits[-1]).numpy(), (y != -100).numpy())
    logged = _last_val(tmp_path / "ddp")
    assert m.frames == 2
    np.testing.assert_allclose(float(logged["val/miou"]), m.result()["miou"], rtol=1e-5)
