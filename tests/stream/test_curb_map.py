"""The renewed curb map: lines in the world frame, GeoJSON, and changes against a previous map."""
from __future__ import annotations

import copy
import json
from types import SimpleNamespace

import numpy as np
import pytest

from curbnet.errors import CurbnetInputError
from curbnet.stream.curb_map import CurbMap, CurbMapConfig, compare_maps, read_map

HEADING = np.radians(30.0)
NAN3 = np.full(3, np.nan)


def drive(frames: int = 40, left_c: float = 4.0, right_c: float = -3.5, hide_left=()):
    """(scan, result) stand-ins driving 1 m a frame along HEADING, curbs at y = left_c / right_c."""
    out = []
    for k in range(frames):
        pose = np.eye(4)
        c, s = np.cos(HEADING), np.sin(HEADING)
        pose[:2, :2] = [[c, -s], [s, c]]
        pose[:2, 3] = np.array([c, s]) * k + [100.0, -50.0]
        left = NAN3 if k in hide_left else np.array([0.0, 0.0, left_c])
        res = SimpleNamespace(left=left, right=np.array([0.0, 0.0, right_c]), left_tracked=NAN3, right_tracked=NAN3,
                              left_support=np.array([-10.0, 25.0]) if k not in hide_left else np.full(2, np.nan),
                              right_support=np.array([2.0, 18.0]))
        out.append((SimpleNamespace(pose=pose, name=f"{k:03d}"), res))
    return out


def build(run, cfg=None) -> CurbMap:
    m = CurbMap(cfg)
    for scan, res in run:
        m.add(scan, res)
    return m


def lateral(xy: np.ndarray) -> np.ndarray:
    """Signed offset (m) of world points from the driven line (left positive)."""
    d = xy - [100.0, -50.0]
    return -np.sin(HEADING) * d[:, 0] + np.cos(HEADING) * d[:, 1]


def test_lines_follow_the_curbs_in_the_world_frame():
    lines = build(drive()).lines()
    assert sorted(ln.side for ln in lines) == ["left", "right"]          # one unbroken line per side
    for ln in lines:
        off = lateral(ln.xy)
        assert np.allclose(off, 4.0 if ln.side == "left" else -3.5, atol=0.15)
        along = np.cos(HEADING) * (ln.xy[:, 0] - 100.0) + np.sin(HEADING) * (ln.xy[:, 1] + 50.0)   # m along the path
        # from near the first pose (a cell needs min_hits = 3 frames) to about 39 m + 18..20 m (the
        # support, clipped at max_x) ahead of the last pose
        assert along.min() < 4.0 and along.max() > 54.0
        assert np.all(np.diff(along) > 0)                                 # ordered along the path


def test_geojson_file(tmp_path):
    m = build(drive())
    gj = m.save(tmp_path / "curb_map.geojson", data="test")
    back = read_map(tmp_path / "curb_map.geojson")
    assert back == json.loads(json.dumps(gj))
    assert back["type"] == "FeatureCollection" and back["properties"]["frame"] == "world"
    kinds = [f["properties"]["kind"] for f in back["features"]]
    assert kinds.count("curb") == 2 and kinds.count("ego_path") == 1
    assert all(f["geometry"]["type"] == "LineString" for f in back["features"])


def test_same_street_no_change():
    a, b = build(drive()).to_geojson(), build(drive(left_c=4.05)).to_geojson()   # 5 cm: within tolerance
    assert compare_maps(a, b) == [] and compare_maps(b, a) == []


def test_moved_and_missing_curb_are_changes():
    prev = build(drive()).to_geojson()
    # this run: the right curb 1 m farther out; the left one hidden for frames 5-34
    now = build(drive(right_c=-4.5, hide_left=range(5, 35))).to_geojson()
    changes = compare_maps(now, prev, CurbMapConfig())
    moved = [c for c in changes if c["side"] == "right"]
    assert {c["kind"] for c in moved} == {"new", "missing"}
    for c in moved:
        assert c["max_offset_m"] == pytest.approx(1.0, abs=0.15)
        assert c["length_m"] > 30.0                                     # along the whole stretch both runs drove
    # the left curb: frame 4 maps it up to 24 m, frame 35 from 35 m (37 m with min_hits 3 frames)
    missing = [c for c in changes if c["side"] == "left"]
    assert [c["kind"] for c in missing] == ["missing"]
    assert 9.0 < missing[0]["length_m"] < 15.0


def test_small_changes_are_not_reported():
    prev = build(drive()).to_geojson()
    now = copy.deepcopy(prev)
    line = next(f for f in now["features"] if f["properties"].get("side") == "right")
    xy = np.array(line["geometry"]["coordinates"])
    xy[20:22] += [0.0, 1.0]                                             # ~1 m of it moved: below min_change_m
    line["geometry"]["coordinates"] = xy.tolist()
    assert compare_maps(now, prev, CurbMapConfig(min_change_m=2.0)) == []
    assert compare_maps(now, prev, CurbMapConfig(min_change_m=0.2)) != []


def test_read_map_rejects_other_files(tmp_path):
    bad = tmp_path / "x.geojson"
    bad.write_text("{not json")
    with pytest.raises(CurbnetInputError, match="x.geojson"):
        read_map(bad)
    bad.write_text(json.dumps({"type": "FeatureCollection", "features": []}))
    with pytest.raises(CurbnetInputError, match="not a curbnet curb map"):
        read_map(bad)
    with pytest.raises(CurbnetInputError, match="not found"):
        read_map(tmp_path / "missing.geojson")


def test_only_where_the_frame_has_inliers():
    """A fit bridging an opening (an intersection) with queued points maps only where this frame saw curb."""
    xs = np.r_[np.arange(0.0, 6.0, 0.5), np.arange(14.0, 20.0, 0.5)]            # (k,) m, a gap 6-14 m
    xyz = np.zeros((1, len(xs), 3), np.float32)
    xyz[0, :, 0], xyz[0, :, 1] = xs, 4.0
    inl = np.ones((1, len(xs)), bool)
    m = CurbMap(CurbMapConfig(min_hits=1))
    res = SimpleNamespace(left=np.array([0.0, 0.0, 4.0]), right=NAN3, left_tracked=NAN3, right_tracked=NAN3,
                          left_support=np.array([0.0, 20.0]), right_support=np.full(2, np.nan),
                          left_inliers=inl, right_inliers=np.zeros_like(inl))
    m.add(SimpleNamespace(pose=np.eye(4), xyz=xyz), res)
    lines = m.lines()
    assert len(lines) == 2 and all(ln.side == "left" for ln in lines)      # split at the opening
    assert lines[0].xy[:, 0].max() < 7.5 and lines[1].xy[:, 0].min() > 12.5
