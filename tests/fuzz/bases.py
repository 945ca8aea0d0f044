"""The valid inputs the fuzz cases corrupt, and the outputs a good run made from them.

- `pandaset`: a two-frame PandaSet devkit folder cut from real sequence 002 (frames 00 and 01,
  every 20th row of lidar and semseg alike, ~5k points a frame, so a case runs in a fraction of a
  second), with 002's own poses.json and timestamps.json.
- `organized`: a two-frame simulated organized folder (PCD + PNG + poses.json).
- `kitti`: a two-frame simulated SemanticKITTI sequence (HDL-64E: velodyne/, labels/, times.txt,
  calib.txt, poses.txt).
- `outputs`: a good `detect` run on each base and a good `convert` of the PandaSet and KITTI ones; every
  case starts from a copy, so "OUT unchanged" is checked against a real earlier result.
"""
from __future__ import annotations

import gzip
import json
import pickle
import shutil
from dataclasses import dataclass
from pathlib import Path

from harness import run_inprocess

ROW_STEP = 20


@dataclass
class Bases:
    root: Path
    pandaset: Path | None      # None when the real data is absent
    organized: Path
    kitti: Path
    outputs: dict[str, Path]   # "detect-pandaset", "detect-organized", "convert-pandaset"


def make_pandaset(src: Path, dst: Path) -> Path:
    import pandas as pd
    (dst / "lidar").mkdir(parents=True)
    (dst / "annotations" / "semseg").mkdir(parents=True)
    for name in ("poses.json", "timestamps.json"):
        shutil.copy(src / "lidar" / name, dst / "lidar" / name)
    for frame in ("00", "01"):
        df = pd.read_pickle(src / "lidar" / f"{frame}.pkl.gz").iloc[::ROW_STEP].reset_index(drop=True)
        sem = pd.read_pickle(src / "annotations" / "semseg" / f"{frame}.pkl.gz").iloc[::ROW_STEP].reset_index(drop=True)
        (dst / "lidar" / f"{frame}.pkl.gz").write_bytes(gzip.compress(pickle.dumps(df, protocol=5), mtime=0))
        (dst / "annotations" / "semseg" / f"{frame}.pkl.gz").write_bytes(gzip.compress(pickle.dumps(sem, protocol=5), mtime=0))
    return dst


def make_organized(dst: Path) -> Path:
    from curbnet import sim
    return sim.write_sequence(dst, "straight", 2, seed=3)


def make_kitti(dst: Path) -> Path:
    from curbnet.sim.generate import write_kitti_sequence
    return write_kitti_sequence(dst, "straight", 2, seed=3)


def good_run(argv: list[str]) -> None:
    o = run_inprocess(argv)
    if o.code != 0:
        raise RuntimeError(f"the base input fails: curbnet {' '.join(map(str, argv))}: {o.stderr.strip()}")


def build(root: Path, pandaset_002: Path | None) -> Bases:
    root.mkdir(parents=True, exist_ok=True)
    pandaset = make_pandaset(pandaset_002, root / "pandaset") if pandaset_002 is not None else None
    organized = make_organized(root / "organized")
    kitti = make_kitti(root / "kitti")
    outputs = {}
    bases = {"organized": organized, "kitti": kitti, **({"pandaset": pandaset} if pandaset else {})}
    for name, src in bases.items():
        out = root / "outputs" / f"detect-{name}"
        good_run(["detect", src, "--out", out, "--labels", "gt", "--no-map"])
        outputs[f"detect-{name}"] = out
    for name, src in bases.items():
        if name != "organized":
            out = root / "outputs" / f"convert-{name}"
            good_run(["convert", src, out])
            outputs[f"convert-{name}"] = out
    (root / "bases.json").write_text(json.dumps({k: str(v) for k, v in outputs.items()}))
    return Bases(root, pandaset, organized, kitti, outputs)
