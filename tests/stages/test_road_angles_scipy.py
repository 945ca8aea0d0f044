"""road_angles' own toe-finding and circular median give exactly what scipy's find_peaks and
ndimage.median_filter(mode="wrap") gave (they replaced them to keep scipy.signal / scipy.ndimage
out of the detector's imports): on random profiles, plateaus included, and on the beam profiles
of synthetic scans and real PandaSet frames, with the parameters the detector and the baselines use."""
import numpy as np
import pytest
from scipy.ndimage import median_filter
from scipy.signal import find_peaks

from curbnet.classes import DRIVABLE_IDS
from curbnet.stages.road_angles import RoadAnglesConfig, beam_profile, circular_median, toe_peaks
from curbnet.stages.roi import RoiConfig, roi_mask, split_on_off
from synthetic_scan import make_scan

PARAMS = [(0.8, 0.1, 10.0), (0.8, 0.0, 0.0), (0.5, 0.3, 4.0), (0.0, 0.05, 25.0), (0.9, 0.2, 1.5), (-1.0, 0.0, 10.0)]


def _random_profiles(n_profiles: int = 300):
    """Profiles like the beam model's (values in [0, 1], runs of equal sectors) and rougher ones."""
    rng = np.random.default_rng(16)
    for k in range(n_profiles):
        n = int(rng.integers(3, 400))
        kind = k % 4
        if kind == 0:      # continuous noise: no ties
            x = rng.random(n)
        elif kind == 1:    # a few levels: plateaus everywhere, peaks on plateaus of every length
            x = rng.integers(0, 4, n) / 3.0
        elif kind == 2:    # open sectors (1.0) in runs between obstacle sectors, as a beam profile
            x = np.where(rng.random(n) < 0.5, 1.0, np.round(rng.random(n), 2))
            x = np.repeat(x, rng.integers(1, 12, n))[:n]
        else:              # smooth bumps, quantized: wide peaks with flat tops and shoulders
            t = np.arange(n)
            x = np.round(sum(rng.random() * np.exp(-0.5 * ((t - rng.uniform(0, n)) / rng.uniform(2, 30)) ** 2)
                             for _ in range(4)), 1)
        yield np.asarray(x, np.float64)


def _scans():
    yield make_scan()
    yield make_scan(cross_street=(10.0, 22.0))
    yield make_scan(curvature=0.02, cars=((4.0, 8.5, 3.0, 4.8, 1.5), (-9.0, -4.5, -4.8, -3.0, 1.6)))
    yield make_scan(left=7.0, right=-3.5, wall=20.0, noise=0.02, seed=4)
    yield make_scan(cross_street=(-18.0, -8.0), wall=30.0, curb_height=0.08, noise=0.01, seed=5)


def _scan_profiles(scans):
    """Unfiltered beam profiles (median_size 1) of scans, with and without the road cut."""
    for scan in scans:
        roi = roi_mask(scan.xyz, scan.valid, RoiConfig())
        _, off = split_on_off(scan.labels, roi)
        for road_extent in (True, False):
            cfg = RoadAnglesConfig(median_size=1, road_extent=road_extent)
            blocking = off & (scan.xyz[..., 2] >= cfg.min_height)
            yield beam_profile(scan.xyz, blocking, cfg, roi & np.isin(scan.labels, DRIVABLE_IDS))


def _same_peaks(x, height, prominence, width, rel_height=1.0):
    want, props = find_peaks(x, height=height, prominence=prominence, width=width, rel_height=rel_height)
    got, left, right = toe_peaks(x, height, prominence, width, rel_height)
    assert np.array_equal(got, want), (x.tolist(), height, prominence, width)
    assert np.array_equal(left, props["left_ips"]) and np.array_equal(right, props["right_ips"])
    return len(want)


def test_toe_peaks_match_find_peaks_on_random_profiles():
    found = 0
    for x in _random_profiles():
        for height, prominence, width in PARAMS:
            found += _same_peaks(x, height, prominence, width)
        found += _same_peaks(x, 0.2, 0.1, 3.0, rel_height=0.5)
        found += _same_peaks(np.concatenate([x, x, x]), 0.8, 0.1, 10.0)   # tiled, as road_angles calls it
    assert found > 1000   # the comparison saw peaks, not just empty results


def test_toe_peaks_edge_cases():
    for x in ([], [1.0], [0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 0.0],
              [0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5], [0.5, 1.0, 0.2, 1.0, 0.5]):
        for height, prominence, width in PARAMS:
            _same_peaks(np.asarray(x, np.float64), height, prominence, width)


def _check_scan_profiles(scans) -> int:
    found = 0
    for raw in _scan_profiles(scans):
        for size in (1, 3, 5, 7, 4):
            assert np.array_equal(circular_median(raw, size), median_filter(raw, size=size, mode="wrap"))
        prof = circular_median(raw, 5)
        tiled = np.concatenate([prof, prof, prof])
        for height, prominence, width in PARAMS:
            found += _same_peaks(tiled, height, prominence, width)
    return found


def test_toe_peaks_and_median_match_scipy_on_synthetic_scans():
    assert _check_scan_profiles(_scans()) > 20


def test_toe_peaks_and_median_match_scipy_on_pandaset(pandaset_seq):
    # real profiles: ragged, with shoulders, parked cars and a cross street (002 frames 00 and 45)
    assert _check_scan_profiles(pandaset_seq[i] for i in (0, 45)) > 10


@pytest.mark.parametrize("size", [1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 30, 31])
def test_circular_median_matches_median_filter_wrap(size):
    # Every size config validation lets through (median_size >= 1), even ones included
    # (scipy takes the upper middle element, no mean), and windows wider than the profile.
    for x in _random_profiles(60):
        assert np.array_equal(circular_median(x, size), median_filter(x, size=size, mode="wrap")), (size, x.size)
