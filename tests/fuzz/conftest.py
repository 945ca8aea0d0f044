"""Session fixtures of the fuzz suite: the valid bases every case corrupts (built once)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bases import Bases, build  # noqa: E402


@pytest.fixture(scope="session")
def bases(tmp_path_factory) -> Bases:
    env = os.environ.get("CURBNET_DATA")  # as tests/conftest.py finds the data
    real = (Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data") / "pandaset" / "002"
    return build(tmp_path_factory.mktemp("fuzz-bases"), real if (real / "lidar").is_dir() else None)
