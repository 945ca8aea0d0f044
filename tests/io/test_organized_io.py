import numpy as np
import pytest

from curbnet.errors import CurbnetInputError
from curbnet.io import OrganizedSequence, load_sequence, write_organized_frame, write_poses
from curbnet.io.organized import read_pcd
from helpers import random_scan


def write_seq(root, n=2):
    scans = [random_scan(i, name=f"{i:03d}") for i in range(n)]
    for s in scans:
        write_organized_frame(root, s)
    write_poses(root, [(s.name, 0.1 * i, np.eye(4) * (i + 1) / (i + 1)) for i, s in enumerate(scans)])
    return scans


def test_round_trip_is_exact(tmp_path):
    scans = write_seq(tmp_path)
    seq = load_sequence(tmp_path)
    assert isinstance(seq, OrganizedSequence) and seq.names == ["000", "001"]
    for a, b in zip(scans, seq):
        assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.valid, b.valid)
        assert np.array_equal(a.intensity, b.intensity) and np.array_equal(a.labels, b.labels)
        assert b.xyz.dtype == np.float32 and b.labels.dtype == np.uint8
        # row-major in memory (pypcd4 hands back column-major data; strided views run slow)
        assert b.xyz.flags.c_contiguous and b.intensity.flags.c_contiguous and b.valid.flags.c_contiguous


def test_pcd_header_is_organized(tmp_path):
    write_seq(tmp_path, 1)
    head = (tmp_path / "lidar" / "000.pcd").read_bytes()[:400].decode("ascii", "replace")
    assert "WIDTH 1856" in head and "HEIGHT 64" in head and "FIELDS x y z intensity" in head


def test_no_temp_files_left(tmp_path):
    write_seq(tmp_path, 1)
    leftovers = [p for p in tmp_path.rglob(".*") if p.is_file()]
    assert leftovers == []


def test_missing_folder(tmp_path):
    with pytest.raises(CurbnetInputError, match="folder not found"):
        load_sequence(tmp_path / "nope")


def test_truncated_pcd(tmp_path):
    write_seq(tmp_path, 1)
    p = tmp_path / "lidar" / "000.pcd"
    p.write_bytes(p.read_bytes()[:100_000])
    with pytest.raises(CurbnetInputError, match=r"000\.pcd"):
        read_pcd(p)


def test_wrong_width_height(tmp_path):
    s = random_scan(0, h=32, w=100)
    write_organized_frame(tmp_path, s)
    with pytest.raises(CurbnetInputError, match="expected HEIGHT 64 WIDTH 1856, got HEIGHT 32 WIDTH 100"):
        read_pcd(tmp_path / "lidar" / "000.pcd")


def test_all_nan_scan(tmp_path):
    s = random_scan(0)
    s.valid[:] = False
    s.xyz[:] = 0
    write_organized_frame(tmp_path, s)
    with pytest.raises(CurbnetInputError, match="empty scan"):
        OrganizedSequence(tmp_path)[0]


def test_label_image_wrong_size(tmp_path):
    from PIL import Image
    write_seq(tmp_path, 1)
    Image.fromarray(np.zeros((64, 100), np.uint8)).save(tmp_path / "labels" / "000.png")
    with pytest.raises(CurbnetInputError, match="label image is 100x64, scan is 1856x64"):
        OrganizedSequence(tmp_path)[0]


def test_truncated_png(tmp_path):
    write_seq(tmp_path, 1)
    p = tmp_path / "labels" / "000.png"
    p.write_bytes(p.read_bytes()[:200])
    with pytest.raises(CurbnetInputError, match=r"000\.png: corrupt PNG"):
        OrganizedSequence(tmp_path)[0]


def test_scan_rejects_bad_dtype():
    s = random_scan(0)
    with pytest.raises(CurbnetInputError, match="xyz must be float32"):
        type(s)(s.xyz.astype(np.float64), s.intensity, s.valid)
    bad = s.xyz.copy()
    bad[s.valid] = np.nan
    with pytest.raises(CurbnetInputError, match="non-finite"):
        type(s)(bad, s.intensity, s.valid)


def _edit_header(p, old, new):
    raw = p.read_bytes()
    end = raw.index(b"\nDATA ") + 1
    p.write_bytes(raw[:end].replace(old.encode(), new.encode()) + raw[end:])


@pytest.mark.parametrize("old,new,message", [
    ("TYPE F F F F", "TYPE U U U U", "field x is TYPE U SIZE 4 COUNT 1"),
    ("SIZE 4 4 4 4", "SIZE 8 8 8 8", "118784 points of 32 bytes need 3801088"),
    ("COUNT 1 1 1 1", "COUNT 2 1 1 1", "field x is TYPE F SIZE 4 COUNT 2"),
    ("POINTS 118784", "POINTS 118785", "POINTS 118785 is not WIDTH x HEIGHT"),
])
def test_pcd_header_is_checked_against_the_data(tmp_path, old, new, message):
    write_seq(tmp_path, 1)
    p = tmp_path / "lidar" / "000.pcd"
    _edit_header(p, old, new)
    with pytest.raises(CurbnetInputError, match=message):
        read_pcd(p)


def test_all_zero_pcd_is_not_returns_at_the_origin(tmp_path):
    write_seq(tmp_path, 1)
    p = tmp_path / "lidar" / "000.pcd"
    raw = p.read_bytes()
    end = raw.index(b"\nDATA ") + raw[raw.index(b"\nDATA ") + 1:].index(b"\n") + 2
    p.write_bytes(raw[:end] + bytes(len(raw) - end))
    with pytest.raises(CurbnetInputError, match="returns lie exactly at the origin"):
        read_pcd(p)


def test_poses_file_is_checked(tmp_path):
    import json
    write_seq(tmp_path, 2)
    p = tmp_path / "poses.json"
    body = json.loads(p.read_text())
    body[1]["timestamp"] = body[0]["timestamp"]
    p.write_text(json.dumps(body))
    with pytest.raises(CurbnetInputError, match="timestamps must increase: frame 001"):
        OrganizedSequence(tmp_path)
    body[1]["timestamp"], body[1]["pose"][0][0] = 1.0, 2.0
    p.write_text(json.dumps(body))
    with pytest.raises(CurbnetInputError, match="frame 001: pose is not a rigid transform"):
        OrganizedSequence(tmp_path)
