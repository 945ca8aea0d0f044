"""Networks see intensity in the unit they were trained in, whatever the reader's canonical 0..1: the
points layout (3-D baselines) by its recorded unit, RangeNet as a unit-free ratio within the scan."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from helpers import random_scan
from curbnet.model.checkpoint import load_checkpoint
from curbnet.model.inputs import INTENSITY_RATIO, NormStats, compute_stats, raw_channels, scan_to_tensor
from curbnet.model.predict import DEFAULT_CHECKPOINT
from curbnet.scan import Scan


UNET3D = DEFAULT_CHECKPOINT.parent / "unet3d.pt"      # a points-layout checkpoint (curbnet.model3d)


def _points_stats():
    from curbnet.model3d.checkpoint import load_checkpoint as load3d
    _, _, stats, blob = load3d(UNET3D)
    return stats, blob


def test_old_checkpoints_were_trained_on_pandaset_0_255():
    stats, blob = _points_stats()
    assert "intensity_unit" not in blob["normalization"]       # written before the unit was recorded
    assert stats.intensity_unit == "pandaset 0..255"
    assert NormStats.from_dict(stats.to_dict()) == stats        # and the unit is saved from now on


def test_points_layout_sees_the_values_it_was_trained_on():
    """A PandaSet scan read today (i / 255) gives a points-layout network the very values the raw 0..255 scan gave."""
    stats, _ = _points_stats()
    s = random_scan(3)
    raw_int = np.round(s.intensity) * s.valid                  # PandaSet's integer intensities
    before = Scan(s.xyz, raw_int.astype(np.float32), s.valid)  # what the reader handed over before
    now = Scan(s.xyz, (raw_int / np.float32(255)).astype(np.float32), s.valid)
    old = np.concatenate([np.moveaxis(before.xyz, -1, 0), np.linalg.norm(before.xyz, axis=-1)[None],
                          before.intensity[None], before.valid[None]]).astype(np.float32)
    np.testing.assert_array_equal(raw_channels(now, stats.intensity_unit), old)


def test_rangenet_intensity_has_no_unit():
    """The shipped RangeNet reads intensity as a ratio within the scan: any unit gives the same input."""
    _, stats, blob = load_checkpoint(DEFAULT_CHECKPOINT)
    assert stats.intensity_unit == INTENSITY_RATIO == blob["normalization"]["intensity_unit"]
    s = random_scan(3)
    s.intensity[:] = s.intensity / 255.0                       # canonical reflectivity
    kitti_like = Scan(s.xyz, (s.intensity * np.float32(8.0)).astype(np.float32), s.valid)
    a, b = scan_to_tensor(s, stats, 5), scan_to_tensor(kitti_like, stats, 5)
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    with pytest.raises(Exception, match="RangeNet's intensity"):
        NormStats(stats.mean, stats.std, "pandaset 0..255", stats.channels)


def test_canonical_unit_checkpoints_see_reflectivity_as_is():
    s = random_scan(1)
    s.intensity[:] = s.intensity / 255.0
    raw = raw_channels(s, "reflectivity 0..1")
    stats = compute_stats([raw], "reflectivity 0..1")
    assert stats.intensity_unit == "reflectivity 0..1"
    np.testing.assert_array_equal(raw[4], s.intensity)
    assert NormStats(stats.mean, stats.std).intensity_unit == "pandaset 0..255"   # the points layout's default
    with pytest.raises(Exception, match="intensity unit"):
        NormStats(stats.mean, stats.std, "lumens")


def test_pandaset_reader_divides_by_255(pandaset_seq):
    scan = pandaset_seq[3]
    v = scan.intensity[scan.valid]
    assert v.max() <= 1.0 and scan.sensor == "pandar64"
    back = v * np.float32(255)
    np.testing.assert_array_equal(back, np.round(back))        # the integers PandaSet stores, exactly
