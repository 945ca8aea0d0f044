"""The Hesai Pandar64 as curbnet organizes it: 64 rows (highest beam first) by 1856 columns.

The numbers come from the shipped sensor profile (curbnet/sensors/pandar64.yaml); this module
keeps the names other code has always used.
"""
from __future__ import annotations

import numpy as np

from .sensors import load_profile
from .sensors import profile as _profile

PROFILE = load_profile("pandar64")
H: int = PROFILE.beams
W: int = PROFILE.columns
FRAME_PERIOD_S: float = PROFILE.frame_period_s  # 10 Hz spin

# (64,) degrees, nominal elevation of each laser, row 0 = highest beam (Hesai Pandar64 user manual).
ELEVATION_DEG = PROFILE.elevation
assert ELEVATION_DEG.shape == (H,)


def column_azimuth_deg(width: int = W) -> np.ndarray:
    """(W,) degrees, the azimuth at the centre of each column, counter-clockwise from forward.

    Column 0 looks backwards (azimuth 180 deg) and azimuth decreases with the column index, the
    order in which the clockwise-spinning head sweeps, so forward (0 deg) sits at column W/2.
    """
    return _profile.column_azimuth_deg(width)


def azimuth_to_column(azimuth_deg: np.ndarray, width: int = W) -> np.ndarray:
    """Column index (int64, same shape) of azimuths in degrees, CCW from forward."""
    return _profile.azimuth_to_column(azimuth_deg, width)
