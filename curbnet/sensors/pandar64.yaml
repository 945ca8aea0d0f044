# Hesai Pandar64 as PandaSet carries it (curbnet's first sensor).
name: pandar64
description: Hesai Pandar64 (PandaSet); rows by laser and firing time (curbnet.organize), 0.194 deg columns
beams: 64
# deg, nominal elevation of each laser, row 0 = highest beam (Hesai Pandar64 user manual)
elevation_deg: [14.882, 11.032, 8.059, 5.057, 3.04, 2.028, 1.86, 1.688, 1.522, 1.351, 1.184, 1.013, 0.846,
  0.675, 0.508, 0.337, 0.169, 0.0, -0.169, -0.337, -0.508, -0.675, -0.845, -1.013, -1.184,
  -1.351, -1.522, -1.688, -1.86, -2.028, -2.198, -2.365, -2.536, -2.7, -2.873, -3.04, -3.21,
  -3.375, -3.548, -3.712, -3.884, -4.05, -4.221, -4.385, -4.558, -4.72, -4.892, -5.057,
  -5.229, -5.391, -5.565, -5.726, -5.898, -6.061, -7.063, -8.059, -9.06, -9.885, -11.032,
  -12.006, -12.974, -13.93, -18.889, -24.897]
columns: 1856            # 0.194 deg, one firing per column at 10 Hz
mount_height_m: 2.26     # m, PandaSet 002: median road height 4-12 m around the ego (sensors.estimate.mount_height)
intensity_max: 255.0     # PandaSet intensity 0..255
frame_period_s: 0.1
sim:
  firings: 0             # one ray per column centre
  max_range_m: 200.0
  mount_offset_m: 0.0     # the scenarios' 1.8-2.0 m
  ground_intensity: [7.0, 40.0, 11.0, 7.0]  # road, marking, sidewalk, ground: PandaSet 002 medians, paint brighter
  object_gain: 1.0
