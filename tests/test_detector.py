import logging

import numpy as np
import pytest

from curbnet.classes import ROAD
from curbnet.detector import CurbDetector, CurbResult, DetectorConfig
from curbnet.errors import CurbnetInputError
from curbnet.metrics import scored_cells
from curbnet.scan import Scan
from synthetic_scan import make_scan, straight_sequence


def _check_result(r: CurbResult, scan: Scan):
    assert r.curb.shape == scan.shape and r.curb.dtype == bool
    assert r.curb_points.shape == (scan.num_points,)
    for v in (r.left, r.right, r.left_tracked, r.right_tracked):
        assert v.shape == (3,)
    assert (r.left_inliers <= r.curb).all() and (r.right_inliers <= r.curb).all()
    for side in ("left", "right"):
        fit, cov, span = getattr(r, side), getattr(r, f"{side}_cov"), getattr(r, f"{side}_support")
        assert cov.shape == (3, 3) and span.shape == (2,)
        assert np.isfinite(cov).all() == np.isfinite(getattr(r, f"{side}_tracked")).all()
        assert np.isfinite(span).all() == np.isfinite(fit).all()
        if np.isfinite(cov).all():
            assert np.allclose(cov, cov.T) and (np.linalg.eigvalsh(cov) > 0).all()
        if np.isfinite(span).all():   # the support covers this frame's inliers
            xs = scan.xyz[getattr(r, f"{side}_inliers"), 0]
            assert span[0] <= span[1] and (xs.size == 0 or (span[0] <= xs.min() + 1e-4 and xs.max() <= span[1] + 1e-4))
    for side in ("left", "right"):
        conf = getattr(r, f"{side}_conf")
        assert 0.0 <= conf <= 1.0 and (conf > 0) <= np.isfinite(getattr(r, f"{side}_tracked")).all()
    assert isinstance(r.segments, list)
    for seg in r.segments:
        assert seg.ndim == 2 and seg.shape[1] == 2 and len(seg) >= 2 and np.isfinite(seg).all()
    assert {"roi", "features", "registration", "fitting", "segments", "tracking"} <= set(r.timings)


def test_straight_street_end_to_end():
    det = CurbDetector()
    for scan in straight_sequence(4, noise=0.01):
        r = det.process(scan)
        _check_result(r, scan)
    assert np.allclose(r.left, [0, 0, 5.0], atol=[2e-3, 0.02, 0.1])
    assert np.allclose(r.right, [0, 0, -5.0], atol=[2e-3, 0.02, 0.1])
    assert r.tracking == "tracking" and np.allclose(r.left_tracked[2], 5.0, atol=0.1)
    assert np.sqrt(r.left_cov[2, 2]) < 0.1 and r.left_support[1] - r.left_support[0] > 10   # metres
    assert r.n_ahead == 1 and r.n_behind == 1
    assert len(det.queue) == 4 and det.queue.maxlen == DetectorConfig().queue_hold_frames


def test_deterministic():
    a = CurbDetector().process(make_scan(noise=0.01))
    b = CurbDetector().process(make_scan(noise=0.01))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.curb, b.curb)


def _blank(scan: Scan, valid=None, labels=None) -> Scan:
    v = scan.valid if valid is None else valid
    return Scan(np.where(v[..., None], scan.xyz, 0).astype(np.float32), scan.intensity, v,
                np.where(v, scan.labels if labels is None else labels, 0).astype(np.uint8), timestamp=scan.timestamp)


@pytest.mark.parametrize("case", ["all_invalid", "empty_roi", "no_off_road", "no_candidates"])
def test_degenerate_frames_give_nan_fits_and_a_log_line(case, caplog):
    scan = make_scan()
    if case == "all_invalid":
        scan = _blank(scan, valid=np.zeros(scan.shape, bool))
        expect = "empty ROI"
    elif case == "empty_roi":
        scan = _blank(scan, valid=scan.valid & (np.hypot(scan.xyz[..., 0], scan.xyz[..., 1]) > 43))   # beyond the box corners
        expect = "empty ROI"
    elif case == "no_off_road":
        scan = _blank(scan, labels=np.full(scan.shape, ROAD, np.uint8))
        expect = "no off-road points"
    else:
        scan = make_scan(left=40.0, right=-40.0, wall=60.0)
        expect = "no curb candidates"
    det = CurbDetector()
    with caplog.at_level(logging.DEBUG, logger="curbnet"):
        r = det.process(scan)
    _check_result(r, scan)
    assert expect in caplog.text
    if case != "no_off_road":
        assert np.isnan(r.left).all() and np.isnan(r.right).all()
        assert np.isnan(r.left_tracked).all() and r.tracking == "idle"


def test_only_one_side(caplog):
    scan = make_scan(right=-40.0)
    with caplog.at_level(logging.DEBUG, logger="curbnet"):
        r = CurbDetector().process(scan)
    assert np.isfinite(r.left).all() and np.isnan(r.right).all()
    assert np.isnan(r.right_tracked).all() and np.isfinite(r.left_tracked).all()
    assert "no right curb fit" in caplog.text


def test_time_gap_resets_queue_and_tracker(caplog):
    det = CurbDetector()
    scans = list(straight_sequence(4))
    for s in scans[:3]:
        det.process(s)
    assert len(det.queue) == 3 and det.tracker.left.kf is not None
    scans[3].timestamp += 0.3            # three frames missing, as in PandaSet 002
    with caplog.at_level(logging.INFO, logger="curbnet"):
        r = det.process(scans[3])
    assert "queue and tracker reset" in caplog.text
    assert len(det.queue) == 1
    assert np.isfinite(r.left).all()     # the frame itself still gets its fits


def test_bad_input_is_a_clear_error():
    scan = make_scan()
    with pytest.raises(CurbnetInputError, match="labels"):
        CurbDetector().process(scan, labels=np.ones((3, 3), np.uint8))
    with pytest.raises(CurbnetInputError, match="curb_score"):
        CurbDetector().process(scan, curb_score=np.ones((3, 3)))


def test_curb_score_is_evidence():
    scan = make_scan()
    plain = CurbDetector().process(scan)
    # An uninformative score (the same everywhere: a scan unlike the training data) changes nothing.
    for level in (0.0, 0.3):
        same = CurbDetector().process(scan, curb_score=np.full(scan.shape, level, np.float32))
        assert (same.curb == plain.curb).all() and np.allclose(same.left, plain.left, equal_nan=True)
    # With the old gate asked for, a zero score removes every candidate.
    cfg = DetectorConfig()
    cfg.features.score_gate = 0.5
    none = CurbDetector(cfg).process(scan, curb_score=np.zeros(scan.shape, np.float32))
    assert not none.curb.any() and np.isnan(none.left).all()
    # A confident score relaxes the limits: every candidate found without it is still one (the
    # result's curb mask is what the fits and the queue then make of them).
    from curbnet.stages.features import curb_features
    from curbnet.stages.roi import roi_mask, split_from_labels
    cfg = DetectorConfig()
    on = split_from_labels(scan.labels, roi_mask(scan.xyz, scan.valid, cfg.roi)).on_road
    base = curb_features(scan.xyz, on, cfg.features, None).curb
    relaxed = curb_features(scan.xyz, on, cfg.features, np.ones(scan.shape, np.float32)).curb
    assert not (base & ~relaxed).any() and relaxed.sum() >= base.sum()
    sure = CurbDetector().process(scan, curb_score=np.ones(scan.shape, np.float32))
    assert np.isfinite(sure.left).all() == np.isfinite(plain.left).all() and sure.curb.any()


def test_no_labels_means_the_ground_model_split():
    scan = make_scan()
    bare = Scan(scan.xyz, scan.intensity, scan.valid)
    r = CurbDetector().process(bare)
    assert r.curb.any() and (np.isfinite(r.left).all() or np.isfinite(r.right).all())
    assert "split" in r.timings


def test_without_labels_a_sidewalks_back_edge_is_no_curb():
    # The simulated curve street has a verge (Ground) behind its sidewalks, 10-15 cm higher: a ring
    # crossing the sidewalk's back edge sees a step there. Without classes it lies on the curb's
    # raised top (features.back_edge_m): its cells go, the curb's stay (frame 1, no memory of it).
    from dataclasses import replace
    from scipy.spatial import cKDTree
    from curbnet import sim
    from curbnet.classes import GROUND
    from curbnet.detector import LabelFreeDetector
    scan, truth = list(sim.simulate("curve", 2, 100))[1]
    counts = []
    for back_edge_m in (12.0, 0.0):
        cfg = DetectorConfig()
        cfg = replace(cfg, features=replace(cfg.features, back_edge_m=back_edge_m), memory_frames=0)
        curb = LabelFreeDetector(cfg).process(scan).curb & scored_cells(scan.xyz, scan.valid)
        d = cKDTree(scan.xyz[truth.curb].astype(float)).query(scan.xyz[curb].astype(float))[0]   # (N,) m
        counts.append(((d <= 0.15).sum(), ((scan.labels[curb] == GROUND) & (d > 0.5)).sum()))
    (on_curb, verge), (on_curb_off, verge_off) = counts
    assert on_curb == on_curb_off > 500
    assert verge_off > 100 and verge < 0.4 * verge_off, counts


def test_registration_failure_clears_queue(caplog):
    det = CurbDetector()
    scans = list(straight_sequence(3))
    det.process(scans[0])
    det.process(scans[1])
    far = make_scan(wall=6.0, cars=((3, 8, 1, 3, 1.5),), timestamp=scans[2].timestamp)  # another street
    with caplog.at_level(logging.INFO, logger="curbnet"):
        det.process(far)
    assert "registration failed" in caplog.text and len(det.queue) == 1


def _max_err(coef, line, support=None):
    """Max |y error| (m) of y = a x^2 + b x + c against a truth polyline over 0-20 m ahead; None
    when the line has fewer than 10 vertices there. A fit whose support (2,) lies wholly behind
    the ego claims nothing ahead (issue 12: a curb seen only behind still gives a fit): it is
    judged over its support instead."""
    m = (line[:, 0] >= 0) & (line[:, 0] <= 20)
    if m.sum() < 10:
        return None
    if not np.isfinite(coef).all():
        return np.inf
    if support is not None and np.isfinite(support).all() and support[1] < 0:
        m = (line[:, 0] >= support[0]) & (line[:, 0] <= support[1])
        if m.sum() < 2:
            return np.inf
    return float(np.abs(np.polyval(coef, line[m, 0]) - line[m, 1]).max())


def _visible(scan, truth, line, min_cells=20, min_span=5.0):
    """The side's curb is visible 0-20 m ahead: >= min_cells truth cells within 0.3 m of its line,
    spanning >= min_span m in x (a curb hidden behind parked cars may have no fit)."""
    from scipy.spatial import cKDTree
    m = (line[:, 0] >= 0) & (line[:, 0] <= 20)
    xy = scan.xyz[truth.curb][:, :2].astype(np.float64)
    if m.sum() < 10 or len(xy) == 0:
        return False
    near = xy[cKDTree(line[m]).query(xy)[0] < 0.3]
    return len(near) >= min_cells and np.ptp(near[:, 0]) >= min_span


def _sim_errors(scenario, frames=20, seed=0):
    """Fit and tracked-curve errors (m, inf: none) of the side-frames whose curb is visible, and
    the tracker states."""
    sim = pytest.importorskip("curbnet.sim")
    det = CurbDetector()
    errs, tracked, states = [], [], []
    for scan, truth in sim.simulate(scenario, frames, seed):
        r = det.process(scan)
        states.append(r.tracking)
        for coef, coef_t, line, span in ((r.left, r.left_tracked, truth.left, r.left_support),
                                         (r.right, r.right_tracked, truth.right, r.right_support)):
            e = _max_err(coef, line, span)
            if e is not None and _visible(scan, truth, line):
                errs.append(e)
                tracked.append(_max_err(coef_t, line))
    return np.array(errs), np.array(tracked), states


# Measured over the side-frames whose curb is visible 0-20 m ahead (30 frames a sequence): the
# fraction with a fit, of those the fraction within 0.15 m, then the same for the tracked curve.
# straight (seed 0) 100% / 98%, tracked 100% / 98%; curve (seed 0) 100% / 100%, 100% / 100%;
# parked-cars pooled over seeds 0-3 (183 side-frames) 75% / 88%, tracked 90% / 89% (seed 0 alone:
# 63% / 97%, tracked 78% / 94%; the same with the true poses instead of ICP). Where parked cars
# leave only short gaps, the rings cross the curb a few times and too few points support a fit of
# that frame; the track coasts through them while those points still lie on its curve
# (TrackConfig.max_coast). Seed 2 has a stretch where the fits take a line 0.3-0.5 m off the curb.
# Issue 12 (measured with its detector, tools/issue12_table.py): straight and curve seed 0, 100 % of
# the visible side-frames fitted and 100 % of the fits within 0.15 m; asserted at issue 4's 98 %.
SIM_LEVELS = {"straight": ((0,), 0.95, 0.98, 0.95, 0.9), "curve": ((0,), 0.95, 0.98, 0.95, 0.9),
              "parked-cars": ((0, 1, 2, 3), 0.7, 0.85, 0.85, 0.85)}


@pytest.mark.slow
@pytest.mark.parametrize("scenario", list(SIM_LEVELS))
def test_sim_fits_recover_curb_within_15cm(scenario):
    seeds, fit_rate, within, track_rate, track_within = SIM_LEVELS[scenario]
    runs = [_sim_errors(scenario, 30, seed) for seed in seeds]
    errs, tracked = np.concatenate([r[0] for r in runs]), np.concatenate([r[1] for r in runs])
    assert errs.size >= 25
    fitted, kept = np.isfinite(errs), np.isfinite(tracked)
    assert fitted.mean() >= fit_rate, np.round(errs, 3)
    assert np.mean(errs[fitted] <= 0.15) >= within, np.round(errs, 3)
    assert kept.mean() >= track_rate, np.round(tracked, 3)
    assert np.mean(tracked[kept] <= 0.15) >= track_within, np.round(tracked, 3)


def test_default_yaml_matches_the_dataclass_defaults():
    from pathlib import Path
    import yaml
    from curbnet import config
    path = Path(__file__).resolve().parents[1] / "configs" / "default.yaml"
    raw = yaml.safe_load(path.read_text())
    defaults = config.to_dict(DetectorConfig())

    def keys(d, prefix=""):
        return {prefix + k for k in d} | {x for k, v in d.items() if isinstance(v, dict) for x in keys(v, prefix + k + ".")}
    assert keys(raw) == keys(defaults)
    assert config.to_dict(config.load(DetectorConfig, path)) == defaults


@pytest.mark.slow
def test_sim_intersection_pauses_and_resumes():
    _, _, states = _sim_errors("intersection", 45)   # the ego reaches the crossing at ~frame 35
    assert "paused" in states, states
    first = states.index("paused")
    assert "tracking" in states[:first] and "tracking" in states[first:], states


def _organized_folder(tmp_path):
    """Three frames of a straight street written as an organized folder: (folder, scans)."""
    from curbnet.io import write_organized_frame, write_poses
    data = tmp_path / "seq"
    scans = list(straight_sequence(3))
    for s in scans:
        write_organized_frame(data, s)
    write_poses(data, [(s.name, s.timestamp, s.pose) for s in scans])
    return data, scans


def test_cli_detect_and_bench_on_an_organized_folder(tmp_path, capsys):
    import json
    from curbnet import cli
    data, scans = _organized_folder(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["detect", str(data), "--out", str(out), "--labels", "gt"]) == 0
    z = np.load(out / "002.npz")
    assert z["curb"].shape == (scans[0].valid.size,) and z["curb"].dtype == bool and z["curb"].any()
    assert np.isfinite(z["left"]).all() and z["left_tracked"].shape == (3,)
    assert z["left_support"].shape == (2,) and z["left_support"][1] - z["left_support"][0] > 5
    assert z["left_cov"].shape == (3, 3) and 0 < float(z["left_conf"]) <= 1
    assert z["segments"].shape[1] == 2 and z["segment_id"].shape == (z["segments"].shape[0],)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 3 and "features" in summary["median_ms"] and "fitting" in summary["config"]
    assert set(summary["segments"]) == {s.name for s in scans}
    assert (out / "map.png").stat().st_size > 0 and summary["map"]["left"] == 3   # the run's world map
    assert not list(out.glob(".*"))                       # no temporary files left behind
    # The default is the hybrid: RangeNet's classes on the raw scan.
    out_model = tmp_path / "out_model"
    assert cli.main(["detect", str(data), "--out", str(out_model)]) == 0
    zm = np.load(out_model / "002.npz")
    assert zm["curb"].shape == z["curb"].shape
    assert "cnn" in json.loads((out_model / "summary.json").read_text())["median_ms"]
    capsys.readouterr()
    assert cli.main(["detect", str(data), "--out", str(tmp_path / "o2"), "--checkpoint", str(tmp_path / "none.pt")]) == 2
    assert "none.pt" in capsys.readouterr().err and not (tmp_path / "o2").exists()
    assert cli.main(["bench", str(data), "--frames", "4", "--warmup", "1", "--labels", "model"]) == 0
    printed = capsys.readouterr().out
    # The shipped exports are paired with the shipped weights on any CPU (their digest is of the
    # weights as trained), so the hybrid's CNN runs on ONNX Runtime (int8 without AMX), and bench says so.
    from curbnet.model.infer import bf16_is_fast
    assert "peak RSS" in printed and ("(torch bf16)" if bf16_is_fast() else "(onnxruntime int8)") in printed


def test_cli_detect_without_labels_or_network(tmp_path, capsys):
    # --labels none: the geometric stages on the ground model's split, the labels on disk unused
    # and no network run; its curb equals the detector's on the scans stripped of their labels.
    import json
    from curbnet import cli
    data, scans = _organized_folder(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["detect", str(data), "--out", str(out), "--labels", "none", "--no-map"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["labels"] == "none" and "cnn" not in summary["median_ms"]
    assert summary["p90_ms"].keys() == summary["median_ms"].keys()
    assert all(summary["p90_ms"][k] >= v for k, v in summary["median_ms"].items())
    det = CurbDetector()
    for s in scans:
        want = det.process(s.with_labels(None)).curb_points
        got = np.load(out / f"{s.name}.npz")["curb"]
        assert np.array_equal(got, want) and got.any()
    # ...and it differs from the true-label run (the labels are really not read).
    assert cli.main(["detect", str(data), "--out", str(tmp_path / "gt"), "--labels", "gt", "--no-map"]) == 0
    assert any(not np.array_equal(np.load(out / f"{s.name}.npz")["curb"], np.load(tmp_path / "gt" / f"{s.name}.npz")["curb"])
               for s in scans)
    capsys.readouterr()
    assert cli.main(["bench", str(data), "--frames", "3", "--warmup", "1", "--labels", "none"]) == 0
    printed = capsys.readouterr().out
    assert "labels none" in printed and "p90" in printed
    # each stage's row: its median, then its 90th percentile, which is never below it
    rows = [ln.split() for ln in printed.splitlines() if ln.strip().startswith(("features", "total"))]
    assert len(rows) == 2 and all(r[2] == "ms" and r[4] == "ms" and float(r[3]) >= float(r[1]) for r in rows)
    assert cli.main(["detect", str(data), "--out", str(tmp_path / "bad"), "--labels", "nonsense"]) == 2


def test_fit_band_reaches_beyond_the_inliers_and_keeps_to_their_height():
    # detector._near_fits: on-road cells along a side's fit are curb within fit_band_reach_m of its
    # inliers' x span (a ring grazing the foot beside the ego has no crossing there), and only near
    # the inliers' height (fit_band_dz: a barrier on the curb line is not marked).
    from dataclasses import replace as dc_replace
    from curbnet.detector import CurbDetector, DetectorConfig
    x = np.linspace(-20.0, 20.0, 401, dtype=np.float32)                 # m, every 0.1 m
    xyz = np.zeros((3, x.size, 3), np.float32)
    xyz[..., 0] = x
    xyz[..., 1] = -4.0                                                  # on the fit y = -4
    xyz[0, :, 2], xyz[1, :, 2], xyz[2, :, 2] = -1.9, -1.75, -1.0        # foot, lower face, a barrier's top
    on_road = np.ones(xyz.shape[:2], bool)
    inliers = np.zeros(xyz.shape[:2], bool)
    inliers[0, (x >= 5.0) & (x <= 15.0)] = True
    fits = {"left": np.full(3, np.nan), "right": np.array([0.0, 0.0, -4.0])}
    masks = {"left": np.zeros_like(inliers), "right": inliers}
    for reach in (0.0, 5.0):
        det = CurbDetector(dc_replace(DetectorConfig(), fit_band_reach_m=reach))
        band = det._near_fits(xyz, on_road, det._bands(xyz, fits, masks))
        inside = (x >= 5.0 - reach - 1e-4) & (x <= 15.0 + reach + 1e-4)
        assert np.array_equal(band[0], inside) and np.array_equal(band[1], inside)
        assert not band[2].any()                                        # 0.9 m above the feet
    assert DetectorConfig().fit_band_reach_m == 5.0 and DetectorConfig().fit_band_dz == 0.3


def test_foot_weights_kernel_matches_numpy():
    # The compiled shares (one pass) give what the bincount / np.unique version gave, to the bit:
    # cells two crossings hold (the later one's share), column crossings sharing squares, crossings
    # whose entries include no foot cell, feet on negative coordinates.
    from types import SimpleNamespace
    from curbnet.detector import foot_weights, foot_weights_numpy
    rng = np.random.default_rng(7)
    shared = 0
    for trial in range(200):
        h, w, p = int(rng.integers(2, 12)), int(rng.integers(5, 60)), int(rng.integers(1, 40))
        cells = rng.integers(0, h * w, int(rng.integers(1, 200)))          # (K,) may repeat
        of = np.sort(rng.integers(0, p, cells.size))                        # crossings in order
        foot = np.zeros(h * w, bool)
        foot[cells[rng.random(cells.size) < 0.6]] = True
        if not foot.any():
            foot[cells[0]] = True
        ring = foot & (rng.random(h * w) < 0.5)
        xy = rng.normal(0, 2, (p, 2)) if trial % 3 else np.round(rng.normal(0, 2, (p, 2)) * 2) / 2   # squares' edges
        feat = SimpleNamespace(cross_cells=cells, cross_of=of, foot=foot.reshape(h, w),
                               foot_ring=ring.reshape(h, w), cross_xy=xy)
        weight = float(rng.choice([0.3, 1.0, rng.uniform(0.05, 2)]))
        got, want = foot_weights(feat, weight), foot_weights_numpy(feat, weight)
        assert got.shape == want.shape == (int(foot.sum()),)
        assert np.array_equal(got, want)
        shared += int(np.unique(cells[foot[cells]]).size < int(foot[cells].sum()))
    assert shared > 100                                                     # cells held twice occur
    # A foot cell no crossing holds is a bug upstream: said, not given a weight.
    bad = SimpleNamespace(cross_cells=np.array([0]), cross_of=np.array([0]), foot=np.array([[True, True]]),
                          foot_ring=np.zeros((1, 2), bool), cross_xy=np.zeros((1, 2)))
    with pytest.raises(RuntimeError, match="1 of 2 foot cells"):
        foot_weights(bad, 0.5)


def test_foot_weights_kernel_matches_numpy_on_detected_frames(monkeypatch):
    # ...and on the crossings of simulated frames (rings and columns), as the detector calls it.
    import curbnet.detector as det_mod
    seen = []

    def both(feat, weight):
        got = det_mod.foot_weights.__wrapped__(feat, weight)
        assert np.array_equal(got, det_mod.foot_weights_numpy(feat, weight))
        seen.append(got.size)
        return got
    both.__wrapped__ = det_mod.foot_weights
    monkeypatch.setattr(det_mod, "foot_weights", both)
    det = CurbDetector()
    for scan in straight_sequence(4):
        det.process(scan)
    assert len(seen) == 4 and min(seen) > 20
