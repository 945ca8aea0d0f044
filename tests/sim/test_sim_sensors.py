"""The simulator speaks the HDL-64E too: its firings, KITTI-like scans with exact truth, files."""
from __future__ import annotations

import numpy as np
import pytest

from curbnet import classes as C
from curbnet.cli import main
from curbnet.io import load_sequence
from curbnet.io.points import unique_share
from curbnet.sensors import load_profile
from curbnet.sim import build_scene, render, simulate
from curbnet.sim.raycast import ray_grid

HDL64 = load_profile("hdl64")


@pytest.fixture(scope="module")
def hdl_frame():
    scene = build_scene("intersection", 1, 1)
    scan, truth = render(scene, 0, np.random.default_rng(0), "hdl64")
    return scene, scan, truth


def test_firings_follow_kitti_azimuth_steps():
    grid = ray_grid(HDL64)
    assert grid.dirs.shape == (64, 2165, 3) and not grid.on_columns
    steps = -np.diff(grid.azimuth_deg[10])                     # deg, along the sweep
    assert np.isclose(steps, 0.18, atol=0.002).mean() > 0.8    # 0.18 deg steps...
    half = np.isclose(steps, 0.09, atol=0.002).mean()          # ...a half step every ~6.6
    assert half == pytest.approx(1 / 6.57, abs=0.01)
    assert ray_grid().on_columns and ray_grid().dirs.shape == (64, 1856, 3)


def test_hdl64_scan(hdl_frame):
    scene, scan, truth = hdl_frame
    assert scan.shape == (64, 2240) and scan.sensor == "hdl64" and scan.point_cell is not None
    assert unique_share(scan) >= 0.97
    assert truth.curb.shape == scan.shape and truth.curb.sum() > 100 and not (truth.curb & ~scan.valid).any()
    assert 0.0 <= scan.intensity.min() and scan.intensity.max() <= 1.0
    road = scan.valid & (scan.labels == C.ROAD)
    assert np.median(scan.intensity[road]) == pytest.approx(0.20, abs=0.03)   # the profile's road remission
    # the sensor sits at the profile's height: the road lies ~1.63-1.83 m below it
    near = road & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) < 10)
    assert -1.95 < np.median(scan.xyz[..., 2][near]) < -1.55


def test_same_seed_same_hdl64_scans():
    a = [s for s, _ in simulate("straight", 1, 9, sensor="hdl64")]
    b = [s for s, _ in simulate("straight", 1, 9, sensor="hdl64")]
    np.testing.assert_array_equal(a[0].xyz, b[0].xyz)
    np.testing.assert_array_equal(a[0].point_cell, b[0].point_cell)


def test_cli_writes_a_semantickitti_folder(tmp_path):
    out = tmp_path / "k"
    assert main(["simulate", str(out), "--sensor", "hdl64", "--format", "kitti", "--frames", "2", "--seed", "3"]) == 0
    for f in ("velodyne/000001.bin", "labels/000001.label", "times.txt", "calib.txt", "poses.txt", "truth/000001.npz"):
        assert (out / f).is_file(), f
    sem = np.fromfile(out / "labels" / "000000.label", np.uint32)
    assert set(np.unique(sem)) <= {0, 10, 18, 20, 30, 40, 48, 50, 51, 60, 70, 72, 81}   # SemanticKITTI ids
    seq = load_sequence(out)
    scan = seq[1]
    with np.load(out / "truth" / "000001.npz") as z:
        assert z["curb"].shape == (scan.num_points,) and z["curb"].any()   # truth of every .bin point
    from curbnet.sim import read_truth
    t = read_truth(out, "000001", scan)
    assert t.curb.shape == scan.shape and t.curb.sum() > 100


def test_bench_says_the_network_runs_on_fewer_columns_than_an_hdl64_scan(tmp_path, capsys):
    """An HDL-64E scan (2240 columns) runs the shipped network at its training pitch (1856), and
    `curbnet bench` says so; a Pandar64 scan runs on its own columns."""
    out = tmp_path / "k"
    assert main(["simulate", str(out), "--sensor", "hdl64", "--format", "kitti", "--frames", "1", "--seed", "3"]) == 0
    capsys.readouterr()
    assert main(["bench", str(out), "--labels", "model", "--frames", "1", "--warmup", "0", "--threads", "1"]) == 0
    assert "on 1856 of 2240 columns)" in capsys.readouterr().out
    from curbnet.model.predict import LabelPredictor
    pred = LabelPredictor.from_checkpoint()
    assert pred.column_map(2240)[0].size == 1856 and pred.column_map(1856)[0] is None
