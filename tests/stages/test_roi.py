import numpy as np

from curbnet.classes import BUILDINGS, CAR, GROUND, ROAD, SIDEWALK
from curbnet.stages.roi import RoiConfig, road_rows, roi_mask, split_on_off


def test_roi_box_and_min_range():
    xyz = np.array([[[0.0, 0, -1.8], [10, 0, -1.8], [31, 0, -1.8], [0, -29, -1.8], [1.0, 0.5, -1.8], [5, 5, 4.0]]],
                   dtype=np.float32)
    valid = np.ones((1, 6), bool)
    valid[0, 0] = False
    got = roi_mask(xyz, valid, RoiConfig())
    assert got.tolist() == [[False, True, False, True, False, False]]


def test_split_on_off_and_rows():
    labels = np.array([[0, BUILDINGS, CAR], [ROAD, SIDEWALK, GROUND], [ROAD, 0, CAR]], np.uint8)
    roi = np.ones((3, 3), bool)
    roi[2, 2] = False
    on, off = split_on_off(labels, roi)
    assert on.tolist() == [[False] * 3, [True] * 3, [True, False, False]]
    assert off.tolist() == [[False, True, True], [False] * 3, [False] * 3]
    assert road_rows(on) == slice(1, 3)
    assert road_rows(np.zeros((4, 5), bool)) == slice(0, 0)


def test_fast_masks_match_the_plain_formulas():
    rng = np.random.default_rng(0)
    xyz = rng.uniform(-40, 40, (8, 50, 3)).astype(np.float32)
    xyz[..., 2] = rng.uniform(-7, 5, (8, 50))
    valid = rng.random((8, 50)) < 0.9
    cfg = RoiConfig()
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    plain = (valid & (x >= cfg.x_min) & (x <= cfg.x_max) & (y >= cfg.y_min) & (y <= cfg.y_max)
             & (z >= cfg.z_min) & (z <= cfg.z_max) & (x * x + y * y >= cfg.min_range ** 2))
    got = roi_mask(xyz, valid, cfg)
    assert got.any() and np.array_equal(got, plain)
    from curbnet.classes import ON_ROAD_IDS
    labels = rng.integers(0, 256, (8, 50)).astype(np.uint8)    # every id, also beyond the 13 classes
    on, off = split_on_off(labels, valid)
    assert np.array_equal(on, valid & np.isin(labels, ON_ROAD_IDS))
    assert np.array_equal(off, valid & ~np.isin(labels, ON_ROAD_IDS) & (labels != 0))


def test_class_mask_drivable_cells_and_cell_points_match_numpy():
    from curbnet.classes import DRIVABLE_IDS
    from curbnet.stages.roi import cell_points, class_mask, drivable_cells
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 256, (6, 40)).astype(np.uint8)
    roi = rng.random((6, 40)) < 0.7
    for ids in (DRIVABLE_IDS, (GROUND,), (CAR, BUILDINGS, 2), (GROUND, SIDEWALK), (CAR, BUILDINGS, 2, 9)):   # consecutive, two / three / four scattered ids
        assert np.array_equal(class_mask(labels, ids), np.isin(labels, ids))
    assert np.array_equal(drivable_cells(labels, roi), roi & np.isin(labels, DRIVABLE_IDS))
    xyz = rng.normal(size=(6, 40, 3)).astype(np.float32)
    assert np.array_equal(cell_points(xyz, roi), xyz[roi])


def test_roi_kernel_matches_the_numpy_box_test():
    # The compiled pass gives what the NumPy comparisons gave (float32, box values rounded to
    # float32), including points exactly on the box and NaN returns.
    from curbnet.stages.roi import roi_mask
    cfg = RoiConfig()
    rng = np.random.default_rng(4)
    xyz = rng.uniform(-60, 60, (32, 200, 3)).astype(np.float32)
    xyz[..., 2] = rng.uniform(-4, 2, (32, 200))
    xyz[0, :6] = [[cfg.x_min, 0, 0], [cfg.x_max, 0, 0], [5, cfg.y_min, 0], [5, cfg.y_max, 0], [5, 0, cfg.z_min],
                  [5, 0, cfg.z_max]]
    xyz[1, 0] = [cfg.min_range, 0, 0]
    xyz[1, 1, 0] = np.nan
    valid = rng.random((32, 200)) < 0.9
    x, y, z = (xyz[..., k] for k in range(3))
    want = ((x >= cfg.x_min) & (x <= cfg.x_max) & (y >= cfg.y_min) & (y <= cfg.y_max) & (z >= cfg.z_min)
            & (z <= cfg.z_max) & valid & (x * x + y * y >= cfg.min_range ** 2))
    assert np.array_equal(roi_mask(xyz, valid, cfg), want) and want.any() and not want.all()
    from curbnet.worker import second_thread
    assert np.array_equal(roi_mask(xyz, valid, cfg, second_thread()), want)   # in two halves: the same
    assert np.array_equal(roi_mask(xyz[:1], valid[:1], cfg, second_thread()), want[:1])   # one row
