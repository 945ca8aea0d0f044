"""The compiled organizing loops (curbnet.organize_kernels) against the plain NumPy code they
replaced: the same cell for every point and the same winner in every cell, on the shared
SemanticKITTI frame, simulated HDL-64E scans, a plain point cloud and random ties."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import isotonic_regression

from helpers import data_root
from curbnet.io import kitti, points, plain
from curbnet.io.points import MAX_SHIFT_COLS, unique_share
from curbnet.organize import Organized, nearest_per_cell, place_points


def numpy_nearest_per_cell(cell, rng, ok):
    """The lexsort version: by cell, then range, stable (ties by input order)."""
    idx = np.flatnonzero(ok)
    order = idx[np.lexsort((rng[idx], cell[idx]))]
    first = np.ones(order.size, dtype=bool)
    first[1:] = cell[order][1:] != cell[order][:-1]
    return order[first], np.diff(np.flatnonzero(np.append(first, True)))


def numpy_place_points(xyz, intensity, cell, ok, shape, sensor_to_world):
    """place_points before its loops were compiled."""
    height, width = shape
    rng = np.linalg.norm(xyz, axis=1)
    winners, counts = numpy_nearest_per_cell(cell, rng, ok)
    valid = np.zeros(height * width, dtype=bool)
    valid[cell[winners]] = True
    winner = np.zeros(height * width, dtype=np.int64)
    winner[cell[winners]] = winners
    img = np.zeros((height * width, 3), dtype=np.float32)
    img[cell[winners]] = xyz[winners]
    inten = np.zeros(height * width, dtype=np.float32)
    inten[cell[winners]] = intensity[winners]
    return Organized(xyz=img.reshape(height, width, 3), intensity=inten.reshape(height, width),
                     valid=valid.reshape(height, width), winner=winner.reshape(height, width),
                     point_cell=np.where(ok, cell, 0).astype(np.int64), point_has_cell=ok,
                     unique_share=int((counts == 1).sum()) / max(int(ok.sum()), 1), sensor_to_world=sensor_to_world)


def numpy_sweep_columns(azimuth_deg, row, ok, width, scan_order=True, max_shift=MAX_SHIFT_COLS):
    """sweep_columns before its row unwrapping was compiled."""
    col = np.zeros(row.shape[0], dtype=np.int64)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return col
    u = np.mod(180.0 - azimuth_deg[idx].astype(np.float64), 360.0) * (width / 360.0)
    r = row[idx]
    order = np.lexsort((np.arange(idx.size) if scan_order else u, r))
    idx, u, r = idx[order], u[order], r[order]
    same = r[1:] == r[:-1]
    start = np.flatnonzero(np.r_[True, ~same])
    if scan_order:
        d = np.diff(u)
        jump = np.where(same & (d > width / 2), -width, np.where(same & (d < -width / 2), width, 0)).astype(np.float64)
        cum = np.cumsum(np.r_[0.0, jump])
        u = u + cum - np.repeat(cum[start], np.diff(np.r_[start, u.size]))
        steps = np.diff(u)[same]
        spin = -1.0 if steps.size and np.median(steps) < 0 else 1.0
    else:
        spin = 1.0
    v = spin * (u - 0.5)
    i = np.arange(u.size) - np.repeat(start, np.diff(np.r_[start, u.size]))
    big = 4.0 * (width + u.size)
    fit = isotonic_regression(v - i + r * big).x - r * big
    c = spin * (np.round(fit) + i)
    own = np.floor(u)
    c = np.where(np.abs(c - (u - 0.5)) <= max_shift, c, own)
    col[idx] = np.mod(c, width).astype(np.int64)
    return col


def _same_scans(a, b):
    for key in ("xyz", "intensity", "valid", "labels", "point_cell", "point_has_cell"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert x.dtype == y.dtype and np.array_equal(x, y), key


def _both(monkeypatch, read):
    """read() with the compiled loops, then with the NumPy ones patched in where the readers call them."""
    new = read()
    calls = []

    def counted(f):
        return lambda *a, **k: calls.append(f.__name__) or f(*a, **k)
    with monkeypatch.context() as m:
        m.setattr(points, "place_points", counted(numpy_place_points))
        for mod in (kitti, plain):
            m.setattr(mod, "sweep_columns", counted(numpy_sweep_columns))
        old = read()
    assert sorted(set(calls)) == ["numpy_place_points", "numpy_sweep_columns"]   # the old code did run
    return new, old


def test_nearest_per_cell_on_random_ties():
    rng = np.random.default_rng(3)
    for n, cells in ((1, 1), (50, 5), (20000, 700), (20000, 30000)):
        cell = rng.integers(0, cells, n).astype(np.int64)
        dist = rng.integers(0, 4, n).astype(np.float32)      # few distinct ranges: many ties
        ok = rng.random(n) > 0.2
        got, want = nearest_per_cell(cell, dist, ok), numpy_nearest_per_cell(cell, dist, ok)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
    for dtype in (np.float32, np.float64):                   # KITTI float32, PandaSet float64 points
        n = 30000
        xyz = rng.integers(-3, 4, (n, 3)).astype(dtype)      # many equal ranges
        cell, ok, inten = rng.integers(0, 64 * 100, n), rng.random(n) > 0.1, rng.random(n).astype(np.float32)
        got, want = place_points(xyz, inten, cell, ok, (64, 100), np.eye(4)), numpy_place_points(xyz, inten, cell, ok, (64, 100), np.eye(4))
        for key in ("xyz", "intensity", "valid", "winner", "point_cell", "unique_share"):
            assert np.array_equal(getattr(got, key), getattr(want, key)), key
    with pytest.raises(ValueError, match="outside"):
        place_points(xyz, inten, np.full(n, 64 * 100), ok, (64, 100), np.eye(4))
    empty = nearest_per_cell(np.zeros(3, np.int64), np.zeros(3), np.zeros(3, bool))
    assert empty[0].size == empty[1].size == 0


def test_the_shared_kitti_frame_is_organized_as_before(monkeypatch):
    root = data_root() / "semantickitti"
    if not (root / "000000.bin").is_file():
        pytest.skip(f"SemanticKITTI frame not found at {root}")
    new, old = _both(monkeypatch, lambda: kitti.read_kitti(root / "000000.bin", root / "000000.label"))
    _same_scans(new, old)
    assert unique_share(new) >= 0.97


def test_simulated_hdl64_scans_are_organized_as_before(monkeypatch, tmp_path):
    from curbnet.sim import write_kitti_sequence
    for scenario, seed in (("intersection", 7), ("parked-cars", 8)):
        seq = write_kitti_sequence(tmp_path / scenario, scenario, 2, seed)
        for f in sorted((seq / "velodyne").glob("*.bin")):
            new, old = _both(monkeypatch, lambda: kitti.read_kitti(f, seq / "labels" / f"{f.stem}.label"))
            _same_scans(new, old)
            assert unique_share(new) >= 0.97


def test_a_plain_cloud_is_organized_as_before(monkeypatch):
    from test_kitti import HDL64, hdl64_points
    pts, _ = hdl64_points()
    pts = pts[np.random.default_rng(1).permutation(len(pts))]  # a cloud in no particular order
    cloud = {"xyz": pts[:, :3], "intensity": pts[:, 3]}
    new, old = _both(monkeypatch, lambda: plain.organize_cloud(cloud, HDL64)[0])
    _same_scans(new, old)


def test_cells_to_points_matches_the_numpy_gather():
    # Scan.to_points of an (H, W) array runs the compiled gather; (H, W, k) arrays the NumPy one:
    # both give every placed point its cell's value and the others `fill`, for bool, int and float.
    from curbnet.scan import Scan
    rng = np.random.default_rng(12)
    h, w, n = 4, 30, 500
    xyz = rng.normal(size=(h, w, 3)).astype(np.float32)
    cell = rng.integers(0, h * w, n)
    has = rng.random(n) < 0.8
    cell[~has] = 10 ** 9                        # never read where a point has no cell
    scan = Scan(xyz=xyz, intensity=np.zeros((h, w), np.float32), valid=np.ones((h, w), bool),
                point_cell=np.where(has, cell, 0), point_has_cell=has)
    scan.point_cell[~has] = 10 ** 9
    for per_cell, fill in ((rng.random((h, w)) < 0.3, False), (rng.integers(0, 9, (h, w)).astype(np.uint8), 255),
                           (rng.normal(size=(h, w)), np.nan)):
        got = scan.to_points(per_cell, fill=fill)
        want = np.full(n, fill, dtype=per_cell.dtype)
        want[has] = per_cell.reshape(-1)[cell[has]]
        assert got.dtype == per_cell.dtype and np.array_equal(got, want, equal_nan=True)
    stacked = scan.to_points(np.stack([per_cell, per_cell], axis=-1), fill=np.nan)   # (H, W, 2): NumPy's path
    assert stacked.shape == (n, 2) and np.array_equal(stacked[:, 0], got, equal_nan=True)
