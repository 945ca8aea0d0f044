"""The CNN's default thread count (`--threads` not given)."""
import os

import pytest

from curbnet.cli import detect as detect_cli


@pytest.mark.parametrize("cores, want", [(1, 1), (2, 2), (8, 2)])
def test_default_threads_take_the_cores_up_to_two(monkeypatch, cores, want):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(cores)), raising=False)
    assert detect_cli.default_threads() == want
    assert detect_cli.default_threads(pooled=True) == 1            # pool processes share the cores


def test_detect_resolves_the_default_before_the_run(monkeypatch, tmp_path):
    seen = {}

    def fake_one(args, cfg):
        seen["threads"] = args.threads
        return 0

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    monkeypatch.setattr(detect_cli, "_one", fake_one)
    monkeypatch.setattr(detect_cli, "is_sequence", lambda p: True)
    monkeypatch.setattr(detect_cli, "check_output_folder", lambda *a: None)
    import argparse
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    detect_cli.add_parser(sub)
    args = p.parse_args(["detect", str(tmp_path), "--out", str(tmp_path / "out")])
    assert args.threads is None
    assert args.func(args) == 0 and seen["threads"] == 2
    args = p.parse_args(["detect", str(tmp_path), "--out", str(tmp_path / "out"), "--threads", "1"])
    assert args.func(args) == 0 and seen["threads"] == 1
