"""The road's world -> (s, d) grid: its nearest-vertex search against scipy's KD-tree."""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from curbnet.sim.road import CELL_M, build_centreline, nearest_vertex


@pytest.mark.parametrize("pieces", [
    [(120.0, 0.0)],                                        # straight: many near-equidistant vertices
    [(40.0, 0.0), (60.0, 1 / 30.0), (40.0, 0.0)],          # the tightest bend the scenarios draw
    [(30.0, 0.0), (50.0, 1 / 60.0), (50.0, -1 / 60.0), (30.0, 0.0)],   # an S
])
def test_nearest_vertex_equals_the_kd_tree(pieces):
    road = build_centreline(pieces, heading0=0.3)
    lo, hi = road.xy.min(axis=0) - 60.0, road.xy.max(axis=0) + 60.0
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], CELL_M), np.arange(lo[1], hi[1], CELL_M))
    pts = np.stack([gx.ravel(), gy.ravel()], axis=-1)       # grid order, as build_grid asks
    rng = np.random.default_rng(0)
    scattered = rng.uniform(lo, hi, (5000, 2))               # no warm start from a neighbour
    for q in (pts, scattered):
        _, want = cKDTree(road.xy).query(q)
        got = nearest_vertex(q, road.xy)
        assert np.array_equal(got, want)
