import gzip
import json
import pickle
import shutil

import numpy as np
import pandas as pd
import pytest

from curbnet import pandar64
from curbnet.classes import PANDASET_LUT, ROAD, SIDEWALK
from curbnet.errors import CurbnetInputError
from curbnet.io.pandaset import PandasetSequence


def test_frames_and_gaps(pandaset_seq):
    names = pandaset_seq.names
    assert len(names) == 76 and names[0] == "00" and names[-1] == "79"
    assert "56" not in names and "71" not in names


def test_organizes_with_unique_cells(pandaset_seq):
    scan = pandaset_seq[10]
    assert scan.shape == (pandar64.H, pandar64.W)
    assert pandaset_seq.last_unique_share >= 0.97
    # Every input point keeps its cell, and the cell it names holds a return.
    assert scan.point_has_cell.mean() > 0.999
    assert scan.valid.reshape(-1)[scan.point_cell[scan.point_has_cell]].all()


def test_sensor_frame_geometry(pandaset_seq):
    scan = pandaset_seq[40]
    road = scan.valid & (scan.labels == ROAD)
    r = np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])
    near = road & (r < 10)
    # The road lies about 1.8-2.3 m below the optical centre (San Francisco hills: some slope).
    assert -2.4 < np.median(scan.xyz[..., 2][near]) < -1.7
    # Each row's rays lie close to its laser's elevation (the extrinsic is right).
    el = np.degrees(np.arctan2(scan.xyz[..., 2], r))
    far = scan.valid & (r > 8)
    res = np.abs(el - pandar64.ELEVATION_DEG[:, None])[far]
    assert np.median(res) < 0.1
    # Columns follow azimuth: forward is the image centre.
    az = np.degrees(np.arctan2(scan.xyz[..., 1], scan.xyz[..., 0]))
    expect = pandar64.column_azimuth_deg()[None, :].repeat(pandar64.H, 0)
    d = np.abs((az - expect + 180) % 360 - 180)[far]
    assert np.median(d) < 0.5


def test_labels_map_to_13(pandaset_seq):
    scan = pandaset_seq[0]
    assert scan.labels.max() <= 13 and (scan.labels[~scan.valid] == 0).all()
    assert (scan.labels == ROAD).sum() > 5000 and (scan.labels == SIDEWALK).sum() > 100
    assert PANDASET_LUT[12] == ROAD  # Driveway -> Road, documented in classes.py


def test_to_points_maps_back(pandaset_seq, pandaset_root):
    scan = pandaset_seq[5]
    per_point = scan.to_points(scan.labels)
    df = pd.read_pickle(pandaset_root / "annotations" / "semseg" / "05.pkl.gz")
    raw = PANDASET_LUT[df["class"].to_numpy()]
    assert per_point.shape == raw.shape
    assert np.mean(per_point == raw) > 0.99  # cells keep the nearest point's label


def _copy_frame(root, tmp_path, frame="00"):
    (tmp_path / "lidar").mkdir()
    for f in ("poses.json", "timestamps.json"):
        shutil.copy(root / "lidar" / f, tmp_path / "lidar" / f)
    shutil.copy(root / "lidar" / f"{frame}.pkl.gz", tmp_path / "lidar" / f"{frame}.pkl.gz")
    return tmp_path


def test_truncated_pickle(pandaset_root, tmp_path):
    root = _copy_frame(pandaset_root, tmp_path)
    p = root / "lidar" / "00.pkl.gz"
    p.write_bytes(p.read_bytes()[:5000])
    with pytest.raises(CurbnetInputError, match=r"00\.pkl\.gz: corrupt or truncated gzip"):
        PandasetSequence(root)[0]


def test_empty_dataframe(pandaset_root, tmp_path):
    root = _copy_frame(pandaset_root, tmp_path)
    with gzip.open(root / "lidar" / "00.pkl.gz", "wb") as f:
        pickle.dump(pd.DataFrame({c: [] for c in "xyzitd"}), f)
    with pytest.raises(CurbnetInputError, match="empty scan"):
        PandasetSequence(root)[0]


def test_pandargt_rows_are_dropped(pandaset_root, tmp_path):
    root = _copy_frame(pandaset_root, tmp_path)
    df = pd.read_pickle(root / "lidar" / "00.pkl.gz")
    gt = df.iloc[:5000].copy()
    gt["d"] = np.int8(1)
    with gzip.open(root / "lidar" / "00.pkl.gz", "wb") as f:
        pickle.dump(pd.concat([df, gt], ignore_index=True), f)
    scan = PandasetSequence(root)[0]
    assert scan.num_points == len(df)


def test_missing_folder(tmp_path):
    with pytest.raises(CurbnetInputError, match="folder not found"):
        PandasetSequence(tmp_path / "missing")


def test_bad_poses(pandaset_root, tmp_path):
    root = _copy_frame(pandaset_root, tmp_path)
    (root / "lidar" / "poses.json").write_text("[{")
    with pytest.raises(CurbnetInputError, match="poses.json: corrupt JSON"):
        PandasetSequence(root)


@pytest.mark.slow
def test_extrinsic_is_recovered_from_the_data(pandaset_seq):
    from curbnet.io.pandaset import pose_frame_rays
    from curbnet.organize import EXTRINSIC_OFFSET_M, EXTRINSIC_TILT_DEG, fit_extrinsic
    rays = np.concatenate([pose_frame_rays(pandaset_seq, i) for i in (5, 30, 60)])
    offset, tilt, share = fit_extrinsic(rays)
    assert np.allclose(offset, EXTRINSIC_OFFSET_M, atol=0.05)
    assert np.allclose(tilt, EXTRINSIC_TILT_DEG, atol=0.05)
    assert share > 0.99


def test_firing_time_beats_own_azimuth_binning(pandaset_seq):
    """Why organize by firing time: binning each point by its own azimuth collides more."""
    from curbnet.io.pandaset import LIDAR_COLUMNS, read_pickle_frame
    from curbnet.organize import organize_sweep
    k = 40
    df = read_pickle_frame(pandaset_seq.frame_paths[k], LIDAR_COLUMNS)
    frame_time = pandaset_seq.times[pandaset_seq.frame_index(pandaset_seq.frame_paths[k])]
    org = organize_sweep(df[["x", "y", "z"]].to_numpy(), df["t"].to_numpy(), df["i"].to_numpy(),
                         pandaset_seq.track, frame_time)
    R, p = pandaset_seq.track.sensor_to_world(np.array([frame_time]))
    local = (df[["x", "y", "z"]].to_numpy() - p[0]) @ R[0]
    az = np.degrees(np.arctan2(local[:, 1], local[:, 0]))
    el = np.degrees(np.arctan2(local[:, 2], np.hypot(local[:, 0], local[:, 1])))
    row = np.abs(el[:, None] - pandar64.ELEVATION_DEG[None]).argmin(1)
    _, counts = np.unique(row * pandar64.W + pandar64.azimuth_to_column(az), return_counts=True)
    naive = (counts == 1).sum() / len(df)
    assert org.unique_share > 0.99 and org.unique_share > naive + 0.02


def test_one_frame_sequence_with_one_pose(pandaset_root, tmp_path):
    """One frame, one pose, one timestamp: the pose holds for the whole sweep (no interpolation)."""
    from curbnet.cli import main
    (tmp_path / "seq" / "lidar").mkdir(parents=True)
    (tmp_path / "seq" / "annotations" / "semseg").mkdir(parents=True)
    root = tmp_path / "seq"
    for name in ("poses.json", "timestamps.json"):
        data = json.loads((pandaset_root / "lidar" / name).read_text())
        (root / "lidar" / name).write_text(json.dumps(data[:1]))
    shutil.copy(pandaset_root / "lidar" / "00.pkl.gz", root / "lidar" / "00.pkl.gz")
    shutil.copy(pandaset_root / "annotations" / "semseg" / "00.pkl.gz", root / "annotations" / "semseg" / "00.pkl.gz")
    scan = PandasetSequence(root)[0]
    assert scan.valid.sum() > 90_000 and scan.labels is not None
    assert main(["detect", str(root), "--out", str(tmp_path / "out"), "--labels", "gt", "--no-map"]) == 0


def _rewrite(root, frame, kind, fn):
    p = root / ("lidar" if kind == "lidar" else "annotations/semseg") / f"{frame}.pkl.gz"
    df = pd.read_pickle(p)
    with gzip.open(p, "wb") as f:
        pickle.dump(fn(df), f)


@pytest.mark.parametrize("kind,fn,message", [
    ("lidar", lambda df: df.assign(t=np.nan), "firing times t are NaN or infinite"),
    ("lidar", lambda df: df.assign(t=df["t"].iloc[0]), "firing times t span 0 s"),
    ("lidar", lambda df: df.assign(t=0.0), "from the frame's timestamp"),
    ("lidar", lambda df: df.iloc[:1], "1 finite Pandar64 points; a sweep needs at least 100"),
    ("lidar", lambda df: df.assign(x=df["x"].astype(str)), "column 'x' has dtype object, expected float"),
    ("lidar", lambda df: pd.concat([df, df[["z"]]], axis=1), r"duplicated columns \['z'\]"),
    ("semseg", lambda df: df.assign(**{"class": df["class"].astype(float)}), "column 'class' has dtype float64"),
    ("semseg", lambda df: df.assign(**{"class": 43}), "class id 43 outside PandaSet's 1..42"),
])
def test_frame_contents_are_checked(pandaset_root, tmp_path, kind, fn, message):
    root = _copy_frame(pandaset_root, tmp_path)
    (root / "annotations" / "semseg").mkdir(parents=True)
    shutil.copy(pandaset_root / "annotations" / "semseg" / "00.pkl.gz", root / "annotations" / "semseg" / "00.pkl.gz")
    _rewrite(root, "00", kind, fn)
    with pytest.raises(CurbnetInputError, match=message):
        PandasetSequence(root)[0]


@pytest.mark.parametrize("name,edit,message", [
    ("timestamps.json", lambda t: [t[1], t[0]] + t[2:], "timestamps must increase: frame 1"),
    ("timestamps.json", lambda t: [t[0], t[0]] + t[2:], "timestamps must increase"),
    ("timestamps.json", lambda t: ["1.5"] + t[1:], "timestamp 0 must be a number, got str"),
    ("timestamps.json", lambda t: [], "non-empty list"),
    ("poses.json", lambda p: [{**p[0], "heading": {"w": 0, "x": 0, "y": 0, "z": 0}}] + p[1:], "quaternion has norm 0"),
    ("poses.json", lambda p: [{**p[0], "position": {"x": None, "y": 0, "z": 0}}] + p[1:], "position.x must be a number"),
    ("poses.json", lambda p: p[:3], "3 poses for 80 timestamps"),
])
def test_poses_and_timestamps_are_checked(pandaset_root, tmp_path, name, edit, message):
    root = _copy_frame(pandaset_root, tmp_path)
    p = root / "lidar" / name
    p.write_text(json.dumps(edit(json.loads(p.read_text()))))
    with pytest.raises(CurbnetInputError, match=message):
        PandasetSequence(root)
