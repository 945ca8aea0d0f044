"""A sensor profile found from the data: elevation table, columns, mounting height, intensity unit.

For a sensor without a shipped profile: give its points with a ring (laser) index, and the
profile follows from them, as the PandaSet mounting follows from its rays (curbnet.organize).
"""
from __future__ import annotations

import numpy as np

from ..errors import CurbnetInputError
from .profile import SensorProfile

COLUMN_SLACK = 1.03     # columns per ring: this much above the fullest ring's point count...
COLUMN_MULTIPLE = 32    # ...rounded up to a multiple of this (the CNN halves the width 4 times)
INTENSITY_UNITS = (1.0, 255.0, 65535.0)  # raw intensity ranges told apart by their maximum


def mount_height(xyz: np.ndarray, min_range_m: float = 3.0, max_range_m: float = 15.0, bin_m: float = 0.02) -> float:
    """Metres from the optical centre down to the road: the densest height level 3-15 m around.

    xyz : (N, 3) metres, sensor frame (z up). Near the car the road is the largest flat surface,
    so the height histogram (2 cm bins) of the returns there peaks at it.
    """
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    z = xyz[(r > min_range_m) & (r < max_range_m) & np.isfinite(xyz).all(1), 2]   # (M,) metres
    z = z[z < 0]
    if z.size < 100:
        raise CurbnetInputError("sensor profile", f"only {z.size} returns below the sensor 3-15 m around: cannot find the road")
    counts, edges = np.histogram(z, bins=np.arange(z.min(), 0.0 + bin_m, bin_m))
    k = int(np.argmax(counts))
    return float(-(edges[k] + edges[k + 1]) / 2)


def intensity_max(raw: np.ndarray) -> float:
    """The intensity unit's full scale (1, 255 or 65535), the smallest that holds every value."""
    top = float(np.nanmax(raw)) if np.size(raw) else 0.0
    for unit in INTENSITY_UNITS:
        if top <= unit:
            return unit
    raise CurbnetInputError("sensor profile", f"intensity up to {top:g}: not a unit curbnet knows (0..1, 0..255, 0..65535)")


def estimate_profile(xyz: np.ndarray, ring: np.ndarray, intensity: np.ndarray | None = None,
                     name: str = "estimated") -> SensorProfile:
    """A profile from points with a ring index.

    xyz : (N, 3) metres, sensor frame; ring : (N,) int laser index (any numbering);
    intensity : (N,) raw values or None (unit 0..1 assumed).
    Rows are the rings ordered by median elevation, highest first; columns leave the fullest ring
    3 % spare cells.
    """
    ok = np.isfinite(xyz).all(1)
    rings, inv, counts = np.unique(ring[ok], return_inverse=True, return_counts=True)
    if rings.size < 2:
        raise CurbnetInputError("sensor profile", f"{rings.size} ring(s) in the data: need at least 2")
    el = np.degrees(np.arctan2(xyz[ok, 2], np.hypot(xyz[ok, 0], xyz[ok, 1])))     # (M,) deg
    order = np.argsort(inv, kind="stable")
    med = np.array([np.median(c) for c in np.split(el[order], np.cumsum(counts)[:-1])])
    table = np.sort(med)[::-1]
    table = table - np.arange(table.size) * 1e-6   # equal medians (duplicated rings) stay strictly ordered
    cols = int(np.ceil(counts.max() * COLUMN_SLACK / COLUMN_MULTIPLE) * COLUMN_MULTIPLE)
    prof = SensorProfile(name=name, beams=int(rings.size), elevation_deg=tuple(float(round(v, 4)) for v in table),
                         columns=max(cols, COLUMN_MULTIPLE), mount_height_m=round(mount_height(xyz[ok]), 3),
                         intensity_max=1.0 if intensity is None else intensity_max(intensity[ok]),
                         description="estimated from data (curbnet.sensors.estimate)")
    prof.check()
    return prof
