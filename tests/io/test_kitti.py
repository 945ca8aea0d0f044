import numpy as np
import pytest

from curbnet.classes import CAR, ROAD
from curbnet.errors import CurbnetInputError
from curbnet.io.kitti import read_kitti, recover_rings


def hdl64_points(n_rings=64, per_ring=1500, seed=0):
    """Points in HDL-64E scan order: ring after ring, each clockwise from forward."""
    rng = np.random.default_rng(seed)
    el = np.linspace(2.0, -24.8, n_rings)
    pts, sem = [], []
    for k in range(n_rings):
        az = -np.linspace(0, 359.7, per_ring) - 0.01  # starts just right of forward, turns clockwise
        keep = rng.random(per_ring) > 0.05
        az = az[keep]
        r = 10 + 20 * rng.random(az.size)
        e = np.radians(el[k])
        x = r * np.cos(e) * np.cos(np.radians(az))
        y = r * np.cos(e) * np.sin(np.radians(az))
        z = r * np.sin(e)
        pts.append(np.stack([x, y, z, rng.random(az.size)], 1))
        sem.append(np.where(z < -1, 40, 10))  # road below, car above
    return np.concatenate(pts).astype(np.float32), np.concatenate(sem).astype(np.uint32)


def test_rings_recovered(tmp_path):
    pts, sem = hdl64_points()
    rings = recover_rings(pts[:, :3])
    assert rings.max() == 63
    pts.tofile(tmp_path / "000000.bin")
    (sem | (7 << 16)).astype(np.uint32).tofile(tmp_path / "000000.label")  # instance ids in the high bits
    scan = read_kitti(tmp_path / "000000.bin", tmp_path / "000000.label")
    assert scan.shape == (64, 2048)
    assert scan.point_has_cell.all()
    # Rows run highest beam first.
    el = np.degrees(np.arctan2(scan.xyz[..., 2], np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])))
    row_el = np.array([np.median(el[r][scan.valid[r]]) for r in range(64)])
    assert np.all(np.diff(row_el) < 0)
    assert set(np.unique(scan.labels[scan.valid])) <= {ROAD, CAR}


def test_truncated_bin(tmp_path):
    np.zeros(10, np.float32).tofile(tmp_path / "a.bin")
    with pytest.raises(CurbnetInputError, match="a.bin: truncated"):
        read_kitti(tmp_path / "a.bin")


def test_label_count_mismatch(tmp_path):
    pts, _ = hdl64_points(4, 100)
    pts.tofile(tmp_path / "a.bin")
    np.zeros(5, np.uint32).tofile(tmp_path / "a.label")
    with pytest.raises(CurbnetInputError, match="5 labels for"):
        read_kitti(tmp_path / "a.bin", tmp_path / "a.label")
