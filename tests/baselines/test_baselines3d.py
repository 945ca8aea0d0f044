"""3-D baselines (curbnet.model3d): grids round-trip, both networks learn the curb of a few
synthetic scans, and bad checkpoints are refused in one line."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from curbnet.errors import CurbnetInputError
from curbnet.model.train import AugmentConfig
from curbnet.model.train.data import sample_from_scan
from curbnet.model.inputs import compute_stats
from curbnet.model3d.checkpoint import Model3DConfig, load_checkpoint, save_checkpoint
from curbnet.model3d.points import crop, point_inputs
from curbnet.model3d.voxelize import Grid, devoxelize, flat_index, scatter_mean, voxelize
from curbnet.metrics import ScoreBoard

# coarse test grids: 32 x 32 m (cartesian) / rho 0-16 m (cylindrical) around the sensor
CART = Grid("cartesian", (-16.0, -16.0, -3.0), (0.5, 0.5, 0.25), (64, 64, 16))
CYL = Grid("cylindrical", (0.0, -np.pi, -3.0), (0.5, 2 * np.pi / 96, 0.25), (32, 96, 16))
CYL_COARSE = Grid("cylindrical", (0.0, -np.pi, -3.0), (0.5, 2 * np.pi / 96, 0.5), (32, 96, 8))   # training test


@pytest.mark.parametrize("grid", [CART, CYL])
def test_voxelize_devoxelize_round_trip(grid):
    rng = np.random.default_rng(0)
    xyz = np.concatenate([rng.uniform(-15, 15, (500, 2)), rng.uniform(-2.9, 0.9, (500, 1))], 1)
    xyz = np.concatenate([xyz, [[40.0, 0.0, 0.0], [0.0, 0.0, 5.0]]])          # two points outside the grid
    idx, inside, off = voxelize(xyz, grid)
    expect = np.hypot(xyz[:, 0], xyz[:, 1]) < 16 if grid.kind == "cylindrical" else np.all(np.abs(xyz[:, :2]) < 16, 1)
    expect &= (xyz[:, 2] >= -3) & (xyz[:, 2] < 1)
    np.testing.assert_array_equal(inside, expect)
    assert np.all(np.abs(off[inside]) <= 0.5)
    dims = grid.dims
    flat = flat_index(torch.from_numpy(idx[inside]), torch.zeros(int(inside.sum()), dtype=torch.int64), dims)
    feat = torch.from_numpy(xyz[inside]).float()
    vol = scatter_mean(feat, flat, 1, dims)                                     # (1, 4, Z, A, B)
    back = devoxelize(vol, flat)                                                # (n, 4)
    assert torch.all(back[:, -1] == 1)                                          # every point's voxel is occupied
    # voxel mean of a point's voxel = the mean of the points sharing it
    f = flat.numpy()
    for k in (0, 7, 100):
        same = f == f[k]
        np.testing.assert_allclose(back[k, :3].numpy(), xyz[inside][same].mean(0), atol=1e-5)
    assert int(vol[0, -1].sum()) == np.unique(f).size                           # occupancy counts voxels


def test_cylindrical_phi_wraps_and_crop_stays_in_window():
    idx, inside, _ = voxelize(np.array([[-10.0, -1e-9, -1.0], [-10.0, 1e-9, -1.0]]), CYL)
    assert inside.all() and {int(idx[0, 2]), int(idx[1, 2])} == {0, 95}       # behind the sensor: both ends of phi
    stats_raw = np.zeros((6, 4, 50), np.float32)
    stats_raw[:3] = np.random.default_rng(1).uniform(-12, 12, (3, 4, 50))
    stats_raw[2] = -1.0
    stats_raw[5] = 1
    stats = compute_stats([stats_raw])
    ps = point_inputs(stats_raw, stats, CYL)
    c = crop(ps, CYL, (32, 24), np.random.default_rng(2))
    assert len(c.cells) > 0 and c.idx[:, 2].max() < 24 and c.idx[:, 1].max() < 32


def _samples(n: int):
    from curbnet import sim
    return [sample_from_scan(scan, truth.curb) for scan, truth in sim.simulate("straight", n, 3)]


def _learns(kind: str, grid: Grid, crop_ab, steps: int, tmp_path):
    """Train on 3 scans of a straight street, score the 4th (within 15 m); returns ScoreBoard scores."""
    from curbnet.model3d.predict import Voxel3DPredictor
    from curbnet.model3d.training import Train3DConfig, fit3d
    samples = _samples(4)
    train, test = samples[:3], samples[3:]
    cfg = Train3DConfig(name=kind, out_dir=str(tmp_path), model=Model3DConfig(kind, (8, 16, 16), 16, grid, crop_ab),
                        augment=AugmentConfig(yaw_deg=0.0, row_drop_p=0.0, curb_crop_p=0.7))
    cfg.data.batch_size = 2
    cfg.optim.lr = 3e-3
    cfg.trainer.max_steps, cfg.trainer.val_every, cfg.trainer.max_minutes = steps, steps, 5.0
    best = fit3d(cfg, (train, test))
    pred = Voxel3DPredictor.from_checkpoint(best, kind)
    board = ScoreBoard()
    for s in test:
        ps, logits = pred.point_logits(s.raw)
        curb = np.zeros(s.curb.size, bool)
        curb[ps.cells] = torch.sigmoid(logits[:, -1]).numpy() >= 0.5
        xyz = np.moveaxis(s.raw[:3], 0, -1)
        near = (s.raw[-1] > 0) & (np.hypot(xyz[..., 0], xyz[..., 1]) < 15)
        board.add(curb.reshape(s.curb.shape), s.curb, xyz, near)
    return board.scores()


@pytest.mark.slow
def test_unet3d_learns_the_curb(tmp_path):
    sc = _learns("unet3d", CART, (32, 32), 300, tmp_path)
    # a 0.5 m voxel also holds road and sidewalk beside the curb: judged at 0.3 m tolerance
    assert sc["truth_points"] > 100
    assert sc["tol_r@0.30"] > 0.6 and sc["tol_p@0.30"] > 0.5, sc


@pytest.mark.slow
def test_cylinder3d_learns_the_curb(tmp_path):
    sc = _learns("cylinder3d", CYL_COARSE, (32, 32), 300, tmp_path)
    assert sc["truth_points"] > 100
    assert sc["tol_r@0.30"] > 0.6 and sc["tol_p@0.30"] > 0.5, sc


def test_bad_checkpoints_raise_curbnet_input_error(tmp_path):
    from curbnet.baselines.cylinder3d import Cylinder3dDetector
    from curbnet.baselines.unet3d import Unet3dDetector
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CurbnetInputError, match="not a readable checkpoint"):
        Unet3dDetector(junk)
    with pytest.raises(CurbnetInputError, match="checkpoint not found"):
        Cylinder3dDetector(tmp_path / "missing.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"format": "something-else"}, foreign)
    with pytest.raises(CurbnetInputError, match="not a curbnet 3-D checkpoint"):
        load_checkpoint(foreign)
    # a U-Net checkpoint is not a Cylinder3D one, and a mangled state dict is refused
    cfg = Model3DConfig("unet3d", (4, 8, 8), 8, CART, (32, 32))
    stats = compute_stats([np.ones((6, 2, 2), np.float32)])
    good = save_checkpoint(tmp_path / "u.pt", cfg.build(), cfg, stats)
    with pytest.raises(CurbnetInputError, match="holds a unet3d model"):
        Cylinder3dDetector(good)
    blob = torch.load(good, weights_only=True)
    blob["state_dict"].pop(next(iter(blob["state_dict"])))
    torch.save(blob, tmp_path / "bad.pt")
    with pytest.raises(CurbnetInputError, match="state dict does not match"):
        Unet3dDetector(tmp_path / "bad.pt")


@pytest.mark.parametrize("kind", ["unet3d", "cylinder3d"])
def test_detector_interface(kind, tmp_path):
    from curbnet import sim
    from curbnet.baselines.cylinder3d import Cylinder3dDetector
    from curbnet.baselines.unet3d import Unet3dDetector
    scan, _ = next(iter(sim.simulate("straight", 1, 0)))
    cfg = Model3DConfig(kind, (4, 8, 8), 8, CART if kind == "unet3d" else CYL, (32, 32))
    stats = compute_stats([sample_from_scan(scan, np.zeros(scan.shape, bool)).raw])
    path = save_checkpoint(tmp_path / f"{kind}.pt", cfg.build(), cfg, stats)
    det = (Unet3dDetector if kind == "unet3d" else Cylinder3dDetector)(path)
    det.reset()
    r = det.process(scan)
    assert r.curb.shape == scan.shape and r.curb.dtype == bool and not (r.curb & ~scan.valid).any()
    assert r.left.shape == (3,) and r.right.shape == (3,) and set(r.timings) == {"net3d", "fitting"}


def test_configs_load_and_train_py_dispatches_by_model_kind():
    from helpers import REPO as repo, load_script

    from curbnet import config
    from curbnet.model3d.training import Train3DConfig
    train_script = load_script("train.py", "train_script")
    for kind in ("unet3d", "cylinder3d"):
        cfg = config.load(Train3DConfig, repo / "configs" / f"{kind}.yaml")
        assert cfg.model.kind == kind and cfg.export == f"curbnet/weights/{kind}.pt"
        assert train_script._kind(str(repo / "configs" / f"{kind}.yaml")) == kind
    assert config.load(Train3DConfig, repo / "configs" / "cylinder3d.yaml").model.grid.periodic_b
    assert train_script._kind(str(repo / "configs" / "train_rangenet.yaml")) == ""   # RangeNet path unchanged
    with pytest.raises(CurbnetInputError, match="overlap"):
        config.from_dict(Train3DConfig, {"data": {"train_frames": "0-55"}})
