import numpy as np

from curbnet.stages.segments import SegmentConfig, curb_segments, on_fit


def test_a_corner_is_one_polyline_and_loners_are_dropped():
    rng = np.random.default_rng(0)
    xa, yb = np.arange(10.0, 20.0, 0.7), np.arange(8.5, 16.0, 0.7)
    a = np.column_stack([xa, np.full(xa.size, 8.0)])                            # along x, then
    b = np.column_stack([np.full(yb.size, 20.0), yb])                           # turning 90 deg
    alone = np.array([[-15.0, -3.0], [-15.5, -3.2]])
    xy = np.concatenate([a, b, alone])
    xy = xy + rng.normal(0, 0.02, xy.shape)
    segs = curb_segments(xy, SegmentConfig())
    assert len(segs) == 1
    s = segs[0]
    assert s.shape[1] == 2 and len(s) >= 8
    ends = {tuple(np.round(s[0])), tuple(np.round(s[-1]))}
    assert any(abs(e[0] - 10) < 1.5 and abs(e[1] - 8) < 1 for e in ends)       # one end at the start of a
    assert any(abs(e[0] - 20) < 1 and abs(e[1] - 15.5) < 1.5 for e in ends)     # the other at the end of b
    step = np.linalg.norm(np.diff(s, axis=0), axis=1)
    assert step.max() < 2.0                                                     # ordered along the curb
    assert curb_segments(xy, SegmentConfig(enabled=False)) == []


def test_on_fit_claims_points_near_a_fit_inside_its_support():
    xy = np.array([[0.0, 5.0], [10.0, 5.1], [30.0, 5.0], [5.0, 7.0]])
    got = on_fit(xy, np.array([0.0, 0.0, 5.0]), np.array([-2.0, 12.0]), 0.3)
    assert got.tolist() == [True, True, False, False]
    assert not on_fit(xy, np.full(3, np.nan), np.array([0.0, 1.0]), 0.3).any()


def test_compiled_components_and_chain_equal_scipy_and_numpy():
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from curbnet.stages.segments import _chain, _chain_numpy, _components
    rng = np.random.default_rng(3)
    for p, e in ((1, 0), (7, 0), (40, 25), (300, 400), (300, 2000)):
        pairs = np.sort(rng.integers(0, p, (e, 2)), axis=1).astype(np.int64)
        pairs = pairs[pairs[:, 0] < pairs[:, 1]]
        want_n, want = connected_components(coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(p, p)),
                                            directed=False)
        got_n, got = _components(pairs.reshape(-1, 2), p)
        assert got_n == want_n and np.array_equal(got, want)
    for n in (1, 2, 9, 120):
        pts = rng.uniform(-20, 20, (n, 2))
        pts[n // 2:n // 2 + 2] = pts[0]                        # equal distances: the first wins, as np.argmin
        assert np.array_equal(_chain(pts), _chain_numpy(pts))
