import numpy as np
import pytest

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
    xy, _ = _points(n=8, outliers=0)                  # below min_inliers (10)
    coef, inl = ransac_quadratic(xy, FitConfig())
    assert np.isnan(coef).all() and not inl.any()
    tight = _points(a=0.2, c=0.0, outliers=0)[0]      # radius ~2.5 m: not a road curb
    coef, _ = ransac_quadratic(tight, FitConfig())
    assert np.isnan(coef).all()
    reach = FitConfig().min_extent                   # m (1.5)
    short = np.column_stack([np.linspace(0, 0.8 * reach, 100), np.full(100, 5.0)])   # 1.2 m long only
    assert np.isnan(ransac_quadratic(short, FitConfig())[0]).all()
    long_enough = np.column_stack([np.linspace(0, 1.1 * reach, 100), np.full(100, 5.0)])
    assert np.isfinite(ransac_quadratic(long_enough, FitConfig())[0]).all()
    light = _points(n=60, outliers=0)[0]
    assert np.isnan(ransac_quadratic(light, FitConfig(min_weight=3.0), np.full(60, 0.01))[0]).all()   # 0.6 crossings
    assert np.isnan(ransac_quadratic(np.zeros((0, 2)), FitConfig())[0]).all()


def test_a_curb_seen_only_behind_gives_a_fit_whose_covariance_says_so():
    # Real streets show curbs 13-28 m behind the car only: the fit is made (the baselines' gates,
    # max_behind = 5 m, refuse it), and its covariance makes the extrapolation ahead uncertain.
    from curbnet.stages.fitting import fit_covariance
    from curbnet.stages.tracking import lateral_std
    from curbnet.baselines.common import baseline_fit
    rng = np.random.default_rng(5)
    x = rng.uniform(-26, -13, 60)
    xy = np.column_stack([x, 5.0 + 0.01 * x + rng.normal(0, 0.03, x.size)])
    coef, inl = ransac_quadratic(xy, FitConfig())
    assert np.isfinite(coef).all() and inl.mean() > 0.9
    assert np.abs(np.polyval(coef, x) - (5.0 + 0.01 * x)).max() < 0.1
    assert np.isnan(ransac_quadratic(xy, baseline_fit())[0]).all()
    cov = fit_covariance(xy, inl, FitConfig())
    sd = lateral_std(cov, np.array([-20.0, 0.0, 20.0]))       # m, on the support, at the ego, ahead
    assert sd[0] < sd[1] < sd[2] and sd[0] < 0.05
    xl = rng.uniform(-25, 25, 60)                               # the same number of points around the ego
    long = np.column_stack([xl, 5.0 + rng.normal(0, 0.03, xl.size)])
    c2, i2 = ransac_quadratic(long, FitConfig())
    assert lateral_std(fit_covariance(long, i2, FitConfig()), np.array([20.0]))[0] < sd[2]


def test_slope_prior_bounds_a_short_stretchs_angle():
    rng = np.random.default_rng(6)
    x = rng.uniform(14, 17, 40)                                 # 3 m, 15 m ahead, tilted by noise
    xy = np.column_stack([x, 5.0 + 0.2 * (x - 15.5) + rng.normal(0, 0.02, x.size)])
    free, _ = ransac_quadratic(xy, FitConfig(slope_std=0.0, curvature_std=0.0005))
    prior, _ = ransac_quadratic(xy, FitConfig(slope_std=0.02, curvature_std=0.0005))
    assert abs(prior[1]) < abs(free[1])


def test_curvature_prior_keeps_a_short_far_stretch_straight():
    rng = np.random.default_rng(3)
    x = rng.uniform(12, 24, 200)
    xy = np.column_stack([x, 5.0 + rng.normal(0, 0.04, x.size)])
    loose, _ = ransac_quadratic(xy, FitConfig(curvature_std=0.0))
    prior, _ = ransac_quadratic(xy, FitConfig())
    assert abs(prior[0]) < abs(loose[0]) and abs(np.polyval(prior, 0.0) - 5.0) < 0.1


@pytest.mark.parametrize("s", [1, 7, 8, 9, 100, 128, 129, 300, 999, 1000, 5000])
def test_hypothesis_scores_match_numpy(s):
    # The compiled scores repeat NumPy's products and its pairwise row sums, to the bit.
    from curbnet.stages.fitting import hypothesis_scores
    rng = np.random.default_rng(s)
    xs, ys = rng.uniform(-30, 30, s), rng.uniform(-8, 8, s)
    ws = rng.uniform(0.01, 1.0, s) / rng.integers(1, 50, s)
    coef = np.column_stack([rng.normal(0, 0.002, 90), rng.normal(0, 0.1, 90), rng.uniform(-8, 8, 90)])
    coef[:10] = np.polyfit(xs, ys, 2) if s > 3 else coef[:10]              # some hypotheses with many inliers
    want = ((np.abs(coef[:, :1] * xs ** 2 + coef[:, 1:2] * xs + coef[:, 2:] - ys) <= 3.0) * ws).sum(axis=1)
    got = hypothesis_scores(coef, xs, ys, ws, 3.0)
    assert np.array_equal(got, want)
    assert (want > 0).any()


def test_curve_band_matches_numpy_polyval():
    # The compiled band around the fits (detector._near_fits) marks what np.polyval on the span's
    # float32 cells marked, to the bit: cells placed on the band's edges, spans cut, one or two curves.
    from curbnet.stages.fitting import curve_band, curve_band_numpy
    from curbnet.worker import second_thread
    rng = np.random.default_rng(21)
    xyz = rng.uniform(-30, 30, (32, 200, 3)).astype(np.float32)
    coefs = [np.array([0.002, -0.05, 4.0]), np.array([-0.001, 0.1, -3.5])]
    x = xyz[..., 0].astype(np.float64)
    for k, (coef, shift) in enumerate(zip(coefs, (0.15, -0.15))):       # cells on the band's edge and inside
        xyz[k::3, ::2, 1] = (np.polyval(coef, x[k::3, ::2]) + shift).astype(np.float32)
        xyz[k::3, 1::4, 1] = (np.polyval(coef, x[k::3, 1::4]) + 0.5 * shift).astype(np.float32)
    on_road = rng.random((32, 200)) < 0.8
    spans = [(np.float32(-20.0), np.float32(25.0)), (np.float32(-30.0), np.float32(5.5))]
    for k in (0, 1, 2):
        got = curve_band(xyz, on_road, coefs[:k], spans[:k], 0.15)
        want = curve_band_numpy(xyz, on_road, coefs[:k], spans[:k], 0.15)
        assert np.array_equal(got, want) and (k == 0 or got.sum() > 50)
        # in two halves of the columns, one on the worker thread: the same bits
        assert np.array_equal(curve_band(xyz, on_road, coefs[:k], spans[:k], 0.15, pool=second_thread()), want)


def test_curve_band_height_bound_matches_numpy_and_drops_a_barrier():
    # With the inliers' height line (detector.fit_band_dz) the compiled band marks what the NumPy
    # one marks, and a stack of cells on the curb line far above the feet (a barrier) is not marked.
    from curbnet.stages.fitting import curve_band, curve_band_numpy, height_line
    rng = np.random.default_rng(23)
    xyz = rng.uniform(-30, 30, (32, 200, 3)).astype(np.float32)
    coef = np.array([0.001, -0.02, 4.0])
    x = xyz[..., 0].astype(np.float64)
    xyz[..., 1] = (np.polyval(coef, x) + rng.uniform(-0.1, 0.1, x.shape)).astype(np.float32)   # all on the band
    line = np.array([-1.8, 0.01])                                          # the feet: z = -1.8 + 0.01 x
    xyz[..., 2] = (line[0] + line[1] * x + rng.uniform(-0.5, 1.0, x.shape)).astype(np.float32)
    on_road = rng.random((32, 200)) < 0.9
    spans = [(np.float32(-30.0), np.float32(30.0))]
    got = curve_band(xyz, on_road, [coef], spans, 0.15, [line], 0.3)
    want = curve_band_numpy(xyz, on_road, [coef], spans, 0.15, [line], 0.3)
    assert np.array_equal(got, want)
    dz = xyz[..., 2].astype(np.float64) - (line[0] + line[1] * x)
    assert got[on_road & (np.abs(dz) < 0.29)].all() and not got[np.abs(dz) > 0.31].any()
    assert np.array_equal(curve_band(xyz, on_road, [coef], spans, 0.15), on_road)   # no bound: every height
    feet_x = np.linspace(-10, 20, 50)
    assert np.allclose(height_line(feet_x, line[0] + line[1] * feet_x), line)
    assert np.allclose(height_line(np.array([3.0]), np.array([-1.7])), [-1.7, 0.0])


def test_design_rows_match_stack():
    # The refit's design matrix filled in place equals np.stack / np.vstack's (fitting._design).
    from curbnet.stages.fitting import _design
    rng = np.random.default_rng(22)
    x, w = rng.uniform(-25, 25, 200), rng.uniform(0.1, 1.0, 200)
    for cfg in (FitConfig(), FitConfig(curvature_std=0.0), FitConfig(curvature_std=0.0, slope_std=0.0)):
        sw = np.sqrt(w) / (0.5 * cfg.max_distance)
        want = np.stack([x * x, x, np.ones_like(x)], axis=1) * sw[:, None]
        for k, std in ((0, cfg.curvature_std), (1, cfg.slope_std)):
            if std > 0:
                row = np.zeros(3)
                row[k] = 1.0 / std
                want = np.vstack([want, row])
        assert np.array_equal(_design(x, w, cfg), want)


def test_an_extra_hypothesis_wins_only_when_it_scores_higher():
    xy, n = _points()
    plain, inl_plain = ransac_quadratic(xy, FitConfig())
    # A worse extra curve changes nothing: the random draws and the winner stay.
    worse, inl_worse = ransac_quadratic(xy, FitConfig(), extra=np.array([[0.0, 0.0, 12.0]]))
    assert np.array_equal(plain, worse) and np.array_equal(inl_plain, inl_worse)
    # With too few hypotheses to find the curve, the true curve given as an extra one wins.
    few = FitConfig(iterations=1, seed=3)
    lost, _ = ransac_quadratic(xy, few)
    found, inl = ransac_quadratic(xy, few, extra=np.array([[0.004, 0.05, 5.0]]))
    assert not np.allclose(lost, [0.004, 0.05, 5.0], atol=[5e-4, 0.01, 0.05])
    assert np.allclose(found, [0.004, 0.05, 5.0], atol=[5e-4, 0.01, 0.05]) and inl[:n].mean() > 0.9


@pytest.mark.parametrize("priors", [(0.001, 0.1), (0.0, 0.0)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_refit_and_covariance_equal_their_design_matrix_references(priors, seed):
    # The normal equations in x / 30 m (one compiled pass) against least squares and pinv(A^T A)
    # over the design matrix itself, on short, long, behind-only and weighted stretches.
    from curbnet.stages.fitting import _refit, _refit_reference, fit_covariance, fit_covariance_reference
    rng = np.random.default_rng(seed)
    cfg = FitConfig(curvature_std=priors[0], slope_std=priors[1])
    for lo, hi, n in ((-30.0, 30.0, 2000), (14.0, 17.0, 40), (-28.0, -13.0, 25), (-2.0, 2.0, 6)):
        x = rng.uniform(lo, hi, n)
        y = 4.0 + 0.02 * x + 0.0005 * x * x + rng.normal(0, 0.03, n)
        w = rng.uniform(0.05, 1.0, n)
        fast, ref = _refit(x, y, w, cfg), _refit_reference(x, y, w, cfg)
        assert np.allclose(fast, ref, rtol=1e-7, atol=1e-9), (lo, hi, fast, ref)
        xy, inl = np.column_stack([x, y]), rng.random(n) < 0.9
        inl[:3] = True
        c_fast, c_ref = fit_covariance(xy, inl, cfg, w), fit_covariance_reference(xy, inl, cfg, w)
        assert np.allclose(c_fast, c_ref, rtol=1e-6, atol=1e-12 * np.abs(c_ref).max())
    # One x without priors: singular normal equations, the least squares' minimum-norm answer.
    one = np.full(5, 3.0)
    assert np.allclose(_refit(one, np.full(5, 2.0), np.ones(5), FitConfig(curvature_std=0, slope_std=0)),
                       _refit_reference(one, np.full(5, 2.0), np.ones(5), FitConfig(curvature_std=0, slope_std=0)))


def test_open_beyond_marks_band_cells_where_the_road_goes_on_past_the_line():
    # stages.fitting.open_beyond: a band cell is open where the point 0.6 m past its fit, away from
    # the ego, lies in a square holding drivable ground (a mouth); not where that is a sidewalk.
    from curbnet.stages.fitting import open_beyond
    x = np.arange(-10.0, 10.0, 0.1, dtype=np.float32)                 # m, every 0.1 m
    xyz = np.zeros((3, x.size, 3), np.float32)
    xyz[..., 0] = x
    xyz[0, :, 1] = -4.0                                                 # the band cells on the right fit y = -4
    xyz[1, :, 1] = -4.7                                                 # 0.7 m past it (away from the ego)...
    xyz[2, :, 1] = 4.0                                                  # and the left fit's band, y = 4
    band = np.zeros(xyz.shape[:2], bool)
    band[0] = band[2] = True
    drivable = np.zeros_like(band)
    mouth = (x > -3.0) & (x < 3.0)
    drivable[1, mouth] = True                                           # ...is road only in the mouth
    fits = [np.array([0.0, 0.0, 4.0]), np.array([0.0, 0.0, -4.0])]
    out = open_beyond(xyz, band, drivable, fits, 0.6)
    inner = (x > -2.7) & (x < 2.7)                                      # clear of the squares at the mouth's ends
    assert out[0, inner].all() and not out[0, (x < -3.5) | (x > 3.5)].any()
    assert not out[2].any() and not out[1].any()                        # the left band: nothing drivable past it
    assert not open_beyond(xyz, band, np.zeros_like(band), fits, 0.6).any()


def test_innermost_kernel_matches_numpy():
    # The compiled innermost (detector's fits, baselines) keeps what np.minimum.at's version kept,
    # to the bit: float32 and float64 points, bins of one point, points on a bin's edge.
    from curbnet.stages.fitting import FitConfig, innermost, innermost_numpy
    rng = np.random.default_rng(31)
    kept = 0
    for trial in range(300):
        n = int(rng.integers(1, 400))
        xy = rng.normal(0, 15, (n, 2)).astype(np.float32 if trial % 2 else np.float64)
        xy[: n // 4, 0] = np.round(xy[: n // 4, 0])                       # on the 1 m bins' edges
        cfg = FitConfig(inner_bin=float(rng.choice([1.0, 2.0, rng.uniform(0.3, 3)])),
                        inner_keep=float(rng.uniform(0.05, 2)))
        got = innermost(xy, cfg)
        assert np.array_equal(got, innermost_numpy(xy, cfg))
        kept += int(got.sum() < n)
    assert kept > 250                                                    # the test drops points
    assert innermost(np.zeros((0, 2)), FitConfig()).shape == (0,)
    assert innermost(np.ones((3, 2)), FitConfig(inner_keep=0)).all()


def test_near_curve_matches_polyval():
    # The compiled inlier test (RANSAC's re-selections) is np.polyval's, to the bit: points on the
    # band's edges, zero and negative x, zero coefficients, NaN points.
    from curbnet.stages.fitting import near_curve
    rng = np.random.default_rng(5)
    edge = 0
    for trial in range(300):
        coef = rng.normal(0, [0.01, 0.2, 5.0]) * (rng.random(3) < 0.8)
        x = rng.uniform(-30, 30, 500)
        x[:20] = 0.0
        y = np.polyval(coef, x) + rng.choice([-0.1, 0.1, 0.0], 500) + rng.normal(0, 0.05, 500) * (rng.random(500) < 0.5)
        y[::97] = np.nan
        want = np.abs(np.polyval(coef, x) - y) <= 0.1
        assert np.array_equal(near_curve(coef, x, y, 0.1), want)
        edge += int((np.abs(np.abs(np.polyval(coef, x) - y) - 0.1) < 1e-12).sum())
    assert edge > 1000                                                   # on the band's edge, both ways
