"""The fuzz suite: every generated corruption (cases.py) must be refused by the house rule.

Exit code 2, one stderr line (curbnet's error line), no traceback, the output folder of an
earlier good run exactly as it was, the input untouched. The default suite runs a seeded sample
of every family; the rest is marked slow (`pytest -m slow tests/fuzz` runs it).
"""
from __future__ import annotations

import shutil

import pytest

from cases import all_cases
from harness import refusal_problems, run_inprocess, run_subprocess, snapshot

CASES = all_cases()


def _params():
    return [pytest.param(c, id=c.id, marks=() if c.default else (pytest.mark.slow,)) for c in CASES]


def default_argv(case, src, out, frame) -> list:
    if case.command == "detect":
        return ["detect", src, "--out", out, "--labels", "gt", "--no-map"]
    if case.command == "convert":
        return ["convert", src, out]
    if case.command == "show":
        return ["show", src, "--out", out] + (["--frame", frame] if frame else [])
    if case.command == "bench":
        return ["bench", src, "--frames", "2", "--warmup", "0"]
    raise ValueError(case.command)


def prepare_output(case, bases, out) -> None:
    """OUT as an earlier good run left it (detect, convert), or a folder of earlier PNGs (show)."""
    if case.command == "detect":
        shutil.copytree(bases.outputs[f"detect-{case.base}"], out)
    elif case.command == "convert":
        # an earlier conversion of this base (the organized base is no conversion: take the KITTI one's)
        shutil.copytree(bases.outputs.get(f"convert-{case.base}", bases.outputs["convert-kitti"]), out)
    elif case.command == "show":
        out.mkdir(parents=True)
        (out / "earlier_bev.png").write_bytes(b"an earlier render")


@pytest.mark.parametrize("case", _params())
def test_corruption_is_refused(case, bases, tmp_path):
    base = {"pandaset": bases.pandaset, "organized": bases.organized, "kitti": bases.kitti}.get(case.base)
    if case.base == "pandaset" and base is None:
        pytest.skip("real PandaSet 002 not found (CURBNET_DATA): the PandaSet bases are cut from it")
    src, work, outs = tmp_path / "src", tmp_path / "work", tmp_path / "outs"
    work.mkdir()
    shutil.copytree(base, src)
    frame = case.mutate(src, case.rng()) if case.mutate else None
    out = outs / "OUT"
    prepare_output(case, bases, out)
    outs.mkdir(exist_ok=True)
    argv = case.argv(src, out, work) if case.argv else default_argv(case, src, out, frame)
    before, src_before = snapshot(outs), snapshot(src)
    outcome = (run_subprocess if case.subprocess else run_inprocess)(argv)
    problems = refusal_problems(outcome, case.command, before, snapshot(outs))
    if snapshot(src) != src_before:
        problems.append("the input changed")
    assert not problems, f"{case.id}: {'; '.join(problems)}\nstderr: {outcome.stderr[-2000:]}"
