import numpy as np

from curbnet import pandar64
from curbnet.classes import DRIVABLE_IDS, GROUND, ROAD, SIDEWALK
from curbnet.scan import Scan
from curbnet.truth import CurbTruthRule, curb_truth


def step_scan(step_m: float, raised: int = SIDEWALK) -> Scan:
    """Flat road up to y = 5 m, then a side of class `raised` lifted by step_m, seen by the Pandar64 from 1.9 m."""
    el = np.radians(pandar64.ELEVATION_DEG)[:, None]
    az = np.radians(pandar64.column_azimuth_deg())[None, :]
    dx, dy, dz = np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)
    t_road = np.where(dz < 0, -1.9 / np.minimum(dz, -1e-6), np.inf)
    y_road = t_road * dy
    on_walk = y_road > 5.0
    t = np.where(on_walk, -(1.9 - step_m) / np.minimum(dz, -1e-6), t_road)
    valid = (dz < 0) & (t < 80) & ~(on_walk & (t * dy < 5.0))  # the hidden strip behind the step
    t = np.where(valid, t, 0.0)
    xyz = np.stack([t * dx, t * dy, t * dz], -1)
    labels = np.where(valid, np.where(on_walk, raised, ROAD), 0).astype(np.uint8)
    return Scan(xyz.astype(np.float32), np.zeros(valid.shape, np.float32), valid, labels)


def test_raised_sidewalk_gives_curb_on_the_boundary():
    scan = step_scan(0.15)
    curb = curb_truth(scan)
    assert curb.sum() > 20
    y = scan.xyz[..., 1][curb]
    assert np.all(np.abs(y - 5.0) < 0.45)
    assert np.all(np.hypot(scan.xyz[..., 0], scan.xyz[..., 1])[curb] <= 30.0)


def test_raised_ground_counts_like_a_sidewalk():
    # PandaSet labels raised medians and planting strips Ground: their edges are curbs too.
    walk, ground = curb_truth(step_scan(0.12)), curb_truth(step_scan(0.12, raised=GROUND))
    assert ground.sum() > 20 and np.array_equal(walk, ground)
    assert curb_truth(step_scan(0.0, raised=GROUND)).sum() == 0          # flush verge: no curb
    old_rule = CurbTruthRule(raised_ids=(SIDEWALK,))
    assert curb_truth(step_scan(0.12, raised=GROUND), rule=old_rule).sum() == 0


def test_flat_boundary_gives_none():
    assert curb_truth(step_scan(0.0)).sum() == 0
    assert curb_truth(step_scan(0.02)).sum() == 0


def test_real_truth_lies_on_road_sidewalk_boundary(pandaset_seq):
    counts = []
    for i in (0, 15, 25, 45, 65):
        scan = pandaset_seq[i]
        curb = curb_truth(scan)
        counts.append(int(curb.sum()))
        lab = scan.labels[curb]
        assert np.isin(lab, DRIVABLE_IDS + (SIDEWALK, GROUND)).all()
        # Each truth point has a point of the other class within 1.6 m.
        pts = scan.xyz[curb][:, :2]
        walk = scan.xyz[scan.valid & (scan.labels == SIDEWALK)][:, :2]
        road = scan.xyz[scan.valid & np.isin(scan.labels, DRIVABLE_IDS)][:, :2]
        from scipy.spatial import cKDTree
        d_walk, _ = cKDTree(walk).query(pts)
        d_road, _ = cKDTree(road).query(pts)
        assert np.all(np.minimum(np.where(np.isin(lab, DRIVABLE_IDS), d_walk, d_road), 9) < 1.6)
    # Sequence 002 is lined with parked cars: few curbs show, but some frames must have them.
    assert sum(counts) > 20 and max(counts) < 2000


def _moved(scan: Scan, dx: float, dz: float = 0.0) -> Scan:
    """The scan seen from dx metres further forward (the same world points, the pose moved by dx)."""
    pose = np.eye(4)
    pose[0, 3] = dx
    xyz = scan.xyz - np.array([dx, 0.0, 0.0], np.float32) + np.array([0, 0, dz], np.float32) * scan.valid[..., None]
    return Scan(xyz, scan.intensity, scan.valid, scan.labels, pose)


def test_sequence_truth_marks_a_curb_other_frames_saw():
    from curbnet.truth import SequenceTruth
    seen = step_scan(0.15)                      # sees the curb at y = 5 m
    flush = _moved(step_scan(0.0), 2.0)         # same street, 2 m on, whose own rule finds no step
    assert curb_truth(flush).sum() == 0
    seq = SequenceTruth()
    for s in (seen, flush):
        seq.add(s)
    marked = seq.mark(flush)
    assert marked.sum() > 20
    y = flush.xyz[..., 1][marked]
    assert np.all(np.abs(y - 5.0) < 0.45)        # only beside the curb the other frame saw
    extra = seq.mark(seen) & ~curb_truth(seen)  # what the other frame adds to the one that saw it
    assert np.all(np.abs(seen.xyz[..., 1][extra] - 5.0) < 0.45)
    # A frame whose points lie 1 m above the gathered curb (a bridge over it) gets nothing from it.
    above = _moved(step_scan(0.0), 2.0, dz=1.0)
    assert seq.mark(above).sum() == 0


def test_sequence_truth_up_to_a_frame_holds_only_what_earlier_frames_saw():
    from curbnet.truth import SequenceTruth
    flush = _moved(step_scan(0.0), 2.0)         # sees no step of its own
    seen = step_scan(0.15)                      # a later frame that sees the curb
    seq = SequenceTruth()
    for s in (flush, seen):
        seq.add(s)
    assert seq.mark(flush).sum() > 20                       # the whole sequence's truth
    assert seq.mark(flush, upto=1).sum() == 0               # causal: nothing had been seen yet
    assert np.array_equal(seq.mark(flush, upto=2), seq.mark(flush))
    assert np.array_equal(seq.mark(seen, upto=0), curb_truth(seen))
