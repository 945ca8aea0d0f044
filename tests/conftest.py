"""Shared fixtures. Real data is found through CURBNET_DATA (default ../shared/data)."""
from __future__ import annotations

from pathlib import Path

import pytest

from helpers import data_root  # noqa: F401  (tests import it from helpers)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def pandaset_root() -> Path:
    root = data_root() / "pandaset" / "002"
    if not (root / "lidar").is_dir():
        pytest.skip(f"real PandaSet sequence not found at {root} (set CURBNET_DATA to the folder holding pandaset/002)")
    return root


@pytest.fixture(scope="session")
def pandaset_seq(pandaset_root):
    from curbnet.io.pandaset import PandasetSequence
    return PandasetSequence(pandaset_root)
