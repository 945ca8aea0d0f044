# Velodyne HDL-64E as KITTI / SemanticKITTI carry it.
name: hdl64
description: Velodyne HDL-64E (KITTI, SemanticKITTI); rows by ring (scan order), columns by order within the ring
beams: 64
# deg, elevation of each ring, highest first: the median ray elevation per ring of the SemanticKITTI
# frame in ../shared/data (KITTI's unit; each HDL-64E is calibrated, lasers differ by ~0.1-0.3 deg
# between units, and a ring's rays spread ~0.4 deg from the origin, the lasers sitting off-centre)
elevation_deg: [2.429, 2.052, 1.784, 1.344, 1.074, 0.673, 0.418, 0.053, -0.289, -0.692, -0.987, -1.311,
  -1.696, -2.023, -2.354, -2.711, -3.009, -3.386, -3.658, -4.022, -4.319, -4.63, -4.963, -5.302, -5.664,
  -5.981, -6.296, -6.574, -6.952, -7.297, -7.513, -7.803, -8.376, -8.889, -9.349, -9.735, -10.193, -10.797,
  -11.301, -11.739, -12.202, -12.644, -13.184, -13.724, -14.272, -14.684, -15.172, -15.55, -16.185,
  -16.708, -17.265, -17.716, -18.218, -18.628, -19.064, -19.618, -20.123, -20.821, -21.29, -21.722,
  -22.143, -22.795, -23.247, -23.751]
# 0.161 deg: a KITTI ring holds up to ~2165 points (every ~0.18 deg, with a half step every ~6.6
# points), so 2240 columns leave every point a cell of its own with ~3 % to spare
columns: 2240
mount_height_m: 1.73     # m, KITTI's recording car
intensity_max: 1.0       # remission 0..1
frame_period_s: 0.1
sim:
  firings: 2165          # points per ring per revolution on KITTI
  azimuth_slip_deg: 0.09 # KITTI's steps: 0.18 deg, then a 0.09 deg half step every ~6.6 points
  slip_period: 6.57
  max_range_m: 120.0
  mount_offset_m: -0.17   # scenarios draw 1.8-2.0 m: 1.63-1.83 m, around KITTI's 1.73 m
  ground_intensity: [0.20, 0.45, 0.31, 0.34]  # SemanticKITTI frame medians: road, (marking: a guess), sidewalk, terrain
  object_gain: 3.0       # rough: KITTI buildings / vegetation read ~0.25-0.35
