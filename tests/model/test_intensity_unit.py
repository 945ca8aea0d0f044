"""The CNN sees intensity in the unit its checkpoint was trained in, whatever the reader's canonical 0..1."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from helpers import random_scan
from curbnet.model.checkpoint import load_checkpoint
from curbnet.model.inputs import NormStats, compute_stats, normalize, raw_channels, scan_to_tensor
from curbnet.model.predict import DEFAULT_CHECKPOINT
from curbnet.scan import Scan


def test_old_checkpoints_were_trained_on_pandaset_0_255():
    _, stats, blob = load_checkpoint(DEFAULT_CHECKPOINT)
    assert "intensity_unit" not in blob["normalization"]       # written before the unit was recorded
    assert stats.intensity_unit == "pandaset 0..255"
    assert NormStats.from_dict(stats.to_dict()) == stats        # and the unit is saved from now on


def test_shipped_cnn_sees_the_values_it_was_trained_on():
    """A PandaSet scan read today (i / 255) gives the network the very tensor the raw 0..255 scan gave."""
    _, stats, _ = load_checkpoint(DEFAULT_CHECKPOINT)
    s = random_scan(3)
    raw_int = np.round(s.intensity) * s.valid                  # PandaSet's integer intensities
    before = Scan(s.xyz, raw_int.astype(np.float32), s.valid)  # what the reader handed over before
    now = Scan(s.xyz, (raw_int / np.float32(255)).astype(np.float32), s.valid)
    old = np.concatenate([np.moveaxis(before.xyz, -1, 0), np.linalg.norm(before.xyz, axis=-1)[None],
                          before.intensity[None], before.valid[None]]).astype(np.float32)
    np.testing.assert_array_equal(raw_channels(now, stats.intensity_unit), old)
    # the input built as before: raw 0..255 in, no conversion (a factor-1 unit with the same stats)
    t_before = scan_to_tensor(before, NormStats(stats.mean, stats.std, "reflectivity 0..1"), 5)
    assert torch.equal(scan_to_tensor(now, stats, 5), t_before)


def test_canonical_unit_checkpoints_see_reflectivity_as_is():
    s = random_scan(1)
    s.intensity[:] = s.intensity / 255.0
    raw = raw_channels(s, "reflectivity 0..1")
    stats = compute_stats([raw], "reflectivity 0..1")
    assert stats.intensity_unit == "reflectivity 0..1"
    np.testing.assert_array_equal(raw[4], s.intensity)
    np.testing.assert_allclose(scan_to_tensor(s, stats).numpy(), normalize(raw, stats), atol=1e-5)
    with pytest.raises(Exception, match="intensity unit"):
        NormStats(stats.mean, stats.std, "lumens")


def test_pandaset_reader_divides_by_255(pandaset_seq):
    scan = pandaset_seq[3]
    v = scan.intensity[scan.valid]
    assert v.max() <= 1.0 and scan.sensor == "pandar64"
    back = v * np.float32(255)
    np.testing.assert_array_equal(back, np.round(back))        # the integers PandaSet stores, exactly
