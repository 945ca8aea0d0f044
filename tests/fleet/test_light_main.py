"""`curbnet detect --workers N` keeps its main process light: the config is loaded and checked by a
pool worker (fleet.load_config), so the main process never imports the detector stack; and the
detector stack itself no longer imports scipy.signal (road_angles' toe-finding is its own) nor
pypcd4 (imported with the first frame). (scipy.stats, .ndimage and .optimize still come with filterpy.)"""
from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from fleet_data import fleet_seqs  # noqa: F401  (fleet_seqs: a fixture)
from curbnet import config
from curbnet.detector import DetectorConfig
from curbnet.errors import CurbnetInputError
from curbnet.fleet import load_config

DEFAULT = Path(__file__).resolve().parents[2] / "configs" / "default.yaml"
HEAVY = ("curbnet.detector", "curbnet.runner", "numba", "open3d", "filterpy", "scipy", "matplotlib", "torch")


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys, json; print(json.dumps(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_config_round_trips_through_its_dict():
    # the workers rebuild the DetectorConfig from the dict the main process got: the same config
    cfg = config.load(DetectorConfig, DEFAULT)
    assert config.from_dict(DetectorConfig, config.to_dict(cfg)) == cfg
    assert load_config(DEFAULT) == config.to_dict(cfg) == load_config(None)


def test_bad_config_is_one_error_that_survives_pickling(tmp_path):
    # a pool worker loads the config: its error must reach the main process as the same one line
    bad = tmp_path / "bad.yaml"
    bad.write_text("road_angles:\n  median_size: 0\n")
    with pytest.raises(CurbnetInputError) as info:
        load_config(bad)
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is CurbnetInputError
    assert (back.source, back.problem, str(back)) == (info.value.source, info.value.problem, str(info.value))
    assert back.source == str(bad) and "median_size" in back.problem


def test_detector_stack_imports_no_signal_or_pcd_reader():
    mods = _modules_after("import curbnet.runner")
    assert not {"scipy.signal", "pypcd4"} & mods


def test_pool_run_main_process_stays_light(fleet_seqs, tmp_path):
    # the run itself, in a fresh interpreter (its outputs match serial's: tests/fleet/test_fleet.py)
    out = tmp_path / "pool"
    code = (f"from curbnet.cli import main\n"
            f"assert main(['detect', {str(fleet_seqs)!r}, '--out', {str(out)!r}, '--labels', 'gt', "
            f"'--workers', '2', '--no-map']) == 0")
    heavy = sorted(m for m in _modules_after(code) if m.split(".")[0] in HEAVY or m in HEAVY)
    assert heavy == []
    assert json.loads((out / "run.json").read_text())["ok"] == 4


def test_pool_run_with_bad_config_exits_2_writing_nothing(fleet_seqs, tmp_path, capsys):
    from curbnet.cli import main
    bad = tmp_path / "bad.yaml"
    bad.write_text("road_angles:\n  median_size: 0\n")
    out = tmp_path / "out"
    assert main(["detect", str(fleet_seqs), "--out", str(out), "--labels", "gt", "--workers", "2",
                 "--config", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "bad.yaml" in err and "median_size" in err
    assert not out.exists() or not any(out.iterdir())
