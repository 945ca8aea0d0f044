"""`curbnet detect` gives the recorded outputs, to the bit (digests in detect_digests.json).

The digests were recorded before the layout move (issue 17), so a refactor that changes any
output fails here; those of the label-free detector (`none`) and the hybrid (`model`) since
2026-12-17. A change of behaviour that is meant re-records them (`python
tests/regression/digests.py`) in its own commit, which says why.
"""
from __future__ import annotations

import json

import pytest

from digests import RECORD, cpu_kind, detect_digests, pandaset_subset, sim_sequence


@pytest.fixture(scope="module")
def recorded() -> dict:
    """This CPU kind's digests (digests.py: the last bit depends on the CPU's SIMD and BLAS kernels)."""
    kinds = json.loads(RECORD.read_text())
    if cpu_kind() not in kinds:
        pytest.skip(f"no digests recorded for this CPU kind ({cpu_kind()}; recorded: {', '.join(sorted(kinds))}): "
                    "run `python tests/regression/digests.py --keep-others` on a commit whose outputs are known good")
    return kinds[cpu_kind()]


def _want(recorded: dict, key: str) -> dict:
    if key not in recorded:
        pytest.skip(f"no {key} digests recorded for this CPU kind: run `python tests/regression/digests.py`")
    return recorded[key]


@pytest.mark.parametrize("labels", ["gt", "none", "model"])
def test_simulated_sequence_outputs_unchanged(recorded, tmp_path, labels):
    want = _want(recorded, f"sim_intersection_{labels}")
    got = detect_digests(sim_sequence(tmp_path / "sim"), tmp_path, labels)
    assert sorted(got) == sorted(want)
    assert [k for k in want if got[k] != want[k]] == []


@pytest.mark.parametrize("labels", ["gt", "none"])
def test_pandaset_first_frames_outputs_unchanged(recorded, pandaset_root, tmp_path, labels):
    want = _want(recorded, f"pandaset_002_first20_{labels}")
    got = detect_digests(pandaset_subset(pandaset_root, tmp_path / "ps"), tmp_path, labels)
    assert sorted(got) == sorted(want)
    assert [k for k in want if got[k] != want[k]] == []
