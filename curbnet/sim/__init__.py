"""Synthetic Pandar64 street sequences with exact curb truth: curbnet's embedded default data.

`simulate(scenario, frames, seed)` yields (Scan, SimTruth) in memory; `write_sequence` writes the
organized layout plus OUT/truth/NNN.npz; `SCENARIOS` names and describes the scenarios.
"""
from .generate import render, simulate, source_key, write_sequence
from .scenarios import SCENARIOS, build_scene
from .truth import SimTruth, read_truth

__all__ = ["SCENARIOS", "SimTruth", "build_scene", "read_truth", "render", "simulate", "source_key", "write_sequence"]
