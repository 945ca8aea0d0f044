"""Sensor profiles: beams, elevation table, columns, mounting height, intensity unit (see profile.py).

Shipped: `pandar64` (Hesai Pandar64, PandaSet) and `hdl64` (Velodyne HDL-64E, KITTI). A profile
is given by name or as a small YAML file (`load_profile`), or found from data (`estimate_profile`).
"""
from .estimate import estimate_profile, mount_height
from .profile import (SHIPPED, SensorProfile, SimEffects, azimuth_to_column, column_azimuth_deg, load_profile,
                      profile_from_dict)

__all__ = ["SHIPPED", "SensorProfile", "SimEffects", "azimuth_to_column", "column_azimuth_deg", "estimate_profile",
           "load_profile", "mount_height", "profile_from_dict"]
