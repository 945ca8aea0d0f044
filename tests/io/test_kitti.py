"""SemanticKITTI / KITTI input: ring recovery, one cell per point, sequences (times, calib, poses),
loose folders, the output contract, and one-line errors for bad files."""
from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest

from helpers import data_root
from curbnet.classes import CAR, ROAD
from curbnet.cli import main
from curbnet.errors import CurbnetInputError
from curbnet.io import load_scan, load_sequence
from curbnet.io.kitti import (KITTI_TR, KittiSequence, lidar_poses, read_calib, read_kitti, read_poses,
                              recover_rings, write_kitti_frame, write_kitti_meta)
from curbnet.io.points import unique_share
from curbnet.sensors import load_profile

HDL64 = load_profile("hdl64")


def hdl64_points(n_rings=64, per_ring=1500, seed=0):
    """Points in HDL-64E scan order: ring after ring, each counter-clockwise from forward (as KITTI)."""
    rng = np.random.default_rng(seed)
    el = np.linspace(2.0, -24.8, n_rings)
    pts, sem = [], []
    for k in range(n_rings):
        az = np.linspace(0, 359.7, per_ring) + 0.01  # starts just left of forward, turns counter-clockwise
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
    assert scan.shape == HDL64.shape == (64, 2240) and scan.sensor == "hdl64"
    assert scan.point_has_cell.all() and unique_share(scan) == 1.0
    # Rows run highest beam first.
    el = np.degrees(np.arctan2(scan.xyz[..., 2], np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])))
    row_el = np.array([np.median(el[r][scan.valid[r]]) for r in range(64)])
    assert np.all(np.diff(row_el) < 0)
    assert set(np.unique(scan.labels[scan.valid])) <= {ROAD, CAR}
    # Remission 0..1 is canonical reflectivity as it is; every point maps back to its cell.
    np.testing.assert_array_equal(scan.to_points(scan.intensity), pts[:, 3])
    np.testing.assert_array_equal(scan.to_points(scan.xyz), pts[:, :3])


def test_half_steps_keep_their_own_cells():
    """KITTI's azimuth pattern (0.18 deg steps, a 0.09 deg half step every ~6.6 points): binning into
    0.176 deg columns (the reader before, 2048 of them) leaves 80-84 % of points alone, binning into
    the profile's 2240 columns still loses some; order within the ring keeps every one."""
    from curbnet.io.points import sweep_columns
    k = np.arange(2165)
    travel = k * (360 / 2165 + 0.09 / 6.57) - 0.09 * np.floor(k / 6.57 + 0.3)   # deg along the sweep
    az = np.mod(travel + 0.05, 360.0)                                            # one ring, from forward, CCW
    row = np.zeros(az.size, np.int64)
    ok = np.ones(az.size, bool)
    col = sweep_columns(az, row, ok, 2240)
    def alone(c):
        _, inv, n = np.unique(c, return_inverse=True, return_counts=True)
        return (n[inv] == 1).mean()

    from curbnet.sensors import azimuth_to_column
    assert alone(col) == 1.0
    assert alone(azimuth_to_column(az, 2048)) < 0.88
    binned = HDL64.azimuth_to_column(az)
    assert alone(binned) < 0.95
    assert np.abs((col - binned + 1120) % 2240 - 1120).max() <= 5       # columns stay true to azimuth


def test_unique_cells_on_the_shared_frame():
    root = data_root() / "semantickitti"
    if not (root / "000000.bin").is_file():
        pytest.skip(f"SemanticKITTI frame not found at {root}")
    seq = load_sequence(root)
    assert isinstance(seq, KittiSequence) and seq.loose
    scan = seq[0]
    n = (root / "000000.bin").stat().st_size // 16
    assert scan.num_points == n and scan.labels is not None
    assert unique_share(scan) >= 0.97 and seq.last_unique_share == pytest.approx(unique_share(scan))


@pytest.fixture(scope="module")
def sim_kitti(tmp_path_factory):
    """A synthesized SemanticKITTI sequence folder (HDL-64E, times, calib, poses) and its scenes' poses."""
    from curbnet.sim import build_scene, write_kitti_sequence
    from curbnet.sim.generate import ego_pose
    out = tmp_path_factory.mktemp("kitti") / "seq"
    write_kitti_sequence(out, "straight", 6, 5)
    scene = build_scene("straight", 5, 6)
    poses = [ego_pose(scene, i, HDL64.sim.mount_offset_m) for i in range(6)]   # the sensor's, as rendered
    return out, poses


def test_simulated_sequence_reads_right(sim_kitti):
    out, poses = sim_kitti
    seq = load_sequence(out)
    assert isinstance(seq, KittiSequence) and not seq.loose and len(seq) == 6
    np.testing.assert_allclose(seq.times, np.arange(6) * 0.1, atol=1e-9)
    for i, scan in enumerate(seq):
        assert scan.timestamp == pytest.approx(0.1 * i)
        want = np.linalg.inv(poses[0]) @ poses[i]           # lidar poses, relative to the first scan
        np.testing.assert_allclose(scan.pose, want, atol=1e-6)
        assert unique_share(scan) >= 0.97
        assert scan.num_points == (out / "velodyne" / f"{scan.name}.bin").stat().st_size // 16


def test_simulated_sequence_tracks_without_resets(sim_kitti, caplog):
    from curbnet.detector import CurbDetector
    out, _ = sim_kitti
    det = CurbDetector()
    states = []
    with caplog.at_level(logging.INFO, logger="curbnet"):
        for scan in load_sequence(out):
            r = det.process(scan)
            states.append(r.tracking)
            assert np.isfinite(r.left_tracked).all() and np.isfinite(r.right_tracked).all()
    assert states == ["tracking"] * 6
    assert not [m for m in caplog.messages if "reset" in m]


def test_loose_folder_says_once_and_keeps_the_output_contract(sim_kitti, tmp_path, caplog):
    out, _ = sim_kitti
    loose = tmp_path / "loose"
    loose.mkdir()
    for name in ("000000", "000001", "000002"):
        shutil.copy(out / "velodyne" / f"{name}.bin", loose / f"{name}.bin")
        shutil.copy(out / "labels" / f"{name}.label", loose / f"{name}.label")
    with caplog.at_level(logging.WARNING, logger="curbnet"):
        seq = load_sequence(loose)
        scans = list(seq)
    said = [m for m in caplog.messages if "no times.txt" in m]
    assert len(said) == 1 and "10 Hz" in said[0]
    assert [s.timestamp for s in scans] == pytest.approx([0.0, 0.1, 0.2])
    assert all(s.labels is not None for s in scans)
    res = tmp_path / "res"
    assert main(["detect", str(loose), "--out", str(res), "--labels", "gt", "--no-map"]) == 0
    for name in ("000000", "000001", "000002"):
        with np.load(res / f"{name}.npz") as z:
            assert z["curb"].shape == ((loose / f"{name}.bin").stat().st_size // 16,)
            assert z["curb"].any()


def test_show_and_convert_read_kitti(sim_kitti, tmp_path):
    out, _ = sim_kitti
    assert main(["show", str(out / "velodyne" / "000001.bin"), "--out", str(tmp_path / "show")]) == 0
    assert (tmp_path / "show" / "000001_bev.png").is_file()
    assert main(["convert", str(out), str(tmp_path / "org"), "--verify"]) == 0
    back = load_sequence(tmp_path / "org")
    scan = back[2]
    assert scan.shape == (64, 2240) and scan.sensor == "hdl64" and scan.timestamp == pytest.approx(0.2)


# ---- bad input: one line, naming the file and the problem


def _seq(tmp_path, frames=2):
    pts, sem = hdl64_points(8, 300)
    for i in range(frames):
        write_kitti_frame(tmp_path, f"{i:06d}", pts, np.where(sem == 40, ROAD, CAR).astype(np.uint8))
    write_kitti_meta(tmp_path, [0.1 * i for i in range(frames)], np.tile(np.eye(4), (frames, 1, 1)))
    return tmp_path


def test_bin_not_a_multiple_of_16(tmp_path):
    np.zeros(10, np.float32).tofile(tmp_path / "a.bin")
    with pytest.raises(CurbnetInputError, match=r"a\.bin: truncated: 40 bytes is not a multiple of 16"):
        read_kitti(tmp_path / "a.bin")
    _seq(tmp_path / "s")
    with open(tmp_path / "s" / "velodyne" / "000001.bin", "ab") as f:
        f.write(b"\0" * 6)
    with pytest.raises(CurbnetInputError, match=r"000001\.bin: truncated"):
        load_sequence(tmp_path / "s")[1]


def test_label_count_mismatch(tmp_path):
    pts, _ = hdl64_points(4, 100)
    pts.tofile(tmp_path / "a.bin")
    np.zeros(5, np.uint32).tofile(tmp_path / "a.label")
    with pytest.raises(CurbnetInputError, match="a.label: 5 labels for"):
        read_kitti(tmp_path / "a.bin", tmp_path / "a.label")


def test_times_shorter_than_the_scans(tmp_path):
    _seq(tmp_path, 3)
    (tmp_path / "times.txt").write_text("0.0\n0.1\n")
    with pytest.raises(CurbnetInputError, match=r"times\.txt: 2 times for scans up to number 2"):
        load_sequence(tmp_path)
    (tmp_path / "times.txt").write_text("0.0\nabc\n0.2\n")
    with pytest.raises(CurbnetInputError, match=r"times\.txt: line 2: not numbers"):
        load_sequence(tmp_path)


@pytest.mark.parametrize("text, problem", [
    ("P0: 1 0 0 0 0 1 0 0 0 0 1 0\n", "no 'Tr:' line"),
    ("Tr: 1 0 0 0 0 1 0 0 0 0 1\n", "line 1: 11 numbers, expected 12"),
    ("Tr: 1 0 0 0 0 1 0 0 0 0 x 0\n", "line 1: not numbers"),
    ("Tr 1 0 0 0 0 1 0 0 0 0 1 0\n", "line 1: expected 'KEY: numbers'"),
    ("Tr: 2 0 0 0 0 1 0 0 0 0 1 0\n", "rotation is not a rotation"),
])
def test_malformed_calib(tmp_path, text, problem):
    _seq(tmp_path)
    (tmp_path / "calib.txt").write_text(text)
    with pytest.raises(CurbnetInputError, match=problem):
        load_sequence(tmp_path)


def test_poses_need_calib_and_enough_lines(tmp_path):
    _seq(tmp_path, 3)
    lines = (tmp_path / "poses.txt").read_text().splitlines()
    (tmp_path / "poses.txt").write_text("\n".join(lines[:2]) + "\n")
    with pytest.raises(CurbnetInputError, match=r"poses\.txt: 2 poses for scans up to number 2"):
        load_sequence(tmp_path)
    (tmp_path / "calib.txt").unlink()
    with pytest.raises(CurbnetInputError, match=r"poses\.txt: camera poses need calib\.txt"):
        load_sequence(tmp_path)


def test_cli_bad_kitti_input_is_one_line(tmp_path, capsys):
    _seq(tmp_path / "s")
    (tmp_path / "s" / "calib.txt").write_text("Tr: 1 2 3\n")
    code = main(["detect", str(tmp_path / "s"), "--out", str(tmp_path / "out"), "--labels", "gt"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "calib.txt: line 1: 3 numbers, expected 12" in err[0]
    assert not (tmp_path / "out").exists()


def test_camera_poses_become_lidar_poses(tmp_path):
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation
    lidar = np.tile(np.eye(4), (4, 1, 1))
    for i in range(1, 4):
        lidar[i, :3, :3] = Rotation.from_rotvec(rng.normal(0, 0.1, 3)).as_matrix()
        lidar[i, :3, 3] = rng.normal(0, 3, 3)
    write_kitti_meta(tmp_path, range(4), lidar)
    tr = read_calib(tmp_path / "calib.txt")
    np.testing.assert_allclose(tr, KITTI_TR, atol=1e-11)
    got = lidar_poses(read_poses(tmp_path / "poses.txt"), tr)
    np.testing.assert_allclose(got, lidar, atol=1e-9)
    assert load_scan  # the frame-file reader is exercised in test_show_and_convert_read_kitti
