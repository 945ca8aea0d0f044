"""A run killed midway (SIGKILL: no handler, no finally) leaves OUT exactly as it was; while it
runs a second writer is refused; the next run removes what the killed one left beside OUT."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness import REPO, refusal_problems, run_inprocess, snapshot

FRAMES = 12


def long_pandaset(root: Path, dst: Path) -> Path:
    """The first FRAMES frames of 002 (symlinked): a run of many seconds, to be killed in."""
    (dst / "lidar").mkdir(parents=True)
    (dst / "annotations" / "semseg").mkdir(parents=True)
    for name in ("poses.json", "timestamps.json"):
        shutil.copy(root / "lidar" / name, dst / "lidar" / name)
    for p in sorted((root / "lidar").glob("*.pkl.gz"))[:FRAMES]:
        (dst / "lidar" / p.name).symlink_to(p.resolve())
        (dst / "annotations" / "semseg" / p.name).symlink_to((root / "annotations" / "semseg" / p.name).resolve())
    return dst


def start(argv: list) -> subprocess.Popen:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "curbnet.cli", *map(str, argv)], cwd=REPO, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def wait_for_partial(proc: subprocess.Popen, parent: Path, name: str, pattern: str, timeout: float = 600) -> Path:
    """The killed-to-be run's temp folder, once it holds a written frame."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for tmp in parent.glob(f".{name}.tmp-*"):
            if any(tmp.rglob(pattern)):
                return tmp
        if proc.poll() is not None:
            pytest.fail(f"the run ended (code {proc.returncode}) before it could be killed: {proc.stderr.read()[-500:]}")
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no frame written in time")


def out_part(snap: dict[str, str], name: str) -> dict[str, str]:
    return {k: v for k, v in snap.items() if k == name or k.startswith(f"{name}/")}


def test_detect_killed_midway(bases, pandaset_root, tmp_path):
    data = long_pandaset(pandaset_root, tmp_path / "data")
    outs = tmp_path / "outs"
    outs.mkdir()
    out = outs / "OUT"
    shutil.copytree(bases.outputs["detect-pandaset"], out)  # an earlier good run
    before = snapshot(outs)
    proc = start(["detect", data, "--out", out, "--labels", "gt", "--no-map"])
    try:
        tmp = wait_for_partial(proc, outs, "OUT", "*.npz")
        # a second writer while the first runs: refused at once, OUT untouched
        second = run_inprocess(["detect", bases.pandaset, "--out", out, "--labels", "gt", "--no-map"])
        assert refusal_problems(second, "detect") == [] and "another curbnet run is writing it" in second.stderr
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    after = snapshot(outs)
    assert out_part(after, "OUT") == before, "the killed run changed OUT"
    assert tmp.is_dir() and any(tmp.glob("*.npz")), "the kill came after the run had written frames"
    # the next run on OUT cleans up what the killed one left beside it
    assert run_inprocess(["detect", bases.pandaset, "--out", out, "--labels", "gt", "--no-map"]).code == 0
    assert sorted(p.name for p in outs.iterdir()) == ["OUT"]
    assert sorted(p.name for p in out.iterdir()) == ["00.npz", "01.npz", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["data"] == str(bases.pandaset)


@pytest.mark.slow
def test_convert_killed_midway(bases, pandaset_root, tmp_path):
    data = long_pandaset(pandaset_root, tmp_path / "data")
    outs = tmp_path / "outs"
    outs.mkdir()
    proc = start(["convert", data, outs / "ORG"])
    try:
        tmp = wait_for_partial(proc, outs, "ORG", "*.pcd")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (outs / "ORG").exists(), "the killed conversion left an OUT"
    assert tmp.is_dir() and any(tmp.rglob("*.pcd"))
    assert run_inprocess(["convert", bases.pandaset, outs / "ORG"]).code == 0
    assert sorted(p.name for p in outs.iterdir()) == ["ORG"]
    assert sorted(p.name for p in (outs / "ORG" / "lidar").iterdir()) == ["00.pcd", "01.pcd"]
