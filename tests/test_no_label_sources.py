"""tools/no_label_sources.py on a simulated tuning street: sources switched off, false cells by distance."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import load_script


def load_tool():
    return load_script("tools/no_label_sources.py", "no_label_sources")


def test_a_simulated_street_counts_each_source_and_bins_every_false_cell(monkeypatch):
    t = load_tool()
    monkeypatch.setattr(t, "SIM_FRAMES", 3)
    frames, parts = t.simulated_frames("straight:100", "pandar64", "default")
    assert len(frames) == 3 and list(parts.values()) == [(0, 3)]
    from curbnet.detector import DetectorConfig
    from curbnet.runner import make_detector
    res = {name: t.count(make_detector("gt", c, None, 1), frames, parts)
           for name, c in t.ablations(DetectorConfig()).items()}
    assert set(res) >= {"as configured", "no strip", "none of the four"}
    (tp, fp, by_class, by_dist), = res["as configured"].values()
    assert tp > 0 and int(by_dist.sum()) == fp == sum(by_class.values())
    none_tp = next(iter(res["none of the four"].values()))[0]
    assert none_tp < tp                                   # the sources find true cells


def test_generalization_seeds_and_bad_streets_are_refused():
    t = load_tool()
    for bad in ("curve:90001", "curve:70000", "curve", "curve:x"):
        with pytest.raises(SystemExit):
            t.simulated_frames(bad, "pandar64", "default")
