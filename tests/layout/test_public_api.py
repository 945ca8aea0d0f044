"""The public API and the CLI's commands and flags survive the layout move (issue 17).

Later work may add flags and commands; none of these may go.
"""
from __future__ import annotations

import argparse

import curbnet
from curbnet.cli import build_parser

# Every command and flag of the CLI before the move (read off its parser).
CLI_BEFORE = {
    "bench": ["--checkpoint", "--config", "--frames", "--labels", "--threads", "--warmup", "data"],
    "convert": ["--verify", "out", "src"],
    "demo": ["--frames", "--out"],
    "detect": ["--checkpoint", "--config", "--labels", "--no-map", "--out", "--threads", "data"],
    "evaluate": ["--config", "--data", "--no-report", "--out", "--sim-frames", "--split"],
    "show": ["--frame", "--out", "scan"],
    "simulate": ["--bench", "--frames", "--scenario", "--seed", "out"],
    "train": ["--config", "--resume"],
}


def cli_flags() -> dict[str, set[str]]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {o for a in sp._actions for o in (a.option_strings or [a.dest])} for name, sp in sub.choices.items()}


def test_cli_keeps_every_command_and_flag():
    now = cli_flags()
    for cmd, flags in CLI_BEFORE.items():
        assert cmd in now, f"command {cmd} is gone"
        assert set(flags) <= now[cmd], f"{cmd} lost {sorted(set(flags) - now[cmd])}"


def test_public_names():
    from curbnet.detector import CurbDetector, CurbResult, DetectorConfig
    from curbnet.hybrid import HybridDetector
    assert curbnet.CurbDetector is CurbDetector and curbnet.CurbResult is CurbResult
    assert curbnet.DetectorConfig is DetectorConfig and curbnet.HybridDetector is HybridDetector
    assert callable(curbnet.load_sequence) and callable(curbnet.curb_truth)
    assert curbnet.Scan.__name__ == "Scan"
    assert set(curbnet.__all__) >= {"Scan", "load_sequence", "curb_truth", "CurbDetector", "CurbResult", "HybridDetector"}
