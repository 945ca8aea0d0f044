"""Face runs: the lowest ring beside a near curb runs along its face instead of crossing it."""
import numpy as np
import pytest

from curbnet.stages.features import FeatureConfig, curb_features
from curbnet.stages.features import face_runs as _face_runs

MOUNT = 2.0                      # m, sensor above the road
TAN = np.tan(np.deg2rad(25.0))   # the ring's depression: it meets the road at R = MOUNT / TAN = 4.29 m


def face_runs(p, road, raised, cfg):
    """The runs of one ring of (N, 3) points."""
    return _face_runs(p.T, np.zeros(p.shape[0], dtype=np.int64), road, raised, cfg)


def ring(face_y=-4.15, face_h=0.14, noise=0.003, seed=0, wobble=0.0, az_hi=-30.0):
    """(N, 3) m points of one ring (azimuth -150..-30 deg, 0.19 deg apart) over a road at z = -MOUNT,
    with a vertical curb face at y = face_y (its top face_h above the road, flat beyond; wobble m:
    the face waves in and out by this much, 1 m apart), and (N,) bool: on the face."""
    az = np.deg2rad(np.arange(-150.0, az_hi, 0.194))
    dx, dy = np.cos(az), np.sin(az)                        # horizontal unit directions
    rho = np.full(az.size, MOUNT / TAN)                    # ground range on the road
    d_face = face_y / dy                                   # horizontal distance to the face plane (dy < 0)
    hit = (d_face > 0) & (d_face < rho) & ((rho - d_face) * TAN <= face_h)
    rho = np.where(hit, d_face + wobble * np.sin(2 * np.pi * d_face * dx), rho)
    top = (d_face > 0) & (d_face < MOUNT / TAN) & ~hit      # over the face: lands on the raised top
    rho = np.where(top, (MOUNT - face_h) / TAN, rho)
    rho = rho + np.random.default_rng(seed).normal(0.0, noise, rho.size)
    p = np.stack([rho * dx, rho * dy, -rho * TAN], axis=1)
    return p, hit


def test_a_ring_running_along_a_low_face_gives_one_run_over_it():
    p, face = ring()
    assert face.sum() > 100 and (MOUNT / TAN - 4.15) * TAN >= 0.05   # a 6.5 cm climb over ~1 m and down
    runs = face_runs(p, ~face, face, FeatureConfig())
    assert runs.shape == (1, 2)
    got = np.zeros(p.shape[0], dtype=bool)
    got[runs[0, 0]:runs[0, 1]] = True
    # The run is the face, but for the few entries at its feet that stand under 1 cm.
    assert (got & ~face).sum() == 0 and (face & ~got).sum() <= 0.1 * face.sum()


def test_a_run_onto_the_raised_top_ends_where_the_face_does():
    # A 10 cm curb 4.0 m out: near broadside the rays clear it and land on its flat top; the ring
    # ends there (azimuth -90 deg), so the run climbs the face and stays up on the top.
    p, face = ring(face_y=-4.0, face_h=0.10, az_hi=-90.0)
    top = np.isclose(np.hypot(p[:, 0], p[:, 1]), (MOUNT - 0.10) / TAN, atol=0.02) & ~face
    assert face.sum() > 20 and top.sum() > 20
    runs = face_runs(p, ~(face | top), face | top, FeatureConfig())
    assert runs.shape == (1, 2)
    got = np.zeros(p.shape[0], dtype=bool)
    got[runs[0, 0]:runs[0, 1]] = True
    assert (got & top).sum() <= 2 and (got & face).sum() >= 0.8 * face.sum()


def test_no_run_on_a_plain_road_a_face_too_low_or_labelled_road():
    cfg = FeatureConfig()
    p, face = ring(face_y=-6.0)                            # the ring crosses nothing
    assert not face.any() and face_runs(p, ~face, face, cfg).shape[0] == 0
    p, face = ring(face_y=-4.25)                           # climbs only 1.8 cm: under height_min
    assert face.any() and face_runs(p, ~face, face, cfg).shape[0] == 0
    p, face = ring()
    no_class = np.zeros_like(face)                         # the face labelled road: no raised class in it
    assert face_runs(p, ~face, no_class, cfg).shape[0] == 0
    assert face_runs(p, ~face, no_class, FeatureConfig(raised_share=0.0)).shape[0] == 1   # no class test
    assert face_runs(p, ~face, None, cfg).shape[0] == 0    # no classes at all (the label-free split): no runs
    off = FeatureConfig(face_runs=False)
    assert face_runs(p, ~face, face, off).shape[0] == 0


def test_a_bent_run_is_not_a_face():
    # A face waving 4 cm in and out is off any line by more than face_tol_m (2 cm), as a ramp's bend
    # would be; with a looser tolerance the same run passes.
    p, face = ring(wobble=0.04)
    assert face_runs(p, ~face, face, FeatureConfig()).shape[0] == 0
    assert face_runs(p, ~face, face, FeatureConfig(face_tol_m=0.05)).shape[0] >= 1


def ring_scan():
    """`ring()` as a two-row scan (row 1 the ring, row 0 empty): points, face mask, (2, W, 3) xyz, and
    (2, W) on-road, drivable (all but the face) and raised (the face) masks."""
    p, face = ring()
    w = p.shape[0]
    xyz = np.zeros((2, w, 3), dtype=np.float32)
    xyz[1] = p
    on = np.zeros((2, w), dtype=bool)
    on[1] = True
    drivable = on.copy()
    drivable[1] = ~face
    raised = np.zeros_like(on)
    raised[1] = face
    return p, face, xyz, on, drivable, raised

@pytest.mark.parametrize("fit", [False, True])
def test_curb_features_mark_face_runs_and_fit_them_when_asked(fit):
    p, face, xyz, on, drivable, raised = ring_scan()
    cfg = FeatureConfig(face_fit=fit, across_rings=False)
    feat = curb_features(xyz, on, cfg, None, raised, drivable)
    assert feat.curb[1][face].mean() >= 0.9
    assert feat.foot[1][face].any() == fit
    # The strip along the face (spread_m, within SPREAD_COLS): the road next to it is curb too, the far road not.
    from scipy.spatial import cKDTree
    d, _ = cKDTree(p[face, :2]).query(p[~face, :2])
    road_curb = feat.curb[1][~face]
    assert road_curb[d <= 0.1].all() and not road_curb[d > 0.5].any()
    without = curb_features(xyz, on, cfg, None, raised, None)  # no split given: no face runs
    assert not without.curb[1][face].any()


def test_a_run_never_reaches_across_rings():
    p, face = ring()
    n = p.shape[0]
    half = int(np.flatnonzero(face).mean())        # the face's middle: rings split there
    line = (np.arange(n) >= half).astype(np.int64)
    whole = _face_runs(p.T, np.zeros(n, dtype=np.int64), ~face, face, FeatureConfig())
    split = _face_runs(p.T, line, ~face, face, FeatureConfig())
    assert whole.shape[0] == 1
    assert all(b <= half or a >= half for a, b in split)


def test_face_raised_finds_the_face_runs_only():
    # A network's raised side (the hybrid's Sidewalk / Ground, split.raised_confidence) gives face runs
    # their class share; the crossings stay as without classes, and without it there is no run.
    p, face, xyz, on, drivable, raised = ring_scan()
    cfg = FeatureConfig(across_rings=False)
    geometric = curb_features(xyz, on, cfg, None, None, drivable)
    assert not geometric.curb[1][face].any()
    net = curb_features(xyz, on, cfg, None, None, drivable, face_raised=raised)
    assert net.curb[1][face].mean() >= 0.9
    assert np.array_equal(net.foot, geometric.foot) and np.array_equal(net.cross_xy, geometric.cross_xy)
    # Classes given as `raised` take precedence: face_raised is then not read.
    both = curb_features(xyz, on, cfg, None, raised, drivable, face_raised=np.zeros_like(on))
    assert np.array_equal(both.curb, curb_features(xyz, on, cfg, None, raised, drivable).curb)


def test_a_face_whose_first_entry_is_called_drivable_starts_a_run_with_face_seed_shift():
    # 0.3 m of the ring hidden before each end of the face: the ring jumps from the road onto it.
    # When the face's first entries are called drivable (a network unsure at its foot), the road
    # before each is one entry only: no run, unless the seed may move across the jump onto the
    # face (002 frame 48, validation).
    p, face = ring()
    ends = np.flatnonzero(face)[[0, -1]]
    keep = np.ones(p.shape[0], dtype=bool)
    keep[ends[0] - 20:ends[0]] = False                     # 20 entries (~0.3 m) hidden at each end
    keep[ends[1] + 1:ends[1] + 21] = False
    p, face = p[keep], face[keep]
    ends = np.flatnonzero(face)[[0, -1]]
    cfg = FeatureConfig()
    for a, b in ((ends[0], ends[0] - 1), (ends[1], ends[1] + 1)):
        assert cfg.face_step_m < np.hypot(*(p[a, :2] - p[b, :2])) <= cfg.face_gap_m
    assert face_runs(p, ~face, face, cfg).shape[0] == 1    # the face's ends off the road: found
    road = ~face
    road[ends] = True                                      # ...called drivable: one road entry each
    assert face_runs(p, road, face, cfg).shape[0] == 0
    runs = face_runs(p, road, face, FeatureConfig(face_seed_shift=True))
    assert runs.shape[0] == 1 and runs[0, 0] >= ends[0] and runs[0, 1] <= ends[1] + 1
    assert runs[0, 1] - runs[0, 0] >= 0.8 * face.sum()
    # Two drivable entries on the face (no jump between them and the face): no seed moves.
    road[ends + [1, -1]] = True
    assert face_runs(p, road, face, FeatureConfig(face_seed_shift=True)).shape[0] == 0
