"""Synthetic street sequences with exact curb truth: curbnet's embedded default data.

`simulate(scenario, frames, seed, sensor=...)` yields (Scan, SimTruth) in memory (sensor: the
Pandar64 by default, or "hdl64"); `write_sequence` writes the organized layout plus
OUT/truth/NNN.npz; `write_kitti_sequence` a SemanticKITTI sequence folder; `SCENARIOS` names and
describes the scenarios.
"""
from .generate import render, simulate, source_key, write_kitti_sequence, write_sequence
from .scenarios import SCENARIOS, build_scene
from .truth import SimTruth, read_truth

__all__ = ["SCENARIOS", "SimTruth", "build_scene", "read_truth", "render", "simulate", "source_key", "write_kitti_sequence",
           "write_sequence"]
