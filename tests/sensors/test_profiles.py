"""Sensor profiles: the shipped ones, a user's YAML, one found from data, and what uses them."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from curbnet import pandar64
from curbnet.errors import CurbnetInputError
from curbnet.sensors import SHIPPED, estimate_profile, load_profile, mount_height


def test_shipped_profiles():
    assert set(SHIPPED) == {"pandar64", "hdl64"}
    p, h = load_profile("pandar64"), load_profile("HDL-64E")
    assert p.shape == (64, 1856) and h.shape == (64, 2240) and load_profile("kitti") is h
    assert p.intensity_max == 255.0 and h.intensity_max == 1.0
    assert 1.5 < h.mount_height_m < 2.0 < p.mount_height_m < 2.5
    for prof in (p, h):
        assert np.all(np.diff(prof.elevation) < 0)


def test_pandar64_module_is_the_profile():
    p = load_profile("pandar64")
    assert (pandar64.H, pandar64.W, pandar64.FRAME_PERIOD_S) == (p.beams, p.columns, p.frame_period_s)
    np.testing.assert_array_equal(pandar64.ELEVATION_DEG, p.elevation)
    assert pandar64.ELEVATION_DEG[0] == 14.882 and pandar64.ELEVATION_DEG[-1] == -24.897
    az = np.linspace(-400, 400, 1001)
    np.testing.assert_array_equal(pandar64.azimuth_to_column(az), p.azimuth_to_column(az))
    assert pandar64.column_azimuth_deg()[pandar64.W // 2] == pytest.approx(-180 / 1856)


def test_canonical_intensity_round_trips_pandaset_integers():
    p = load_profile("pandar64")
    raw = np.arange(256, dtype=np.float32)
    c = p.to_canonical(raw)
    assert c.dtype == np.float32 and c.max() == 1.0
    np.testing.assert_array_equal(p.from_canonical(c), raw)


def test_user_yaml_profile(tmp_path):
    h = load_profile("hdl64")
    d = h.to_dict()
    d.update(name="mine", columns=1024, mount_height_m=1.5)
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(d))
    mine = load_profile(tmp_path / "mine.yaml")
    assert mine.name == "mine" and mine.shape == (64, 1024) and mine.sim == h.sim
    mine.save(tmp_path / "again.yaml")
    assert load_profile(tmp_path / "again.yaml") == mine


@pytest.mark.parametrize("edit, problem", [
    ({"elevation_deg": [1.0, 2.0]}, "one elevation per beam"),
    ({"beams": 2, "elevation_deg": [1.0, 2.0]}, "strictly decreasing"),
    ({"colour": "red"}, "unknown keys"),
    ({"columns": "many"}, "bad value"),
    ({"intensity_max": 0}, "intensity_max > 0"),
])
def test_bad_profiles(tmp_path, edit, problem):
    d = load_profile("hdl64").to_dict()
    d.update(edit)
    (tmp_path / "p.yaml").write_text(yaml.safe_dump(d))
    with pytest.raises(CurbnetInputError, match=problem):
        load_profile(tmp_path / "p.yaml")
    with pytest.raises(CurbnetInputError, match="no such sensor profile"):
        load_profile("velodyne-vlp16")


def test_profile_found_from_data():
    """The HDL-64E's table, columns, mount and intensity unit come back from its own simulated points."""
    from curbnet.sim import build_scene
    from curbnet.sim.generate import _frame_rng, render_firings
    h = load_profile("hdl64")
    scene = build_scene("straight", 2, 1)
    fr = render_firings(scene, 0, _frame_rng("straight", 2, 0), h)
    pts, _, _, ring = fr.points()
    est = estimate_profile(pts[:, :3], ring, pts[:, 3])
    assert est.beams == 64 and est.intensity_max == 1.0
    np.testing.assert_allclose(est.elevation, h.elevation, atol=0.02)
    assert est.columns == 2240                               # 2165 a ring, 3 % spare, a multiple of 32
    mount = scene.mount_m + h.sim.mount_offset_m
    assert mount_height(pts[:, :3]) == pytest.approx(mount, abs=0.1)
