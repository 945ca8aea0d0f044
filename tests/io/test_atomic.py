"""io.atomic.run_folder: a whole run's folder replaced in one step, or not at all."""
from __future__ import annotations

import fcntl
import os
import sys
from pathlib import Path

import pytest

from curbnet.errors import CurbnetInputError
from curbnet.io import atomic
from curbnet.io.atomic import run_folder

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fuzz"))
from harness import make_readonly  # noqa: E402


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def old_run(out, marker="summary.json"):
    out.mkdir(parents=True)
    (out / marker).write_text("old")
    (out / "stale.npz").write_text("old frame")
    return out


def test_success_replaces_the_folder_whole(tmp_path):
    out = old_run(tmp_path / "OUT")
    with run_folder(out, marker="summary.json") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".OUT.tmp-")
        (tmp / "summary.json").write_text("new")
        (tmp / "00.npz").write_text("new frame")
    assert listing(out) == ["00.npz", "summary.json"]  # the stale frame is gone
    assert listing(tmp_path) == ["OUT", "OUT/00.npz", "OUT/summary.json"]  # no temp, no lock left


@pytest.mark.parametrize("exc", [CurbnetInputError("x", "bad frame"), KeyboardInterrupt(), RuntimeError("bug")])
def test_failure_leaves_the_folder_as_it_was(tmp_path, exc):
    out = old_run(tmp_path / "OUT")
    with pytest.raises(type(exc)):
        with run_folder(out, marker="summary.json") as tmp:
            (tmp / "00.npz").write_text("half a run")
            raise exc
    assert listing(out) == ["stale.npz", "summary.json"] and (out / "summary.json").read_text() == "old"
    assert listing(tmp_path) == ["OUT", "OUT/stale.npz", "OUT/summary.json"]


def test_absent_folder_stays_absent_on_failure(tmp_path):
    with pytest.raises(CurbnetInputError):
        with run_folder(tmp_path / "new" / "OUT"):
            raise CurbnetInputError("x", "bad")
    assert listing(tmp_path) == ["new"]


@pytest.mark.parametrize("where", ["same", "inside", "parent", "grandparent"])
def test_overlap_with_the_input_is_refused(tmp_path, where):
    src = tmp_path / "a" / "SRC"
    (src / "lidar").mkdir(parents=True)
    (src / "lidar" / "00.pkl.gz").write_text("data")
    out = {"same": src, "inside": src / "lidar" / "x", "parent": src.parent, "grandparent": tmp_path}[where]
    with pytest.raises(CurbnetInputError, match="the input"):
        with run_folder(out, inputs=[src]):
            pass
    assert (src / "lidar" / "00.pkl.gz").read_text() == "data"


def test_a_folder_that_is_no_run_is_not_replaced(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("years of work")
    with pytest.raises(CurbnetInputError, match=r"not a curbnet output \(no summary.json inside\)"):
        with run_folder(home, marker="summary.json"):
            pass
    assert (home / "thesis.tex").read_text() == "years of work"
    (tmp_path / "empty").mkdir()
    with run_folder(tmp_path / "empty", marker="summary.json") as tmp:  # an empty folder is fine
        (tmp / "summary.json").write_text("{}")


def test_a_regular_file_is_refused(tmp_path):
    f = tmp_path / "OUT"
    f.write_text("a file")
    with pytest.raises(CurbnetInputError, match="exists and is not a folder"):
        with run_folder(f):
            pass
    assert f.read_text() == "a file"


def test_a_second_writer_is_refused(tmp_path):
    out = old_run(tmp_path / "OUT")
    fd = os.open(tmp_path / ".OUT.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as a running curbnet holds it
    try:
        with pytest.raises(CurbnetInputError, match="another curbnet run is writing it"):
            with run_folder(out, marker="summary.json"):
                pass
    finally:
        os.close(fd)
    assert listing(out) == ["stale.npz", "summary.json"]
    with run_folder(out, marker="summary.json") as tmp:  # released (or its holder killed): free again
        (tmp / "summary.json").write_text("new")


def test_leftovers_of_killed_runs_are_cleaned(tmp_path):
    out = old_run(tmp_path / "OUT")
    for name in (".OUT.tmp-4242-deadbeef", ".OUT.k2j3h4g5", ".OUT.old"):  # ours; older versions' mkdtemp
        (tmp_path / name).mkdir()
        (tmp_path / name / "big.pcd").write_text("x" * 1000)
    (tmp_path / ".OTHER.tmp-1-ab").mkdir()   # another output's: not ours to touch
    (tmp_path / ".OUT.lock").write_text("123")  # a killed run's lock file, no longer held
    with run_folder(out, marker="summary.json") as tmp:
        (tmp / "summary.json").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".OTHER.tmp-1-ab", "OUT"]


def test_an_old_folder_set_aside_by_a_killed_swap_is_restored(tmp_path):
    (tmp_path / ".OUT.old-77").mkdir()
    (tmp_path / ".OUT.old-77" / "summary.json").write_text("old")
    with pytest.raises(CurbnetInputError):
        with run_folder(tmp_path / "OUT", marker="summary.json"):
            raise CurbnetInputError("x", "bad")
    assert (tmp_path / "OUT" / "summary.json").read_text() == "old"


def test_swap_without_renameat2(tmp_path, monkeypatch):
    monkeypatch.setattr(atomic, "_exchange", lambda a, b: False)
    out = old_run(tmp_path / "OUT")
    with run_folder(out, marker="summary.json") as tmp:
        (tmp / "summary.json").write_text("new")
    assert listing(tmp_path) == ["OUT", "OUT/summary.json"] and (out / "summary.json").read_text() == "new"


@pytest.mark.parametrize("target", ["OUT", "OUT/inside"])
def test_a_read_only_folder_is_refused(tmp_path, target):
    out = old_run(tmp_path / "OUT")
    undo = make_readonly(out)
    try:
        with pytest.raises(CurbnetInputError, match="read-only"):
            with run_folder(tmp_path / target, marker="summary.json") as tmp:
                (tmp / "summary.json").write_text("new")
    finally:
        undo()
    assert listing(out) == ["stale.npz", "summary.json"]
