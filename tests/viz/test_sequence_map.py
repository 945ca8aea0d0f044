"""The run map: world-frame accumulation of curb points and curves, and its PNG."""
import numpy as np
from PIL import Image

from curbnet.detector import CurbDetector
from curbnet.viz.sequence_map import SequenceMap, curve_points, to_world
from synthetic_scan import straight_sequence


def test_to_world_and_curve_points():
    pose = np.eye(4)
    pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]    # yaw +90 deg
    pose[:3, 3] = [10.0, 5.0, 1.0]
    assert np.allclose(to_world(pose, np.array([[1.0, 0.0, 0.0]])), [[10.0, 6.0, 1.0]])
    pts = curve_points(np.array([0.0, 0.0, 5.0]))
    assert pts.shape == (21, 3) and np.allclose(pts[:, 1], 5.0) and pts[0, 0] == 0 and pts[-1, 0] == 20
    assert curve_points(np.full(3, np.nan)).shape == (0, 3)


def test_straight_run_maps_the_curbs_at_their_world_position(tmp_path):
    det, seq_map = CurbDetector(), SequenceMap(context_every=2)
    for scan in straight_sequence(4):          # curbs at y = +-5 m, driving along world x
        seq_map.add(scan, det.process(scan))
    counts = seq_map.counts()
    assert counts["frames"] == 4 and counts["left"] >= 3 and counts["right"] >= 3 and counts["curb_points"] > 0
    left = np.concatenate(seq_map.curves["left"])
    assert np.abs(left[:, 1] - 5.0).max() < 0.15   # the fits, in the world, lie on the curb
    # Background is thinned: at most one point per 0.25 m voxel.
    keys = np.floor(seq_map.context[:, :2] / 0.25)
    assert len(np.unique(keys, axis=0)) == len(keys)
    out = tmp_path / "map.png"
    seq_map.save(out, "test")
    assert Image.open(out).size[0] > 500 and not list(tmp_path.glob(".*"))
