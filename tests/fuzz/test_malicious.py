"""Malicious pickles never run: a lidar or semseg frame whose pickle calls os.system (touching a
marker file) is refused under every command that reads PandaSet, and the marker never appears.

The stealthy payload runs its command and then returns a real DataFrame, so a plain unpickler
would go on as if nothing happened: `test_payloads_are_live` proves that with the stock pickle
module (the control), so the refusals below are not refusals of a broken file.
"""
from __future__ import annotations

import gzip
import os
import pickle
import shutil

import pytest

from harness import refusal_problems, run_inprocess, run_subprocess, snapshot

COMMANDS = ("detect", "convert", "show", "bench")


class _System:
    def __init__(self, cmd: str):
        self.cmd = cmd

    def __reduce__(self):
        return os.system, (self.cmd,)


def plain_payload(marker) -> bytes:
    """A pickle that is nothing but os.system('touch MARKER')."""
    return pickle.dumps(_System(f"touch {marker}"), protocol=4)


def stealthy_payload(marker, df) -> bytes:
    """os.system('touch MARKER'), its result popped, then the real DataFrame: loads as a DataFrame."""
    cmd = f"touch {marker}".encode()
    call = b"\x80\x02cposix\nsystem\nX" + len(cmd).to_bytes(4, "little") + cmd + b"\x85R"  # no memo entries
    return call + pickle.POP + pickle.dumps(df, protocol=5)


def _frame_path(src, kind):
    return src / "lidar" / "00.pkl.gz" if kind == "lidar" else src / "annotations" / "semseg" / "00.pkl.gz"


def test_payloads_are_live(bases, tmp_path):
    """Control: the stock unpickler runs both payloads, and the stealthy one returns a DataFrame."""
    import pandas as pd
    if bases.pandaset is None:
        pytest.skip("real PandaSet 002 not found (CURBNET_DATA)")
    df = pd.read_pickle(_frame_path(bases.pandaset, "lidar"))
    marker = tmp_path / "ran"
    got = pickle.loads(stealthy_payload(marker, df))
    assert marker.exists() and isinstance(got, pd.DataFrame) and got.equals(df)
    marker.unlink()
    pickle.loads(plain_payload(marker))
    assert marker.exists()


def poisoned_copy(bases, tmp_path, kind: str, stealthy: bool):
    """A copy of the PandaSet base whose frame 00 (lidar or semseg) is a payload; (src, file, marker)."""
    import pandas as pd
    if bases.pandaset is None:
        pytest.skip("real PandaSet 002 not found (CURBNET_DATA)")
    src = tmp_path / "src"
    shutil.copytree(bases.pandaset, src)
    marker = tmp_path / "payload-ran"
    p = _frame_path(src, kind)
    body = stealthy_payload(marker, pd.read_pickle(p)) if stealthy else plain_payload(marker)
    p.write_bytes(gzip.compress(body, mtime=0))
    return src, p, marker


def _argv(command, src, out):
    return {"detect": ["detect", src, "--out", out, "--labels", "gt", "--no-map"],
            "convert": ["convert", src, out],
            "show": ["show", src, "--out", out, "--frame", "00"],
            "bench": ["bench", src, "--frames", "1", "--warmup", "0"]}[command]


@pytest.mark.parametrize("stealthy", [False, True], ids=["plain", "stealthy"])
@pytest.mark.parametrize("kind", ["lidar", "semseg"])
@pytest.mark.parametrize("command", COMMANDS)
def test_malicious_pickle_does_not_run(command, kind, stealthy, bases, tmp_path):
    src, p, marker = poisoned_copy(bases, tmp_path, kind, stealthy)
    outs = tmp_path / "outs"
    outs.mkdir()
    if command in ("detect", "convert"):
        shutil.copytree(bases.outputs[f"{command}-pandaset"], outs / "OUT")
    before = snapshot(outs)
    o = run_inprocess(_argv(command, src, outs / "OUT"))
    assert not marker.exists(), "the payload ran"
    assert refusal_problems(o, command, before, snapshot(outs)) == []
    assert "refused: the pickle wants posix.system" in o.stderr and p.name in o.stderr


@pytest.mark.parametrize("kind", ["lidar", "semseg"])
def test_malicious_pickle_in_a_real_process(kind, bases, tmp_path):
    """The same through `python -m curbnet.cli detect` (what a user runs): no payload, one line."""
    src, _, marker = poisoned_copy(bases, tmp_path, kind, stealthy=True)
    o = run_subprocess(_argv("detect", src, tmp_path / "OUT"))
    assert not marker.exists(), "the payload ran"
    assert refusal_problems(o, "detect") == [] and not (tmp_path / "OUT").exists()


# Globals a hostile pickle might name: every one is refused at the reader, before any call.
HOSTILE = [("os", "system"), ("posix", "system"), ("builtins", "eval"), ("builtins", "exec"),
           ("builtins", "__import__"), ("builtins", "getattr"), ("builtins", "open"), ("subprocess", "Popen"),
           ("shutil", "rmtree"), ("pickle", "loads"), ("numpy", "load"), ("pandas", "read_pickle"),
           ("pandas.io.pickle", "read_pickle"), ("torch", "load"), ("copyreg", "_reconstructor"),
           ("nt", "system"), ("pandas", "eval"), ("pandas.core.computation.eval", "eval"),
           ("numpy.lib.npyio", "load"), ("builtins", "breakpoint")]


@pytest.mark.parametrize("module,name", HOSTILE)
def test_hostile_globals_are_refused(module, name, tmp_path):
    from curbnet.errors import CurbnetInputError
    from curbnet.io.safe_pickle import loads_restricted
    marker = tmp_path / "ran"
    # GLOBAL module name, then a call with one string argument, as protocol 2 writes it
    body = (b"\x80\x02c" + module.encode() + b"\n" + name.encode() + b"\n"
            + b"X" + len(str(marker)).to_bytes(4, "little") + str(marker).encode() + b"\x85R.")
    with pytest.raises(CurbnetInputError, match="refused: the pickle wants"):
        loads_restricted(body, "evil.pkl")
    assert not marker.exists()


def test_resume_refuses_a_malicious_lightning_checkpoint(tmp_path):
    """`train --resume` loads with weights_only=True: a .ckpt carrying os.system is one error."""
    import torch
    from curbnet import config
    from curbnet.errors import CurbnetInputError
    from curbnet.model.train import TrainConfig, train
    marker = tmp_path / "ran"
    evil = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "epoch": 0, "callbacks": {"x": _System(f"touch {marker}")}}, evil)
    cfg = config.from_dict(TrainConfig, {"out_dir": str(tmp_path), "name": "t", "resume": str(evil),
                                         "model": {"widths": [8, 12], "blocks": [0, 1]},
                                         "data": {"samples_per_epoch": 2, "batch_size": 2},
                                         "augment": {"crop_width": 32}, "trainer": {"threads": 1, "max_epochs": 1}})
    samples = _tiny_samples()
    with pytest.raises(CurbnetInputError, match=r"evil\.ckpt: cannot resume: the checkpoint wants .*system"):
        train(cfg, (samples, samples[:1]))
    assert not marker.exists()


def _tiny_samples():
    """Two small labelled samples (as tests/model builds them), enough for a trainer to start."""
    import numpy as np
    from curbnet.model.train.data import sample_from_scan
    from curbnet.scan import Scan
    out = []
    for seed in range(2):
        rng = np.random.default_rng(seed)
        h, w = 16, 64
        valid = rng.random((h, w)) > 0.1
        xyz = (rng.normal(size=(h, w, 3)) * 5).astype(np.float32) * valid[..., None]
        inten = (rng.random((h, w)) * 50).astype(np.float32) * valid
        labels = (rng.integers(1, 14, (h, w)) * valid).astype(np.uint8)
        out.append(sample_from_scan(Scan(xyz, inten, valid, labels, np.eye(4), 0.0, name=str(seed)), valid & (labels == 4), "rangenet"))
    return out
