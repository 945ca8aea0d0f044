"""Scans read from real PandaSet 002 frames and from a simulated organized sequence are the ones
recorded before the readers were hardened (issue 14): validation must not change an array."""
from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from scan_digests import RECORD, digests, sim_digests  # noqa: E402


def test_pandaset_scans_unchanged(pandaset_root):
    assert digests(pandaset_root) == json.loads(RECORD.read_text())["pandaset_002"]


def test_organized_scans_unchanged(tmp_path):
    assert sim_digests(tmp_path) == json.loads(RECORD.read_text())["sim_organized"]
