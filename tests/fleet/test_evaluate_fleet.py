"""`curbnet evaluate` on the fleet executors: the same numbers serially and in a process pool."""
from __future__ import annotations

import hashlib
import json

from curbnet.evaluate import EvaluateConfig, run
from curbnet.evaluate.methods import GROUPS, method_groups


def _numbers(v):
    """results.json without what a run's timing or executor changes."""
    if isinstance(v, dict):
        return {k: _numbers(x) for k, x in v.items() if k not in ("ms", "seconds", "executor", "table", "report")}
    return [_numbers(x) for x in v] if isinstance(v, list) else v


def test_method_groups_keep_the_cnn_rows_together():
    assert method_groups(["seed", "learned", "sun2019", "hybrid", "cylinder3d"]) == \
        [("learned", "hybrid"), ("seed", "sun2019"), ("cylinder3d",)]
    assert sorted(m for g in GROUPS for m in g) == sorted(set(m for g in GROUPS for m in g))   # no method twice


def test_serial_and_pool_give_the_same_results(tmp_path):
    common = dict(data="synthetic", sim_scenarios=("straight", "intersection"), sim_frames=2, threads=1, progress=False,
                  methods=("seed", "sun2019", "learned", "hybrid", "hybrid_no_tracking"), sim_cache=str(tmp_path / "cache"))
    serial = run(EvaluateConfig(out_dir=str(tmp_path / "serial"), **common))
    cached = sorted((tmp_path / "cache").iterdir())
    assert len(cached) == 2 and all((c / "poses.json").is_file() for c in cached)
    stamps = [(c / "poses.json").stat().st_mtime_ns for c in cached]
    pool = run(EvaluateConfig(out_dir=str(tmp_path / "pool"), **common), workers=2)
    assert [(c / "poses.json").stat().st_mtime_ns for c in cached] == stamps      # rendered once, read again
    assert (serial["executor"], pool["executor"]) == ("serial", "processes x2")
    a, b = (json.loads((tmp_path / k / "results.json").read_text()) for k in ("serial", "pool"))
    assert a["config"].pop("out_dir") != b["config"].pop("out_dir")
    assert _numbers(a) == _numbers(b)
    meths = a["datasets"]["synthetic"]["methods"]
    assert list(meths) == ["seed", "sun2019", "learned", "hybrid", "hybrid_no_tracking"]
    assert meths["hybrid"]["scores"]["frames"] == 4 and meths["seed"]["scores"]["truth_points"] > 1000
    for png in ("fig6_synthetic.png", "fig7_synthetic.png", "fig8_synthetic.png"):
        assert hashlib.sha256((tmp_path / "serial" / "report" / png).read_bytes()).digest() == \
            hashlib.sha256((tmp_path / "pool" / "report" / png).read_bytes()).digest()
