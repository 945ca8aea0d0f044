import shutil
import subprocess
import sys

import pytest

from curbnet.cli import main


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "curbnet.cli", *map(str, args)], capture_output=True, text=True)


def test_missing_folder_is_one_line(tmp_path):
    r = run_cli("show", tmp_path / "nope")
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "nope: not found" in r.stderr
    assert "Traceback" not in r.stderr


def test_show_renders_pngs(pandaset_root, tmp_path):
    assert main(["show", str(pandaset_root), "--frame", "30", "--out", str(tmp_path)]) == 0
    for name in ("30_bev.png", "30_range.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_convert_leaves_no_partial_output_on_bad_frame(pandaset_root, tmp_path):
    src = tmp_path / "seq"
    (src / "lidar").mkdir(parents=True)
    for f in ("poses.json", "timestamps.json", "00.pkl.gz", "01.pkl.gz"):
        shutil.copy(pandaset_root / "lidar" / f, src / "lidar" / f)
    bad = src / "lidar" / "01.pkl.gz"
    bad.write_bytes(bad.read_bytes()[:3000])
    out = tmp_path / "out"
    r = run_cli("convert", src, out)
    assert r.returncode == 2 and "01.pkl.gz: corrupt or truncated gzip" in r.stderr
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.slow
def test_convert_whole_sequence_round_trips(pandaset_root, tmp_path):
    assert main(["convert", str(pandaset_root), str(tmp_path / "org"), "--verify"]) == 0
    assert len(list((tmp_path / "org" / "lidar").glob("*.pcd"))) == 76
