"""curbnet.heap: the glibc thresholds are set once per process, and the opt-out is honoured."""
import platform
import subprocess
import sys

import pytest

CHECK = ("import curbnet.heap as h; a = h.retain_freed_memory(); b = h.retain_freed_memory(); "
         "print(a, b)")


def _run(env_value):
    env = {"PATH": "/usr/bin:/bin"}
    if env_value is not None:
        env["CURBNET_KEEP_HEAP"] = env_value
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, env=env, check=True)
    return out.stdout.split()


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_glibc_takes_the_thresholds_once():
    assert _run(None) == ["True", "True"]


def test_opt_out_changes_nothing():
    assert _run("0") == ["False", "False"]


def test_detector_construction_sets_them(monkeypatch):
    import curbnet.detector as detector
    calls = []
    monkeypatch.setattr(detector, "retain_freed_memory", lambda: calls.append(1) or True)
    detector.CurbDetector()
    assert calls == [1]
