"""Helpers the tests import (not fixtures): data location, random scans, free ports, scripts.

They live here, not in a conftest.py, so `from helpers import ...` names one module whichever
test folders pytest collects first (several folders have a conftest.py of their own).
"""
from __future__ import annotations

import importlib.util
import os
import socket
from pathlib import Path
from types import ModuleType

import numpy as np

from curbnet import pandar64
from curbnet.scan import Scan

REPO = Path(__file__).resolve().parents[1]


def load_script(relative: str, name: str) -> ModuleType:
    """A repository script that is no package module (tools/*.py, train.py), loaded by its path."""
    spec = importlib.util.spec_from_file_location(name, REPO / relative)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def data_root() -> Path:
    env = os.environ.get("CURBNET_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def random_scan(seed: int = 0, h: int = pandar64.H, w: int = pandar64.W, labels: bool = True, name: str = "000") -> Scan:
    """A scan of random finite values, for I/O round trips."""
    rng = np.random.default_rng(seed)
    valid = rng.random((h, w)) > 0.2
    xyz = (rng.normal(size=(h, w, 3)) * 10).astype(np.float32) * valid[..., None]
    inten = (rng.random((h, w)) * 255).astype(np.float32) * valid
    lab = (rng.integers(1, 14, (h, w)) * valid).astype(np.uint8) if labels else None
    return Scan(xyz, inten, valid, lab, np.eye(4), 0.5, name=name)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
