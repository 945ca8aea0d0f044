"""Plain point clouds (.pcd / .ply through open3d): with a ring field, without one against a profile."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from curbnet.errors import CurbnetInputError
from curbnet.io import load_scan, load_sequence, sequence_kind
from curbnet.io.plain import PlainSequence
from curbnet.io.points import unique_share

pytest.importorskip("open3d")


@pytest.fixture(scope="module")
def hdl_points():
    """One simulated HDL-64E frame: (N, 4) x y z intensity, (N,) labels, (N,) ring, shuffled (no order)."""
    from curbnet.sim import build_scene
    from curbnet.sim.generate import _frame_rng, render_firings
    scene = build_scene("curve", 4, 1)
    pts, lab, _, ring = render_firings(scene, 0, _frame_rng("curve", 4, 0), "hdl64").points()
    perm = np.random.default_rng(0).permutation(len(pts))
    return pts[perm], lab[perm], ring[perm]


def write_pcd(path, pts, ring=None, lab=None):
    from pypcd4 import PointCloud
    cols, names, types = [pts], ["x", "y", "z", "intensity"], [np.float32] * 4
    if ring is not None:
        cols.append(ring[:, None]); names.append("ring"); types.append(np.uint16)
    if lab is not None:
        cols.append(lab[:, None]); names.append("label"); types.append(np.uint8)
    PointCloud.from_points(np.column_stack(cols), tuple(names), tuple(types)).save(path)


def write_ply(path, pts):
    import open3d as o3d
    pc = o3d.t.geometry.PointCloud(o3d.core.Tensor(pts[:, :3].astype(np.float32)))
    pc.point["intensity"] = o3d.core.Tensor(pts[:, 3:4].astype(np.float32))
    o3d.t.io.write_point_cloud(str(path), pc)


def test_pcd_with_rings(hdl_points, tmp_path, caplog):
    pts, lab, ring = hdl_points
    for i in range(2):
        write_pcd(tmp_path / f"{i:03d}.pcd", pts, ring, lab)
    assert sequence_kind(tmp_path) == "plain"
    with caplog.at_level(logging.WARNING, logger="curbnet"):
        seq = load_sequence(tmp_path)
    assert isinstance(seq, PlainSequence) and seq.profile.beams == 64 and seq.profile.columns == 2240
    assert sum("found from" in m for m in caplog.messages) == 1 and sum("0.1 s apart" in m for m in caplog.messages) == 1
    scan = seq[1]
    assert scan.shape == (64, 2240) and scan.timestamp == pytest.approx(0.1)
    assert unique_share(scan) >= 0.97
    _, inv, n = np.unique(scan.point_cell, return_inverse=True, return_counts=True)
    alone = n[inv] == 1                                                     # points alone in their cell
    np.testing.assert_array_equal(scan.to_points(scan.xyz)[alone], pts[alone, :3])
    np.testing.assert_array_equal(scan.to_points(scan.labels)[alone], lab[alone])
    # rows come from the rings, highest first
    el = np.degrees(np.arctan2(scan.xyz[..., 2], np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])))
    med = np.array([np.median(el[r][scan.valid[r]]) for r in range(64)])
    assert np.all(np.diff(med) < 0)


def test_ply_without_rings_needs_a_profile(hdl_points, tmp_path):
    pts, _, _ = hdl_points
    write_ply(tmp_path / "a.ply", pts)
    with pytest.raises(CurbnetInputError, match="a.ply: no ring field and no sensor profile"):
        load_scan(tmp_path / "a.ply")
    scan = load_scan(tmp_path / "a.ply", sensor="hdl64")    # rows by elevation against the profile
    assert scan.sensor == "hdl64" and unique_share(scan) >= 0.97
    _, inv, n = np.unique(scan.point_cell, return_inverse=True, return_counts=True)
    np.testing.assert_array_equal(scan.to_points(scan.intensity)[n[inv] == 1], pts[n[inv] == 1, 3])
    load_profile_file = tmp_path / "sensor.yaml"
    from curbnet.sensors import load_profile
    load_profile("hdl64").save(load_profile_file)            # or a profile beside the clouds
    assert load_sequence(tmp_path)[0].sensor == "hdl64"


def test_bad_clouds(tmp_path):
    (tmp_path / "empty.ply").write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                         "property float y\nproperty float z\nend_header\n")
    with pytest.raises(CurbnetInputError, match="empty.ply: empty scan"):
        load_scan(tmp_path / "empty.ply", sensor="hdl64")
    pts = np.random.default_rng(0).normal(0, 10, (500, 4)).astype(np.float32)
    write_pcd(tmp_path / "big.pcd", pts, ring=np.arange(500) % 70)
    with pytest.raises(CurbnetInputError, match="70 rings, the profile 'hdl64' has 64 beams"):
        load_scan(tmp_path / "big.pcd", sensor="hdl64")
