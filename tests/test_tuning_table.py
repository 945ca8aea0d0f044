"""tools/tuning_table.py: its config overrides, and one street scored as the detector scores it."""
from __future__ import annotations

import pytest

from helpers import load_script


def load_tool():
    return load_script("tools/tuning_table.py", "tuning_table")


def test_overrides_reach_the_config_and_bad_ones_stop_it():
    t = load_tool()
    cfg = t.detector_config(None, ["features.back_edge_m=6", "ground.stack_faces=true", "memory_frames=0"])
    assert cfg.features.back_edge_m == 6.0 and cfg.ground.stack_faces is True and cfg.memory_frames == 0
    assert t.detector_config(None, []).features.back_edge_m == 12.0     # the shipped default, untouched
    for bad in ("features.no_such_key=1", "nosection.x=1", "features.back_edge_m", "features.height_min=0.5"):
        with pytest.raises(SystemExit):
            t.detector_config(None, [bad])


def test_one_street_task_scores_the_detector(monkeypatch):
    t = load_tool()
    monkeypatch.setattr(t, "FRAMES", 2)
    cfg = t.detector_config(None, [])
    on = t.sim_task((cfg, ("gt",), "pandar64", "straight", 100, "default", None))["gt"]
    off = t.sim_task((t.detector_config(None, ["features.height_min=0.25"]), ("gt",), "pandar64", "straight", 100,
                      "default", None))["gt"]
    assert 0.3 < on["f1"] <= 1.0 and on["truth_points"] > 0
    assert on["pred_points"] > off["pred_points"]                          # an override changes the detector


def test_modes_sharing_the_simulated_scans_score_as_each_alone(monkeypatch):
    # One task gives every mode's detector the same scan objects: no mode may see another's traces.
    t = load_tool()
    monkeypatch.setattr(t, "FRAMES", 2)
    cfg = t.detector_config(None, [])
    both = t.sim_task((cfg, ("model", "gt", "none"), "pandar64", "parked-cars", 100, "default", None))
    for m in ("model", "gt", "none"):
        assert both[m] == t.sim_task((cfg, (m,), "pandar64", "parked-cars", 100, "default", None))[m]
