"""tools/feature_lanes.py: the feature stage's per-thread timeline on a simulated sequence."""
from __future__ import annotations

import pytest

from helpers import load_script


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    from curbnet.sim.generate import write_sequence
    out = tmp_path_factory.mktemp("lanes") / "seq"
    write_sequence(out, "parked-cars", 2, seed=3)
    return out


@pytest.mark.parametrize("threads", [1, 2])
def test_the_timeline_names_each_pass_on_its_thread(street, capsys, threads):
    tool = load_script("tools/feature_lanes.py", "feature_lanes")
    assert tool.main([str(street), "--labels", "gt", "--frames", "6", "--threads", str(threads)]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[2:]]
    lanes = {(r[0], r[1]) for r in rows}
    assert ("main", "curb_features") in lanes and ("main", "line_agreement") in lanes
    # Two threads: the column search runs on the worker; one: everything in line.
    assert (("second", "line_candidates") in lanes) == (threads == 2)
    for r in rows:                                          # start + duration = end, all >= 0
        start, takes, ends = map(float, r[3:6])
        assert start >= 0 and takes >= 0 and abs(start + takes - ends) < 0.02
    # The wrapped functions are the package's own again afterwards.
    import curbnet.detector
    import curbnet.stages.features as features
    assert curbnet.detector.curb_features.__module__ == "curbnet.stages.features"
    assert features.line_candidates.__module__ == "curbnet.stages.features.height_step"


def test_a_frame_that_is_not_there_is_one_line(street):
    tool = load_script("tools/feature_lanes.py", "feature_lanes")
    with pytest.raises(SystemExit, match="no frame 9"):
        tool.main([str(street), "--frame", "9"])
