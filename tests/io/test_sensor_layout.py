"""The organized layout records its sensor (sensor.yaml); folders from before read as Pandar64 0..255."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import random_scan
from curbnet.errors import CurbnetInputError
from curbnet.io import OrganizedSequence, write_organized_frame, write_poses
from curbnet.io.organized import SENSOR_FILE, read_layout


def test_folder_without_sensor_file_is_pandar64_0_255(tmp_path):
    s = random_scan(0)
    s.intensity[:] = np.round(s.intensity) * s.valid          # integer 0..255 values, as PandaSet's
    write_organized_frame(tmp_path, s)
    write_poses(tmp_path, [(s.name, 0.0, np.eye(4))])
    (tmp_path / SENSOR_FILE).unlink()                          # a folder written before sensor profiles
    back = OrganizedSequence(tmp_path)[0]
    assert back.sensor == "pandar64"
    np.testing.assert_array_equal(back.intensity, (s.intensity / np.float32(255)).astype(np.float32))
    np.testing.assert_array_equal(back.intensity * np.float32(255), s.intensity)   # what the CNN sees


def test_simulated_hdl64_organized_folder(tmp_path):
    from curbnet.sim import write_sequence
    write_sequence(tmp_path / "sim", "straight", 1, 0, sensor="hdl64")
    layout = read_layout(tmp_path / "sim")
    assert layout.profile.name == "hdl64" and layout.shape == (64, 2240) and layout.intensity_max == 1.0
    scan = OrganizedSequence(tmp_path / "sim")[0]
    assert scan.shape == (64, 2240) and scan.sensor == "hdl64"
    assert 0.0 <= scan.intensity.min() and scan.intensity.max() <= 1.0


def test_bad_sensor_file(tmp_path):
    write_organized_frame(tmp_path, random_scan(0))
    (tmp_path / SENSOR_FILE).write_text("intensity: lumens\n")
    with pytest.raises(CurbnetInputError, match=r"sensor\.yaml: expected 'intensity: reflectivity 0..1'"):
        OrganizedSequence(tmp_path)
