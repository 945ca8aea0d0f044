"""tools/ab_bench.py: it reads `curbnet bench` output, and an arm imports its own tree only from
outside the checkouts (inside one, `python -m` takes the working directory first)."""
from __future__ import annotations

import pytest

from helpers import REPO as ROOT, load_script


def load_tool():
    return load_script("tools/ab_bench.py", "ab_bench")


def test_parse_bench_reads_the_stage_medians():
    t = load_tool()
    out = """curbnet bench: 60 frames of X, labels model, CNN on 2 threads (onnxruntime)
  stage            median         p90
  ground             2.27 ms     2.94 ms
  cnn               41.67 ms    46.86 ms
  road_angles        1.28 ms     1.88 ms
  total             82.19 ms    90.76 ms
  geometric stages exclude: registration, cnn
  frames/s (all stages, wall clock) 12.0
"""
    assert t.parse_bench(out) == {"ground": 2.27, "cnn": 41.67, "road_angles": 1.28, "total": 82.19}


def test_an_arm_imports_its_own_tree_only_from_outside_the_checkout(tmp_path):
    t = load_tool()
    other = tmp_path / "other"
    (other / "curbnet").mkdir(parents=True)
    (other / "curbnet" / "__init__.py").write_text("")
    assert t.imported_from(other, tmp_path) == other.resolve()          # outside: PYTHONPATH wins
    assert t.imported_from(other, ROOT) != other.resolve()              # inside a checkout: '' comes first
    assert t.imported_from(ROOT, tmp_path) == ROOT


def test_bad_revision_is_one_line(capsys):
    t = load_tool()
    with pytest.raises(SystemExit, match="ab_bench: no-such-rev-xyz"):
        t.main(["no-such-rev-xyz", str(ROOT)])
