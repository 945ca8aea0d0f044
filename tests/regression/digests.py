"""Digests of `curbnet detect` outputs, to prove that a refactor changed no result.

`detect_digests` runs the CLI's detect loop over a sequence into a scratch folder and hashes the
arrays of every OUT/<frame>.npz (array bytes, dtype and shape: zip timestamps do not count).
Run this file to (re)record `detect_digests.json`; a behaviour change that is meant must say so in
its commit, with the new digests.

The digests are kept per CPU kind (`cpu_kind`): NumPy picks its SIMD loops (and OpenBLAS its
kernels) by the CPU at run time, and a sum or a solve in another order differs in the last bit,
which the next frames carry on (registration, queue, fits). Measured: 97e7d2b's digests, recorded
on an Intel host, differ on an AMD EPYC (AVX2) from frame 003 of the simulated sequence on, with
no code changed. Running this file replaces the current CPU kind's record and keeps the others
only when `--keep-others` is given (a behaviour change invalidates every kind's record).
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RECORD = HERE / "detect_digests.json"
PANDASET_FRAMES = 20              # the first 20 frames of PandaSet 002
SIM = ("intersection", 12, 7)     # scenario, frames, seed


def cpu_kind() -> str:
    """The CPU's vendor and model name and the SIMD levels NumPy found: what decides the last bit."""
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    from numpy._core._multiarray_umath import __cpu_features__ as features
    simd = ",".join(k for k in ("AVX2", "FMA3", "AVX512F", "AVX512_SKX", "AVX512_ICL", "AVX512_SPR") if features.get(k))
    return f"{info.get('vendor_id', '?')} {info.get('model name', '?')} [{simd}]"


def npz_digest(path: Path) -> str:
    h = hashlib.sha256()
    with np.load(path) as z:
        for key in sorted(z.files):
            a = z[key]
            h.update(key.encode() + str(a.dtype).encode() + str(a.shape).encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def out_digests(out: Path) -> dict[str, str]:
    return {p.stem: npz_digest(p) for p in sorted(out.glob("*.npz"))}


def pandaset_subset(root: Path, dst: Path, frames: int = PANDASET_FRAMES) -> Path:
    """A PandaSet folder holding the first `frames` frames of `root` (symlinks; poses, times cut)."""
    (dst / "lidar").mkdir(parents=True)
    (dst / "annotations" / "semseg").mkdir(parents=True)
    for name in ("poses.json", "timestamps.json"):
        data = json.loads((root / "lidar" / name).read_text())
        (dst / "lidar" / name).write_text(json.dumps(data))
    for p in sorted((root / "lidar").glob("*.pkl.gz"))[:frames]:
        (dst / "lidar" / p.name).symlink_to(p)
        sem = root / "annotations" / "semseg" / p.name
        if sem.exists():
            (dst / "annotations" / "semseg" / p.name).symlink_to(sem)
    return dst


def sim_sequence(dst: Path) -> Path:
    from curbnet import sim
    scenario, frames, seed = SIM
    return sim.write_sequence(dst, scenario, frames, seed)


def detect_digests(data: Path, work: Path, labels: str = "gt") -> dict[str, str]:
    """Run `curbnet detect DATA --labels LABELS --no-map` in a subprocess; digests of its npz files."""
    out = work / "out"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run([sys.executable, "-m", "curbnet.cli", "detect", str(data), "--out", str(out),
                        "--labels", labels, "--no-map"], capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise RuntimeError(f"curbnet detect failed: {r.stderr.strip()}")
    return out_digests(out)


def record(pandaset_root: Path) -> dict:
    """Every recorded case: true labels on both sequences, the label-free detector (`none`) on both,
    and the hybrid (`model`: the network, its split refinement and score) on the simulated one."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ps, sim_dir = pandaset_subset(pandaset_root, tmp / "ps"), sim_sequence(tmp / "sim")
        rec = {"pandaset_002_first20_gt": detect_digests(ps, tmp / "a"),
               "sim_intersection_gt": detect_digests(sim_dir, tmp / "b"),
               "pandaset_002_first20_none": detect_digests(ps, tmp / "c", "none"),
               "sim_intersection_none": detect_digests(sim_dir, tmp / "d", "none"),
               "sim_intersection_model": detect_digests(sim_dir, tmp / "e", "model")}
    return rec


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--keep-others"]
    root = Path(args[0]) if args else HERE.parents[1].parent / "shared" / "data" / "pandaset" / "002"
    kinds = json.loads(RECORD.read_text()) if "--keep-others" in sys.argv and RECORD.is_file() else {}
    kinds[cpu_kind()] = record(root)
    RECORD.write_text(json.dumps(kinds, indent=1, sort_keys=True) + "\n")
    print(f"recorded {sum(len(v) for v in kinds[cpu_kind()].values())} frame digests for {cpu_kind()} -> {RECORD}")
