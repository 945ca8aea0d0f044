"""Stage 3: road directions from off-road points with a beam model and toe-finding.

Beam model: in each 1-degree sector the beam length is the horizontal range of the nearest
obstacle (off-road point), normalized by the beam's reach (`beam_range`); sectors with no
obstacle count as fully open, and (curbnet's addition) a beam also ends where the drivable surface
seen in its sector ends, so open ground beside a road is not a road. After a circular median
filter, toe-finding takes the profile's peaks that stand `min_prominence` above the toes on either
side and are at least `min_sector_deg` wide at them; peak centres closer than `merge_deg` merge
(MATLAB's detectRoadAngles: MinSectorSize 10, SectorMergeThreshold 30).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..config import require, require_non_negative, require_positive


@dataclass
class RoadAnglesConfig:
    sector_deg: float = 1.0        # deg, width of one beam sector
    beam_range: float = 30.0       # m, reach of a beam; obstacles farther away are ignored
    min_height: float = -1.2       # m, sensor frame; lower off-road points (kerb-side grass) do not block
    median_size: int = 5           # sectors, circular median filter on the normalized beam length
    open_fraction: float = 0.8     # normalized beam length at or above which a sector is open
    min_sector_deg: float = 10.0   # deg, narrowest road segment at its toes (MinSectorSize)
    min_prominence: float = 0.1    # normalized length a road peak stands above its toes
    road_extent: bool = True       # a beam also ends where the drivable surface in its sector ends
    road_slack: float = 3.0        # m, added to the farthest road point (sparse far rings)
    merge_deg: float = 30.0        # deg, segment centres closer than this merge (SectorMergeThreshold)
    sideways_deg: float = 0.0      # deg, segments within this of +-90 deg are neither ahead nor behind when the
                                   # tracker counts them for an intersection (count_ahead_behind; 0: only +-90 exactly;
                                   # 15 measured and not kept: it lost a real intersection's pause, docs/results.md)

    def check(self) -> None:
        require(0 < self.sector_deg <= 30 and 360 % self.sector_deg == 0, "road_angles",
                "sector_deg must divide 360")
        require_positive(self, "road_angles", "median_size")
        require_non_negative(self, "road_angles", "min_sector_deg", "min_prominence", "road_slack", "merge_deg")
        require(0 <= self.sideways_deg < 90, "road_angles", f"0 <= sideways_deg < 90 deg, got {self.sideways_deg}")
        require(self.beam_range > 0 and 0 < self.open_fraction <= 1, "road_angles",
                "beam_range > 0 m and 0 < open_fraction <= 1")


def beam_profile(xyz: np.ndarray, blocking: np.ndarray, cfg: RoadAnglesConfig,
                 drivable: np.ndarray | None = None, min_z: float | None = None) -> np.ndarray:
    """(S,) normalized beam length in [0, 1] per sector, sector s spanning [s, s+1) * sector_deg CCW.

    The nearest obstacle of a sector is the nearest of its columns' nearest obstacles, so the
    reduction runs over the (H, W) image's columns first and then over ~W points, not all points.

    Parameters
    ----------
    xyz : (H, W, 3) float32 metres, sensor frame
    blocking : (H, W) bool, off-road cells that block a beam
    drivable : optional (H, W) bool, Road / Road Marking cells; with it a beam also ends where
        the road surface seen in its sector ends, so open ground, plazas and sidewalks (on-road,
        but not road) do not read as roads in sparse scenes without buildings
    min_z : optional m, sensor frame; blocking cells lower than this do not block (as
        blocking & (z >= min_z), compared in xyz's dtype, but inside the one pass over the image)
    """
    n_sec = int(round(360.0 / cfg.sector_deg))
    have_road = drivable is not None and cfg.road_extent
    xyz = np.ascontiguousarray(xyz, dtype=np.float32)
    near_row, near_r2, far_row, far_r2 = column_extremes(
        xyz, np.ascontiguousarray(blocking, dtype=bool),
        np.ascontiguousarray(drivable, dtype=bool) if have_road else np.zeros((0, 0), bool),
        np.float32(-np.inf if min_z is None else min_z), min_z is not None)
    beam = np.full(n_sec, cfg.beam_range)                                 # (S,) m, open by default
    _into_sectors(beam, xyz, near_row, near_r2, True, cfg, n_sec)
    if have_road:
        reach = np.zeros(n_sec)                                           # (S,) m, farthest road seen
        _into_sectors(reach, xyz, far_row, far_r2, False, cfg, n_sec)
        beam = np.minimum(beam, np.where(reach > 0, reach + cfg.road_slack, 0.0))
    return circular_median(beam / cfg.beam_range, cfg.median_size)


def circular_median(x: np.ndarray, size: int) -> np.ndarray:
    """(S,) running median of the circular profile x (S,) over `size` samples, exactly
    scipy.ndimage.median_filter(x, size=size, mode="wrap") (scipy.ndimage costs ~0.4 s to import).

    Sample i's window is x[i - size//2 .. i + size - 1 - size//2], wrapping (for an even size one
    more sample before i than after); its median is the element of rank size//2 in it, which for an
    even size is the upper of the two middle ones, as in scipy (no mean of the two). One compiled
    pass (`_circular_median`; np.pad and a sliding window view cost ~0.3 ms a frame in calls alone).
    """
    return _circular_median(np.ascontiguousarray(x, dtype=np.float64), int(size))


def circular_median_numpy(x: np.ndarray, size: int) -> np.ndarray:
    """`circular_median` in NumPy, the reference its kernel is tested against."""
    half = size // 2
    padded = np.pad(x, (half, size - 1 - half), mode="wrap")             # (S + size - 1,), wraps again if size > S
    windows = np.lib.stride_tricks.sliding_window_view(padded, size)      # (S, size) view
    return np.partition(windows, half, axis=1)[:, half]


@njit(cache=True, nogil=True)
def _circular_median(x: np.ndarray, size: int) -> np.ndarray:
    """Each wrapped window sorted (np.sort: NaN last, as np.partition), its element of rank size // 2."""
    n = x.shape[0]
    half = size // 2
    out = np.empty(n)
    win = np.empty(size)
    for i in range(n):
        for k in range(size):
            win[k] = x[(i - half + k) % n]
        out[i] = np.sort(win)[half]
    return out


@njit(cache=True, nogil=True)
def column_extremes(xyz: np.ndarray, blocking: np.ndarray, drivable: np.ndarray, min_z: np.float32 = np.float32(0.0),
                    use_min_z: bool = False):
    """Per column, the nearest blocking and the farthest drivable cell, in one pass over the image.

    With r2 = x^2 + y^2 (float32, m^2), as np.argmin / np.argmax over the columns of
    where(blocking, r2, inf) and where(drivable, r2, -inf): the first row of the extreme (a NaN
    counts as the extreme, as in NumPy), and its value (+-inf: none). drivable may be (0, 0): not used.
    With use_min_z, blocking is blocking & (z >= min_z) (float32). Returns near_row, near_r2,
    far_row, far_r2: (W,) each.
    """
    h, w = blocking.shape
    use_far = drivable.shape[0] == h
    near_row, far_row = np.zeros(w, dtype=np.int64), np.zeros(w, dtype=np.int64)
    near_r2 = np.full(w, np.float32(np.inf), dtype=np.float32)
    far_r2 = np.full(w, np.float32(-np.inf), dtype=np.float32)
    near_nan, far_nan = np.zeros(w, dtype=np.bool_), np.zeros(w, dtype=np.bool_)
    for r in range(h):
        for c in range(w):
            b = blocking[r, c] and (not use_min_z or xyz[r, c, 2] >= min_z)
            d = use_far and drivable[r, c]
            if not (b or d):
                continue
            x, y = xyz[r, c, 0], xyz[r, c, 1]
            v = x * x + y * y                                           # float32, as NumPy
            if b and not near_nan[c] and (v < near_r2[c] or v != v):
                near_r2[c], near_row[c], near_nan[c] = v, r, v != v
            if d and not far_nan[c] and (v > far_r2[c] or v != v):
                far_r2[c], far_row[c], far_nan[c] = v, r, v != v
    return near_row, near_r2, far_row, far_r2


def _into_sectors(out, xyz, row, r2, nearest, cfg, n_sec) -> None:
    """Each column's extreme (row (W,), squared range r2 (W,) m^2, +-inf: none) into its sector:
    the smallest range there (nearest) or the largest, as np.minimum.at / np.maximum.at."""
    rc, p = column_points(xyz, row, r2)                                  # (n,) m float64, (n, 3) m float32
    # NumPy's float32 arctan2 over the same strided columns as before (a loop on other strides may round apart).
    az = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360.0                 # (n,) deg CCW from forward, float32
    sector = np.minimum((az / cfg.sector_deg).astype(np.int64), n_sec - 1)
    reduce_at(out, sector, np.minimum(rc, cfg.beam_range), nearest)


@njit(cache=True, nogil=True)
def column_points(xyz: np.ndarray, row: np.ndarray, r2: np.ndarray):
    """The n columns with an extreme (r2 finite), in column order: its horizontal range sqrt(r2)
    (n,) float64 m and its cell's point (n, 3) float32 m (as xyz[row[ok], cols[ok]])."""
    w = r2.shape[0]
    n = 0
    for c in range(w):
        n += np.isfinite(r2[c])
    rc, p = np.empty(n), np.empty((n, 3), dtype=xyz.dtype)
    k = 0
    for c in range(w):
        if np.isfinite(r2[c]):
            rc[k] = math.sqrt(np.float64(r2[c]))
            p[k, 0], p[k, 1], p[k, 2] = xyz[row[c], c, 0], xyz[row[c], c, 1], xyz[row[c], c, 2]
            k += 1
    return rc, p


@njit(cache=True, nogil=True)
def reduce_at(out: np.ndarray, idx: np.ndarray, v: np.ndarray, smallest: bool) -> None:
    """np.minimum.at(out, idx, v) (smallest) or np.maximum.at, in place; v finite."""
    for k in range(idx.shape[0]):
        i = idx[k]
        if smallest:
            if v[k] < out[i]:
                out[i] = v[k]
        elif v[k] > out[i]:
            out[i] = v[k]


def road_angles(xyz: np.ndarray, blocking: np.ndarray, cfg: RoadAnglesConfig,
                drivable: np.ndarray | None = None, min_z: float | None = None) -> np.ndarray:
    """Centre angles (deg, 0-360 CCW from forward) of the road segments, sorted.

    xyz (H, W, 3) metres, sensor frame; blocking (H, W) bool, the off-road cells that block beams;
    drivable (H, W) bool, optional road cells; min_z optional m, lower blocking cells do not
    block (see `beam_profile`).

    Every sector open (no obstacle at all) gives no angles; the caller falls back to 0/180 deg.
    """
    prof = beam_profile(xyz, blocking, cfg, drivable, min_z)              # (S,) in [0, 1]
    n = prof.size
    if np.ptp(prof) < cfg.min_prominence:
        return np.zeros(0)            # all open (or all closed): no direction stands out
    # Toe-finding: peaks of the circular profile, each between two toes (its bases) at least
    # min_prominence below it; a cross street beside the road ahead is its own peak.
    tiled = np.concatenate([prof, prof, prof])
    peaks, _, _ = toe_peaks(tiled, cfg.open_fraction, cfg.min_prominence, cfg.min_sector_deg / cfg.sector_deg)
    keep = (peaks >= n) & (peaks < 2 * n)
    centres = ((peaks[keep] - n) + 0.5) * cfg.sector_deg % 360.0
    return merge_angles(np.sort(centres), cfg.merge_deg)


def toe_peaks(x: np.ndarray, height: float, prominence: float, width: float,
              rel_height: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Peaks of the profile x (N,) at least `height` high, `prominence` above their higher toe and
    `width` samples wide at rel_height x prominence below the top: exactly scipy.signal's
    find_peaks(x, height=height, prominence=prominence, width=width, rel_height=rel_height) (whose
    import, with scipy.stats, costs ~1.5 s a process). A plateau's peak is its middle sample
    (rounded down); a plateau at either end of x is no peak.

    Returns peaks (K,) int64 sample indices, left_ips and right_ips (K,) float64: the interpolated
    samples where each peak's width is measured (find_peaks' properties of the same names).
    """
    return _toe_peaks(np.ascontiguousarray(x, dtype=np.float64), float(height), float(prominence), float(width),
                      float(rel_height))


@njit(cache=True, nogil=True)
def _toe_peaks(x, height, prominence, width, rel_height):
    n = x.shape[0]
    peaks = np.zeros(n, dtype=np.int64)
    left_ips, right_ips = np.zeros(n), np.zeros(n)
    k = 0
    i = 1
    while i < n - 1:   # local maxima, plateaus included (scipy's _local_maxima_1d)
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < n - 1 and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                p = (i + ahead - 1) // 2                                 # the plateau's middle, rounded down
                top = x[p]
                # prominence: top - the higher of the lowest samples on either side before a higher one
                j, left_min, left_base = p, top, p
                while j >= 0 and x[j] <= top:
                    if x[j] < left_min:
                        left_min, left_base = x[j], j
                    j -= 1
                j, right_min, right_base = p, top, p
                while j <= n - 1 and x[j] <= top:
                    if x[j] < right_min:
                        right_min, right_base = x[j], j
                    j += 1
                prom = top - max(left_min, right_min)
                # width at top - rel_height * prom, between the bases, linearly interpolated
                level = top - prom * rel_height
                j = p
                while left_base < j and level < x[j]:
                    j -= 1
                left = float(j)
                if x[j] < level:
                    left += (level - x[j]) / (x[j + 1] - x[j])
                j = p
                while j < right_base and level < x[j]:
                    j += 1
                right = float(j)
                if x[j] < level:
                    right -= (level - x[j]) / (x[j - 1] - x[j])
                if top >= height and prom >= prominence and right - left >= width:
                    peaks[k], left_ips[k], right_ips[k] = p, left, right
                    k += 1
                i = ahead
        i += 1
    return peaks[:k], left_ips[:k], right_ips[:k]


def merge_angles(angles: np.ndarray, merge_deg: float) -> np.ndarray:
    """Merge sorted angles (deg) closer than merge_deg into their circular mean, wrapping at 360."""
    if angles.size < 2:
        return angles
    groups: list[list[float]] = [[angles[0]]]
    for a in angles[1:]:  # a few segments per frame, never per point
        (groups[-1].append(a) if a - groups[-1][-1] < merge_deg else groups.append([a]))
    if len(groups) > 1 and groups[0][0] + 360.0 - groups[-1][-1] < merge_deg:
        groups[0] = groups.pop() + groups[0]
    rad = [np.radians(g) for g in groups]
    return np.sort([np.degrees(np.arctan2(np.sin(g).mean(), np.cos(g).mean())) % 360.0 for g in rad])


def count_ahead_behind(angles: np.ndarray, sideways_deg: float = 0.0) -> tuple[int, int]:
    """Road segments ahead (|angle| < 90 - sideways_deg) and behind (|angle| > 90 + sideways_deg),
    angles (K,) deg CCW from forward; those within sideways_deg of +-90 deg count as neither (a
    driveway or a lot opening beside the ego is no road ahead)."""
    c = np.cos(np.radians(angles))
    lim = max(float(np.sin(np.radians(sideways_deg))), 1e-6)     # cos(90 - d) = sin(d)
    return int((c > lim).sum()), int((c < -lim).sum())


def forward_rear(angles: np.ndarray) -> tuple[float, float]:
    """The road directions nearest forward (0 deg) and nearest rear (180 deg); 0/180 when missing."""
    if angles.size == 0:
        return 0.0, 180.0
    d0 = np.abs((angles + 180.0) % 360.0 - 180.0)       # deg from forward
    d180 = np.abs(angles % 360.0 - 180.0)               # deg from rear
    fwd = float(angles[np.argmin(d0)]) if d0.min() < 60 else 0.0
    rear = float(angles[np.argmin(d180)]) if d180.min() < 60 else 180.0
    return fwd, rear
