"""No command deletes or half-writes what it must not: `convert SRC SRC` (or OUT a parent of SRC,
or inside it) leaves the source byte for byte; an --out that is a file or read-only is one line."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from harness import make_readonly, refusal_problems, run_inprocess, run_subprocess, snapshot


def _source(bases, tmp_path) -> Path:
    if bases.pandaset is None:
        pytest.skip("real PandaSet 002 not found (CURBNET_DATA)")
    src = tmp_path / "data" / "SRC"
    shutil.copytree(bases.pandaset, src)
    return src


@pytest.mark.parametrize("where", ["SRC SRC", "OUT parent of SRC", "OUT grandparent of SRC", "OUT inside SRC"])
def test_convert_never_deletes_its_source(where, bases, tmp_path):
    src = _source(bases, tmp_path)
    out = {"SRC SRC": src, "OUT parent of SRC": src.parent, "OUT grandparent of SRC": tmp_path,
           "OUT inside SRC": src / "organized"}[where]
    before = snapshot(tmp_path)
    o = run_inprocess(["convert", src, out])
    assert refusal_problems(o, "convert", before, snapshot(tmp_path)) == []
    assert "the input" in o.stderr


def test_convert_src_src_in_a_real_process(bases, tmp_path):
    src = _source(bases, tmp_path)
    before = snapshot(tmp_path)
    o = run_subprocess(["convert", src, src])
    assert refusal_problems(o, "convert", before, snapshot(tmp_path)) == []


@pytest.mark.parametrize("command", ["detect", "convert", "show"])
@pytest.mark.parametrize("kind", ["regular file", "read-only folder", "inside a read-only folder"])
def test_unwritable_out_is_one_line(command, kind, bases, tmp_path):
    src = _source(bases, tmp_path)
    outs = tmp_path / "outs"
    outs.mkdir()
    undo = lambda: None  # noqa: E731
    if kind == "regular file":
        out = outs / "OUT"
        out.write_text("a file")
    else:
        ro = outs / "RO"
        shutil.copytree(bases.outputs["detect-pandaset" if command != "convert" else "convert-pandaset"], ro)
        undo = make_readonly(ro)
        out = ro if kind == "read-only folder" else ro / "OUT"
    argv = {"detect": ["detect", src, "--out", out, "--labels", "gt", "--no-map"], "convert": ["convert", src, out],
            "show": ["show", src, "--out", out]}[command]
    before = snapshot(outs)
    try:
        o = run_inprocess(argv)
    finally:
        undo()
    assert refusal_problems(o, command, before, snapshot(outs)) == []
    assert ("not a folder" if kind == "regular file" else "read-only") in o.stderr


def test_simulate_does_not_replace_a_folder_that_is_no_sequence(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "notes.txt").write_text("keep me")
    before = snapshot(tmp_path)
    o = run_inprocess(["simulate", home, "--frames", "1"])
    assert refusal_problems(o, "simulate", before, snapshot(tmp_path)) == []
    assert "no poses.json inside" in o.stderr
