"""RangeNet: shapes, size, normalization, checkpoints, augmentation geometry, a fast training run."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from curbnet import pandar64
from curbnet.classes import NUM_CLASSES
from curbnet.errors import CurbnetInputError
from curbnet.model import LabelPredictor, ModelConfig, NormStats, RangeNet
from curbnet.model.checkpoint import load_checkpoint, save_checkpoint
from curbnet.config import parse_frames
from curbnet.model.train import AugmentConfig
from curbnet.model.train.data import Sample, augment, sample_from_scan
from curbnet.model.evaluate_cnn import CnnMetrics, average_precision
from curbnet.model.inputs import CHANNELS, compute_stats, decode, denormalize, input_channels, normalize, raw_channels
from curbnet.model.net import count_params, fuse_bn
from curbnet.scan import Scan


def tiny_scan(seed: int, h: int = 16, w: int = 64) -> tuple[Scan, np.ndarray]:
    """A labelled synthetic scan (flat road, a 15 cm sidewalk beyond y = 4 m) and its curb mask."""
    rng = np.random.default_rng(seed)
    az = np.deg2rad(pandar64.column_azimuth_deg(w))[None, :]            # (1, W) rad
    el = np.deg2rad(np.linspace(2, -20, h))[:, None]                   # (H, 1) rad, highest first
    rng_m = np.where(el < 0, 1.8 / np.maximum(np.sin(-el), 0.05), 40.0) * np.ones_like(az)
    rng_m = rng_m * (1 + 0.01 * rng.standard_normal((h, w)))           # (H, W) m
    xyz = np.stack([rng_m * np.cos(el) * np.cos(az), rng_m * np.cos(el) * np.sin(az),
                    rng_m * np.sin(el)], -1).astype(np.float32)        # (H, W, 3) m, sensor frame
    ground = np.broadcast_to(el < 0, (h, w))
    labels = np.where(ground, np.where(xyz[..., 1] > 4.0, 6, 4), 13).astype(np.uint8)
    xyz[..., 2] += np.where(labels == 6, 0.15, 0).astype(np.float32)
    curb = ground & (np.abs(xyz[..., 1] - 4.0) < 0.6)
    valid = rng.random((h, w)) > 0.05
    xyz = np.where(valid[..., None], xyz, 0).astype(np.float32)
    inten = np.where(valid, rng.uniform(0, 100, (h, w)), 0).astype(np.float32)
    return Scan(xyz, inten, valid, np.where(valid, labels, 0).astype(np.uint8), name=f"t{seed}"), curb & valid


def tiny_samples(n: int) -> list[Sample]:
    return [sample_from_scan(*tiny_scan(i), kind="rangenet") for i in range(n)]


def test_shapes_and_size():
    net = ModelConfig().build()
    assert count_params(net) <= 300_000
    out = net(torch.zeros(2, 6, 64, 1856))
    assert out.shape == (2, NUM_CLASSES + 1, 64, 1856)


def test_subpixel_unfold_places_columns():
    """Output column 2c + j comes from head channel j * K + k at column c."""
    net = RangeNet(widths=(8, 8), blocks=(0, 0)).eval()
    head = {}
    net.head.register_forward_hook(lambda m, i, o: head.setdefault("y", o))
    out = net(torch.randn(1, 6, 4, 16))
    y, k = head["y"], net.num_out
    assert torch.equal(out[0, 3, :, 2 * 5 + 1], y[0, k + 3, :, 5])
    assert torch.equal(out[0, 3, :, 2 * 5], y[0, 3, :, 5])


def test_fuse_bn_matches_eval():
    torch.manual_seed(0)
    net = RangeNet(widths=(8, 12), blocks=(0, 1))
    net.train()
    for _ in range(3):  # give the batch norms non-trivial running statistics
        net(torch.randn(2, 6, 8, 32))
    net.eval()
    x = torch.randn(1, 6, 8, 32)
    ref = net(x)
    fused = fuse_bn(net)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    torch.testing.assert_close(fused(x), ref, atol=1e-4, rtol=1e-4)


def test_normalization_round_trip():
    scan, _ = tiny_scan(0)
    raw = raw_channels(scan)
    stats = compute_stats([raw])
    norm = normalize(raw, stats)
    valid = scan.valid
    assert np.abs(norm[:5, valid].mean(1)).max() < 1e-3
    assert np.all(norm[:5, ~valid] == 0)
    np.testing.assert_allclose(denormalize(norm, stats), raw, atol=1e-3)
    np.testing.assert_allclose(raw[3], np.linalg.norm(scan.xyz, axis=-1), rtol=1e-6)


def test_decode_zero_where_invalid():
    logits = torch.zeros(NUM_CLASSES + 1, 2, 3)
    logits[5] = 3.0
    logits[-1] = 10.0
    valid = np.array([[True, False, True], [True, True, False]])
    labels, curb = decode(logits, valid)
    assert labels.dtype == np.uint8 and curb.dtype == np.float32
    assert np.all(labels[valid] == 6) and np.all(labels[~valid] == 0)
    assert np.all(curb[valid] > 0.99) and np.all(curb[~valid] == 0)


def test_mirror_maps_columns_by_azimuth():
    scan, curb = tiny_scan(1)
    s = sample_from_scan(scan, curb)
    cfg = AugmentConfig(mirror_p=1.0, yaw_deg=0, row_drop_p=0, intensity_scale=0, intensity_noise=0)
    m = augment(s, np.random.default_rng(0), cfg)
    w = s.raw.shape[-1]
    az = pandar64.column_azimuth_deg(w)
    np.testing.assert_allclose(az[::-1], -az)  # column W-1-c looks at -azimuth of c
    np.testing.assert_allclose(m.raw[1], -s.raw[1][:, ::-1])
    v = m.raw[-1] > 0
    # every mirrored point still lies in the column of its azimuth
    pt_az = np.rad2deg(np.arctan2(m.raw[1], m.raw[0]))[v]
    cols = np.broadcast_to(np.arange(w), v.shape)[v]
    assert np.all(pandar64.azimuth_to_column(pt_az, w) == cols)


def test_yaw_roll_keeps_points_in_their_columns():
    scan, curb = tiny_scan(2)
    s = sample_from_scan(scan, curb)
    cfg = AugmentConfig(mirror_p=0, yaw_deg=30, row_drop_p=0, intensity_scale=0, intensity_noise=0)
    w = s.raw.shape[-1]
    for seed in range(5):
        a = augment(s, np.random.default_rng(seed), cfg)
        v = a.raw[-1] > 0
        pt_az = np.rad2deg(np.arctan2(a.raw[1], a.raw[0]))[v]
        cols = np.broadcast_to(np.arange(w), v.shape)[v]
        assert np.all(pandar64.azimuth_to_column(pt_az, w) == cols)
        np.testing.assert_allclose(np.sort(a.raw[3], 1), np.sort(s.raw[3], 1), rtol=1e-5)  # ranges only move
        assert a.curb.sum() == s.curb.sum()


def test_row_dropout_and_crop():
    scan, curb = tiny_scan(3)
    s = sample_from_scan(scan, curb)
    cfg = AugmentConfig(mirror_p=0, yaw_deg=0, row_drop_p=0.5, crop_width=32)
    a = augment(s, np.random.default_rng(1), cfg)
    assert a.raw.shape == (6, 16, 32) and a.labels.shape == (16, 32)
    dropped = ~(a.raw[-1] > 0).any(1)
    assert dropped.any() and np.all(a.labels[dropped] == 0) and not a.curb[dropped].any()


def test_parse_frames():
    assert parse_frames("0-3,7, 9-9") == [0, 1, 2, 3, 7, 9]
    with pytest.raises(CurbnetInputError):
        parse_frames("a-3")


def _saved(tmp_path, cfg=ModelConfig(widths=(8, 12), blocks=(0, 1))):
    stats = compute_stats([s.raw for s in tiny_samples(2)], channels=CHANNELS)
    path = save_checkpoint(tmp_path / "m.pt", cfg.build(), cfg, stats, {"x": 1}, {"miou": 0.5})
    return path, stats


def test_checkpoint_round_trip_and_predict(tmp_path):
    path, stats = _saved(tmp_path)
    model, stats2, blob = load_checkpoint(path)
    assert stats2 == stats and blob["train_config"] == {"x": 1}
    torch.load(path, weights_only=True)  # plain data only
    pred = LabelPredictor.from_checkpoint(path)
    scan, _ = tiny_scan(5, w=72)  # not a multiple of 4: padded circularly
    labels, curb = pred.predict(scan)
    assert labels.shape == scan.shape and labels.dtype == np.uint8 and curb.dtype == np.float32
    assert np.all(labels[~scan.valid] == 0) and np.all(labels[scan.valid] >= 1) and labels.max() <= 13
    assert np.all((curb >= 0) & (curb <= 1))


def test_checkpoint_missing_file(tmp_path):
    with pytest.raises(CurbnetInputError, match="checkpoint not found"):
        LabelPredictor.from_checkpoint(tmp_path / "nope.pt")


def test_checkpoint_wrong_tensor_shape(tmp_path):
    path, _ = _saved(tmp_path)
    blob = torch.load(path, weights_only=True)
    blob["state_dict"]["head.weight"] = torch.zeros(3, 8, 1, 1)
    torch.save(blob, path)
    with pytest.raises(CurbnetInputError, match="head.weight has shape"):
        load_checkpoint(path)


def test_checkpoint_other_class_table(tmp_path):
    path, _ = _saved(tmp_path)
    blob = torch.load(path, weights_only=True)
    blob["classes"][3][1] = "Asphalt"
    torch.save(blob, path)
    with pytest.raises(CurbnetInputError, match="class table"):
        load_checkpoint(path)


def test_checkpoint_not_curbnet(tmp_path):
    p = tmp_path / "junk.pt"
    p.write_bytes(b"not a checkpoint")
    with pytest.raises(CurbnetInputError, match="not a readable checkpoint"):
        load_checkpoint(p)


def test_average_precision_and_metrics():
    truth = np.array([1, 0, 1, 0, 0], bool)
    assert average_precision(np.array([0.9, 0.8, 0.7, 0.2, 0.1]), truth) == pytest.approx((1 + 2 / 3) / 2)
    assert average_precision(np.array([0.9, 0.1, 0.8, 0.2, 0.3]), truth) == pytest.approx(1.0)
    m = CnnMetrics()
    lab = np.array([[4, 4, 6, 13]], np.uint8)
    m.add(lab, np.array([[4, 6, 6, 13]], np.uint8), np.array([[0, 1, 0, 0]], bool),
          np.array([[0.1, 0.9, 0.2, 0.0]], np.float32), np.ones((1, 4), bool))
    r = m.result()
    assert r["iou"]["Road"] == pytest.approx(0.5) and r["iou"]["Buildings"] == 1.0 and r["iou"]["Car"] is None
    assert r["miou"] == pytest.approx((0.5 + 0.5 + 1.0) / 3) and r["curb_f1"] == 1.0


def _tiny_cfg(tmp_path, **trainer):
    from curbnet.model.train import TrainConfig
    from curbnet import config
    return config.from_dict(TrainConfig, {
        "out_dir": str(tmp_path), "name": "t", "model": {"widths": [8, 12], "blocks": [0, 1]},
        "data": {"samples_per_epoch": 4, "batch_size": 2},
        "augment": {"crop_width": 32}, "optim": {"lr": 1e-2, "warmup_epochs": 0},
        "trainer": {"threads": 1, "log_every_n_steps": 1, **trainer}})


def test_fast_dev_run(tmp_path):
    from curbnet.model.train import train
    path = train(_tiny_cfg(tmp_path, fast_dev_run=1), (tiny_samples(2), tiny_samples(1)))
    pred = LabelPredictor.from_checkpoint(path)
    labels, _ = pred.predict(tiny_scan(9)[0])
    assert labels.shape == (16, 64)


def test_train_epochs_best_and_last(tmp_path):
    from curbnet.model.train import train
    path = train(_tiny_cfg(tmp_path, max_epochs=2), (tiny_samples(2), tiny_samples(1)))
    run = tmp_path / "t"
    assert path == run / "best.pt" and (run / "last.pt").is_file()
    assert (run / "checkpoints" / "last.ckpt").is_file()
    assert list((run / "logs").rglob("metrics.csv"))
    _, _, blob = load_checkpoint(path)
    assert "val/miou" in blob["metrics"] and blob["train_config"]["seed"] == 0


def test_overfit_one_scan():
    """The loss must fall on one scan: the model and loss can learn."""
    from curbnet.model.train.lightning import RangeNetModule, to_batch
    torch.manual_seed(0)
    s = tiny_samples(1)[0]
    stats = compute_stats([s.raw], channels=CHANNELS)
    x, y, c = (t[None] for t in to_batch(s, stats))  # noqa: F841
    loss_cfg = {"curb_loss": "bce", "curb_pos_weight": 3.0, "curb_weight": 1.0, "focal_gamma": 2.0, "focal_alpha": 0.75}
    m = RangeNetModule({"widths": [8, 12], "blocks": [0, 1]}, [1.0] * NUM_CLASSES, loss_cfg,
                       {"lr": 1e-2, "weight_decay": 0.0, "warmup_epochs": 0}, 1)
    opt = torch.optim.Adam(m.parameters(), lr=1e-2)
    first = None
    for _ in range(60):
        ce, cl = m.losses(m.net(x), y, c)
        loss = ce + cl
        first = float(loss) if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss) < 0.3 * first


def test_config_refuses_test_frames_in_training():
    from curbnet import config
    from curbnet.model.train import TrainConfig
    with pytest.raises(CurbnetInputError, match="overlap"):
        config.from_dict(TrainConfig, {"data": {"train_frames": "0-55"}})


def test_resume_continues_from_last(tmp_path):
    from curbnet.model.train import train
    data = (tiny_samples(2), tiny_samples(1))
    train(_tiny_cfg(tmp_path, max_epochs=1), data)
    cfg = _tiny_cfg(tmp_path, max_epochs=2)
    cfg.resume = "last"
    train(cfg, data)
    ckpt = torch.load(tmp_path / "t" / "checkpoints" / "last.ckpt", weights_only=False)
    assert ckpt["epoch"] == 1 and ckpt["global_step"] == 4  # 2 epochs x 2 batches, the first one not redone
    cfg.resume = str(tmp_path / "missing.ckpt")
    with pytest.raises(CurbnetInputError, match="resume checkpoint not found"):
        train(cfg, data)


def test_curb_centred_crop_and_z_shift():
    scan, curb = tiny_scan(4)
    s = sample_from_scan(scan, curb)                  # the points layout (3-D baselines): z shifts
    cfg = AugmentConfig(mirror_p=0, yaw_deg=0, row_drop_p=0, intensity_scale=0, intensity_noise=0,
                        crop_width=16, curb_crop_p=1.0, z_shift_m=0.3)
    for seed in range(10):
        a = augment(s, np.random.default_rng(seed), cfg)
        assert a.curb.any()  # every crop holds a curb
        v = a.raw[-1] > 0
        np.testing.assert_allclose(a.raw[3][v], np.linalg.norm(a.raw[:3], axis=0)[v], rtol=1e-5)


def test_scan_to_tensor_matches_normalize():
    from curbnet.model.inputs import scan_to_tensor
    scan, _ = tiny_scan(6)
    stats = compute_stats([input_channels(scan)], channels=CHANNELS)
    t = scan_to_tensor(scan, stats)
    assert t.shape == (6, 16, 64)
    np.testing.assert_allclose(t.numpy(), normalize(input_channels(scan), stats), atol=1e-5)
    with pytest.raises(CurbnetInputError, match="channels"):
        scan_to_tensor(scan, compute_stats([raw_channels(scan)]))          # the points layout's statistics


def test_input_channels_mean_the_same_on_any_mounting_and_unit():
    """Raising the sensor, or scaling intensities to another unit, leaves height, ground and intensity alone."""
    scan, _ = tiny_scan(11)
    raised = Scan(scan.xyz - np.where(scan.valid[..., None], np.float32([0, 0, 0.4]), 0).astype(np.float32),
                  scan.intensity / 255.0, scan.valid)
    a, b = input_channels(scan), input_channels(raised)
    c = CHANNELS.index
    v = scan.valid
    for name in ("height", "ground", "intensity", "valid"):
        np.testing.assert_allclose(a[c(name)][v], b[c(name)][v], atol=2e-3, err_msg=name)
    near = np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) < 30           # (tiny_scan's far rows float above it)
    road = v & (scan.labels == 4) & near
    assert np.abs(a[c("height")][road]).max() < 0.1                    # the road is at height 0 (1 % range noise)
    edge = v & (scan.labels == 6) & (scan.xyz[..., 1] < 4.6) & near
    assert np.percentile(a[c("height")][edge], 90) > 0.1               # the curb's edge stands above it
    assert np.all(a[:, ~v] == 0)


def _random_bn_net(widths=(8, 12, 16), blocks=(0, 1, 1)) -> RangeNet:
    """A small RangeNet whose batch norms hold non-trivial statistics, in eval mode."""
    torch.manual_seed(0)
    net = RangeNet(widths=widths, blocks=blocks)
    net.train()
    for _ in range(3):
        net(torch.randn(2, 6, 8, 64))
    return net.eval()


@pytest.mark.parametrize("fused", [True, False])
def test_inference_net_matches_rangenet(fused):
    """Same function as RangeNet.forward: NHWC logits, every decoder level, residual blocks."""
    from curbnet.model.infer import InferenceNet
    net = _random_bn_net()
    x = torch.randn(1, 6, 5, 64)
    with torch.no_grad():
        ref = net(x)[0].permute(1, 2, 0)                                # (H, W, K+1)
    fast = InferenceNet(net, fused=fused)
    assert fast.fused == fused
    out = fast(x)
    assert out.shape == (5, 64, NUM_CLASSES + 1) and out.dtype == torch.float32
    torch.testing.assert_close(out, ref, atol=1e-4, rtol=1e-4)
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in net.modules())  # the original is left alone


def test_inference_net_bf16_close_to_fp32():
    from curbnet.model.infer import InferenceNet
    net = _random_bn_net()
    x = torch.randn(1, 6, 5, 64)
    ref = InferenceNet(net)(x)
    out = InferenceNet(net, torch.bfloat16)(x)
    assert out.dtype == torch.float32
    assert (out - ref).abs().max() < 0.05 * ref.abs().max() + 0.05


def test_first_row_below_skips_rows_above_the_horizon():
    from curbnet.model.inputs import first_row_below
    scan, _ = tiny_scan(0)                       # elevations 2, 0.53, -0.93, ... deg
    assert first_row_below(scan, 0.1) == 2
    assert first_row_below(scan, 1.0) == 1
    assert first_row_below(scan, 5.0) == 0
    # rows without any return at the top are skipped too; a scan without returns skips all
    empty_top = Scan(scan.xyz, scan.intensity, scan.valid & (np.arange(16) >= 4)[:, None])
    assert first_row_below(empty_top, 5.0) == 4
    none = Scan(np.zeros_like(scan.xyz), scan.intensity, np.zeros_like(scan.valid))
    assert first_row_below(none, 0.1) == 16
    # the Pandar64 beams: rows 0-16 look above +0.1 deg, row 17 is at 0.0 deg
    el = np.deg2rad(pandar64.ELEVATION_DEG)[:, None]
    xyz = np.stack([20 * np.cos(el) * np.ones((1, 32)), np.zeros((64, 32)), 20 * np.sin(el) * np.ones((1, 32))], -1)
    p64 = Scan(xyz.astype(np.float32), np.zeros((64, 32), np.float32), np.ones((64, 32), bool))
    assert first_row_below(p64, 0.1) == 17


def test_scan_to_tensor_rows_and_garbage_in_invalid_cells():
    from curbnet.model.inputs import scan_to_tensor
    scan, _ = tiny_scan(7)
    stats = compute_stats([input_channels(scan)], channels=CHANNELS)
    ref = normalize(input_channels(scan), stats)                         # (C, H, W)
    dirty = scan.xyz.copy()
    dirty[~scan.valid] = np.nan                                          # allowed in cells without a return
    inten = np.where(scan.valid, scan.intensity, 1e6).astype(np.float32)
    t = scan_to_tensor(Scan(dirty, inten, scan.valid), stats, first_row=3)
    assert t.shape == (6, 13, 64) and torch.isfinite(t).all()
    np.testing.assert_allclose(t.numpy(), ref[:, 3:], atol=1e-5)


def test_predict_skipped_rows_and_crop(tmp_path):
    """Rows above the horizon: Unlabelled where valid, 0 where not, score 0; the rest equals the
    reference RangeNet (eager, float32) run on the normalized rows below."""
    from curbnet.model.inputs import decode
    path, stats = _saved(tmp_path)
    scan, _ = tiny_scan(8)
    pred = LabelPredictor.from_checkpoint(path, precision="fp32")
    r0 = pred.first_row(scan)
    assert r0 == 2
    labels, curb = pred.predict(scan)
    top = scan.valid[:r0]
    assert np.all(labels[:r0][top] == 1) and np.all(labels[:r0][~top] == 0) and np.all(curb[:r0] == 0)
    x = torch.from_numpy(normalize(input_channels(scan), stats)[:, r0:])[None]
    with torch.no_grad():
        want_labels, want_curb = decode(pred.model(x)[0], scan.valid[r0:])
    np.testing.assert_array_equal(labels[r0:], want_labels)
    np.testing.assert_allclose(curb[r0:], want_curb, atol=1e-5)
    every = LabelPredictor.from_checkpoint(path, precision="fp32", skip_above_deg=None)
    assert every.first_row(scan) == 0
    assert np.all(every.predict(scan)[0][scan.valid] >= 1)


def test_predict_without_rows_to_run(tmp_path):
    path, _ = _saved(tmp_path)
    scan, _ = tiny_scan(9)
    pred = LabelPredictor.from_checkpoint(path, skip_above_deg=-90.0)   # every row is "above"
    labels, curb = pred.predict(scan)
    assert np.all(labels == np.where(scan.valid, 1, 0)) and not curb.any()


@pytest.mark.parametrize("width, run", [(2240, 1856), (2048, 1856), (1857, 1856), (64, 48)])
def test_column_maps_nearest_and_round_trip(width, run):
    from curbnet.model.predict import column_maps
    take, back = column_maps(width, run)
    assert take.shape == (run,) and back.shape == (width,)
    assert take.min() >= 0 and take.max() < width and back.min() >= 0 and back.max() < run
    assert (np.diff(take) >= 1).all() and (np.diff(back) >= 0).all()
    np.testing.assert_array_equal(back[take], np.arange(run))        # each network column reads back its own
    # every scan column's centre lies inside the network column it takes (pitch units of the network)
    centre = (np.arange(width) + 0.5) * run / width
    assert ((centre >= back) & (centre < back + 1)).all()


def test_trained_columns_follow_the_training_sensors():
    from curbnet.model.predict import RUN_COLUMNS, trained_columns
    assert trained_columns(None) == RUN_COLUMNS                            # checkpoints from before sim_sensors
    assert trained_columns({"data": {"sim_ratio": 0.5}}) == RUN_COLUMNS
    assert trained_columns({"data": {"sim_sensors": ["pandar64"]}}) == RUN_COLUMNS
    assert trained_columns({"data": {"sim_sensors": ["pandar64", "hdl64"]}}) is None


def test_predict_resamples_wider_scans_to_the_network_columns(tmp_path):
    """A scan wider than `columns` runs on `columns` network columns (the scan's columns at their
    centres) and every scan column takes its network column's output: the same as the reference
    composition (gather, eager RangeNet, torch decode); narrower scans and columns=None run as they are."""
    from curbnet.model.inputs import decode
    from curbnet.model.predict import column_maps
    from curbnet.stages.ground import column_ground, GroundConfig
    path, stats = _saved(tmp_path)
    scan, _ = tiny_scan(11, w=64)
    ground = column_ground(scan.xyz, scan.valid, GroundConfig())
    pred = LabelPredictor.from_checkpoint(path, precision="fp32", skip_above_deg=None, columns=48)
    got = pred.predict_all(scan, ground, scan.valid)
    take, back = column_maps(64, 48)
    assert pred.column_map(64)[0] is not None and pred.column_map(48)[0] is None and pred.column_map(40)[0] is None
    x = torch.from_numpy(normalize(input_channels(scan, ground), stats))[None][..., take]   # (1, C, H, 48)
    with torch.no_grad():
        logits = pred.model(x)[0][..., back]                                  # (K + 1, H, 64)
    want_labels, want_curb = decode(logits, scan.valid)
    np.testing.assert_array_equal(got.labels, want_labels)
    np.testing.assert_allclose(got.curb, want_curb, atol=1e-5)
    ref = LabelPredictor.from_checkpoint(path, precision="fp32", skip_above_deg=None, columns=48, compiled=False)
    np.testing.assert_array_equal(ref.predict_all(scan, ground).labels, got.labels)
    # Scan columns that share a network column share its class and score.
    v = scan.valid & scan.valid[:, take[back]]
    np.testing.assert_array_equal(got.labels[v], got.labels[:, take[back]][v])
    own = LabelPredictor.from_checkpoint(path, precision="fp32", skip_above_deg=None, columns=None)
    x64 = torch.from_numpy(normalize(input_channels(scan, ground), stats))[None]
    with torch.no_grad():
        native_labels, _ = decode(own.model(x64)[0], scan.valid)
    np.testing.assert_array_equal(own.predict_all(scan, ground).labels, native_labels)
    logits_of, r0 = pred.logits_of(scan, ground)
    assert r0 == 0 and tuple(logits_of.shape) == (16, 64, NUM_CLASSES + 1)
    with pytest.raises(CurbnetInputError, match="columns"):
        LabelPredictor.from_checkpoint(path, columns=0)


def test_predictor_options(tmp_path):
    path, _ = _saved(tmp_path)
    with pytest.raises(CurbnetInputError, match="precision"):
        LabelPredictor.from_checkpoint(path, precision="fp16")
    with pytest.raises(CurbnetInputError, match="threads"):
        LabelPredictor.from_checkpoint(path, threads=0)
    before = torch.get_num_threads()
    other = 1 if before != 1 else 2
    pred = LabelPredictor.from_checkpoint(path, threads=other)
    pred.predict(tiny_scan(10)[0])
    assert torch.get_num_threads() == before                  # set for the forward only
    assert LabelPredictor.from_checkpoint(path).precision in ("fp32", "bf16")


def test_shipped_checkpoint_bf16_agrees_with_fp32():
    """bfloat16 changes the shipped network's classes on very few cells of a simulated street."""
    from curbnet.sim import simulate
    scan, _ = next(iter(simulate("straight", 1, seed=3)))
    f32 = LabelPredictor.from_checkpoint(precision="fp32").predict(scan)
    b16 = LabelPredictor.from_checkpoint(precision="bf16").predict(scan)
    v = scan.valid
    assert (f32[0] == b16[0])[v].mean() > 0.98
    assert np.abs(f32[1] - b16[1]).max() < 0.1
