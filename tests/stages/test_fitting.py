import numpy as np

from curbnet.stages.fitting import FitConfig, ransac_quadratic


def _points(a=0.004, b=0.05, c=5.0, n=300, outliers=150, seed=1):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-25, 25, n)
    y = a * x ** 2 + b * x + c + rng.normal(0, 0.03, n)
    ox, oy = rng.uniform(-25, 25, outliers), rng.uniform(2, 14, outliers)
    return np.column_stack([np.r_[x, ox], np.r_[y, oy]]), n


def test_recovers_quadratic_despite_outliers():
    xy, n = _points()
    coef, inl = ransac_quadratic(xy, FitConfig())
    assert np.allclose(coef, [0.004, 0.05, 5.0], atol=[5e-4, 0.01, 0.05])
    assert inl[:n].mean() > 0.9 and inl[n:].mean() < 0.1


def test_deterministic_and_weighted():
    xy, _ = _points()
    a, _ = ransac_quadratic(xy, FitConfig())
    b, _ = ransac_quadratic(xy, FitConfig())
    assert np.array_equal(a, b)
    w = np.ones(len(xy))
    c, _ = ransac_quadratic(xy, FitConfig(), w)
    assert np.allclose(a, c)


def test_rejects_too_few_and_implausible():
    xy, _ = _points(n=10, outliers=0)
    coef, inl = ransac_quadratic(xy, FitConfig())
    assert np.isnan(coef).all() and not inl.any()
    tight = _points(a=0.2, c=0.0, outliers=0)[0]      # radius ~2.5 m: not a road curb
    coef, _ = ransac_quadratic(tight, FitConfig())
    assert np.isnan(coef).all()
    short = np.column_stack([np.linspace(0, 2, 100), np.full(100, 5.0)])   # 2 m long only
    assert np.isnan(ransac_quadratic(short, FitConfig())[0]).all()
    assert np.isnan(ransac_quadratic(np.zeros((0, 2)), FitConfig())[0]).all()


def test_rejects_fits_seen_only_far_behind():
    # A curb seen only 12-26 m behind (often a corner's) says little about the road ahead.
    x = np.linspace(-26, -12, 200)
    xy = np.column_stack([x, 5.0 + 0.001 * x ** 2])
    assert np.isnan(ransac_quadratic(xy, FitConfig())[0]).all()
    assert np.isfinite(ransac_quadratic(xy, FitConfig(max_behind=30.0, max_reach_gap=30.0))[0]).all()


def test_curvature_prior_keeps_a_short_far_stretch_straight():
    rng = np.random.default_rng(3)
    x = rng.uniform(12, 24, 200)
    xy = np.column_stack([x, 5.0 + rng.normal(0, 0.04, x.size)])
    loose, _ = ransac_quadratic(xy, FitConfig(curvature_std=0.0))
    prior, _ = ransac_quadratic(xy, FitConfig())
    assert abs(prior[0]) < abs(loose[0]) and abs(np.polyval(prior, 0.0) - 5.0) < 0.1
