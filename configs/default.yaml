# curbnet geometric curb detector (curbnet.detector.DetectorConfig): every parameter, with its unit.
# Frames: sensor frame, x forward, y left, z up, metres; angles in degrees CCW from forward.
# ROI: a 60 x 60 m box around the ego, as wide as the 30 m range curb truth is scored on.
# Load with curbnet.config.load(DetectorConfig, path); missing keys keep their defaults.
roi:  # RoiConfig (curbnet.stages.roi)
  x_min: -30.0  # m, sensor frame, behind the ego
  x_max: 30.0  # m, ahead
  y_min: -30.0  # m, right
  y_max: 30.0  # m, left
  z_min: -5.0  # m, below the sensor (road far below on a downhill)
  z_max: 3.0  # m, above the sensor (off-road obstacles for the beam model)
  min_range: 2.0  # m, horizontal; closer returns hit the ego vehicle
ground:  # GroundConfig (curbnet.stages.ground): the label-free split, used when there are no labels (and by the hybrid)
  method: columns  # columns: the per-column ground walk over the range image (patchwork: Patchwork++, measured, not the default)
  min_range: 2.0  # m, horizontal; closer returns (the ego vehicle) are never ground
  max_elevation_deg: 2.0  # deg, sensor frame: rows whose returns mostly look higher are skipped
  sensor_height: 0.0  # m above the road; 0: estimated per scan (the most common lowest near return of a column)
  height_near_m: 10.0  # m, horizontal: the returns the sensor height is estimated from
  init_tol: 0.2  # m, a column's first ground cell lies within this of the estimated road height...
  init_slope: 0.04  # 1, ...plus this per metre of range...
  init_max: 0.4  # m, ...up to this (a column that first sees the road far out)
  max_slope: 0.15  # 1, steepest ground grade followed (the grade is tracked per column)
  slope_tol: 0.04  # 1, change of grade allowed per metre between ground cells...
  max_dev: 0.2  # m, ...up to this much (ground beyond a long occlusion)
  grade_min_dr: 0.3  # m, the grade is measured between ground cells at least this far apart
  flat_tol: 0.03  # m, height noise allowed between neighbouring ground cells...
  flat_max_grade: 1.0  # 1, ...but a link steeper than this (+1 cm) is never flat (the rows up a face)
  foot_m: 0.3  # m, horizontal: an obstacle rising within this of its base stands on it;
  foot_lift: 0.1  # m, its base is ground (weak) only if this close to the ground before it
  obstacle_height: 0.4  # m, a run of steps rising more than this above its base is an obstacle (its foot too)...
  burst_m: 1.0  # m, horizontal: ...if it rises within this of the run's last cell (a wall beyond a gap is not the run's)
  back_tol: 0.1  # m, a cell closer than the previous ground cell by more than this is not ground
  road_step: 0.03  # m, a rise above the ground's line this high ends the ego's road in a column (the road angles' road surface)
  road_under_harmonics: 0  # the virtual cell under the sensor follows the columns' first cells around the ego: a trimmed fit of this many azimuth harmonics (0: off, one plane at the estimated sensor height; 4 measured in curbnet/stages/ground.py)
  face_grade: 0.0  # 1, a link flat from the last cell is not flat when it lies higher above the run's base than this times its distance from it, plus flat_tol (a wall beside the HDL-64E, its rows a few cm apart; 0: off)
  stack_faces: false  # a run of a column's ground cells within foot_m in range but rising over obstacle_height is a face (a wall the walk climbed row by row): all but its lowest are not ground (measured on the HDL-64E tuning streets, failed its look: README)
  first_road_step: 0.03  # m, the same on a column's first link, from the virtual cell under the sensor (placed 3-15 cm too low past a crown: 002 frames 00-47; 0.2 keeps more road and more sidewalk, see curbnet/stages/ground.py)
split:  # SplitConfig (curbnet.stages.roi): how the hybrid's CNN refines the ground model's split
  veto_confidence: 0.3  # 1, class probability above which an off-road class takes back weak ground (0.8 / 0.5 / 0.3 compared on validation only: 002 frames 45-49, sim seeds 50000-50003 of the train variation; 0.3 best on each)
  sidewalk_confidence: 0.6  # 1, Sidewalk / Ground probability above which ground is not drivable (road angles)
  road_confidence: 0.0  # 1, Road probability at or above which a cell is surely road: a step with it on both sides is no curb (0: off)
  road_share: 0.5  # 1, ...both side windows hold at least this share of sure road
  raised_confidence: 0.0  # 1, Sidewalk / Ground probability at or above which a cell is the raised side of the faces a ring runs along (features.face_runs, which without classes are not searched; the ring and column crossings keep their geometric tests; 0: off)
road_angles:  # RoadAnglesConfig (curbnet.stages.road_angles)
  sector_deg: 1.0  # deg, width of one beam sector
  beam_range: 30.0  # m, reach of a beam; obstacles farther away are ignored
  min_height: -1.2  # m, sensor frame; lower off-road points (kerb-side grass) do not block
  median_size: 5  # sectors, circular median filter on the normalized beam length
  open_fraction: 0.8  # normalized beam length at or above which a sector is open
  min_sector_deg: 10.0  # deg, narrowest road segment at its toes (MinSectorSize)
  min_prominence: 0.1  # normalized length a road peak stands above its toes
  road_extent: true  # a beam also ends where the drivable surface in its sector ends
  road_slack: 3.0  # m, added to the farthest road point (sparse far rings)
  merge_deg: 30.0  # deg, segment centres closer than this merge (SectorMergeThreshold)
  sideways_deg: 0.0  # deg, segments within this of +-90 deg are neither ahead nor behind when the tracker counts them for an intersection (0: only +-90 exactly; 15 measured and not kept)
features:  # FeatureConfig (curbnet.stages.features.config)
  side_near: 0.1  # m, height windows start this far from the point...
  side_far: 2.4  # m, ...and end this far, on each side
  min_side_points: 2  # points needed in each height window
  height_min: 0.05  # m, |mean height after - before|, lower limit (a curb)
  height_max: 0.4  # m, upper limit (taller is a wall or a car)
  height_min_per_m: 0.004  # m per m of range beyond height_min_from, added to height_min (far rings are sparse and noisy: road crown, cross-slope and ring noise pass a fixed 5 cm test)
  height_min_from: 10.0  # m, range where the extra lower limit starts
  band_m: 0.1  # m, cells within this arc of a height-step peak are curb (0.15 until 2026-12-18)
  window_m: 0.3  # m, half window for smoothness and height deviation
  smoothness_min: 0.0  # 1, LOAM curvature lower limit (edge points are high)
  height_std_min: 0.0  # m, std of z over +-window_m, lower limit
  continuity_k: 2.0  # 1, ring gap < k * r * dtheta * columns apart (Wang 2021: 2)
  continuity_slack: 0.05  # m, added to the ring gap limit (range noise)
  column_gap_max: 1.5  # m, largest gap between adjacent rings in one column
  step_min: 0.05  # m, a run of ring gaps with net |dz| in [step_min, step_max]...
  step_max: 0.4  # m
  jump_max: 4.0  # m, ...and at most this long is a curb step, not an occlusion
  clean_windows: false  # true: side windows may hold no occlusion gap (fewer false steps at cars)
  band_at_foot: true  # the band_m band is centred on each crossing's foot (else its peak)
  max_window_points: 96  # points, +-window_m windows are cut to this many (near the sensor)
  agree_m: 2.0  # m, crossings (feet, XY) this close are a crossing's neighbours (agreement.py; 0: off)
  agree_min: 3  # crossings, at least this many neighbours, itself included...
  agree_other: 1  # ...of them at least this many on other rings / columns...
  agree_tol: 0.15  # m, ...lying on a line: smaller principal std at most this...
  agree_extent: 0.3  # m, ...larger principal std at least this
  agree_tol_per_m: 0.01  # m per m of range beyond agree_tol_from, added to agree_tol (far feet scatter: a column's foot lies anywhere in a ring gap; 002 frames 45-49: their curb at 27-30 m had a smaller std of 0.24-0.33 m)
  agree_tol_from: 10.0  # m, range where the extra line tolerance starts
  across_rings: true  # also search along columns (curbs the rings run parallel to)
  column_height_min: 0.0  # m, without classes (the ground model's split) the column search's height_min (0: height_min, the default): no class test guards the columns then, and a crown or cross-slope along a sideways column passes 5 cm. 0.09 raised no-label F1 on real streets (002 00-44 0.366 -> 0.491, SemanticKITTI 0.223 -> 0.267) and lost it on simulated parked cars (unseen parked-driveways 0.670 -> 0.633): an option, not the default (curbnet/stages/features/__init__.py)
  back_edge_m: 12.0  # m, without classes (the ground model's split) a step on the raised side of the next step on its road side, side_far to this far along the same ring or column, is no curb: the ego road's curb is the first step up from the road, a sidewalk's back edge to a verge beyond it is not; a median's far side steps down first, so the curb beyond it stays (height_step.beyond_raised; dropped after the line agreement; 0: off)
  column_rise_ratio: 0.75  # 1, without classes (the ground model's split) a column's raised side window may climb, by its own slope beyond the road's grade over its length, at most this x the step: a ramp or a grade change reads as a step above the road line but keeps climbing, a curb's raised side is nearly level (road_line.raised_climbs; 0: off). Rings, and columns with classes, never take the test
  eval_spacing_m: 0.08  # m, along rings the step is evaluated at most this often (0: every point)
  road_slope_max: 0.15  # 1, the road side's slope along a line is clipped to +-this
  road_flatter: 0.02  # 1, the road side is the flatter one: at most this much steeper than the raised side
  inward_weight: 0.5  # 1, a step rising towards the ego competes at this share of its height (road_line)
  step_t: 3.0  # 1, the step must exceed this many standard errors of the line's noise
  level_ratio: 0.5  # 1, beyond the raised side the surface may rise at most this x the step more than the road's grade (road_line.levels_off; 0: off)
  level_needs_outer: false  # the level test needs points beyond the raised side (else it passes)
  raised_share: 0.5  # 1, the raised side window holds at least this share of raised classes (Sidewalk, Ground), the road side this share of others (road): the classes agree with the step (0: off)
  road_both: 0.0  # 1, without classes: a step whose both side windows hold this share of the ground model's road is no curb (a crown, a cross-slope change; 0: off, the default; 0.5 measured in curbnet/stages/features/height_step.py)
  side_cover: 0.5  # 1, both side windows must hold points over this share of their length (0: off)
  foot_noise_k: 2.0  # 1, a foot lies within max(foot_tol, this x the line's noise) of the road line
  outward_rise: true  # feet (the points fitted) only where the step rises away from the ego (|y| grows)
  face_fraction: 0.2  # 1, face points from a foot up to this fraction of the step height are fitted too (0: off)
  foot_tol: 0.01  # m, a foot point lies at most this far above the lowest road-side height near the step
  foot_refits: 1  # times the road line is fitted again beyond the foot found (grazing rings)
  foot_gap_m: 0.2  # m, a road point this far before a low face point is not the foot (sparse lines; 0: off)
  foot_band_m: 0.1  # m, around a foot, road-level points this close (horizontally) are foot too
  spread_m: 0.25  # m, on-road cells of any ring or column this close (XY) to a kept crossing's marked cells are curb too: the top edge, the face seen by the next ring (curb_foot.spread_cells; 0: off; chosen on 002 frames 00-44)
  spread_dz: 0.3  # m, ...when also within this height of them
  face_runs: true  # also find curb faces a ring runs along (face_runs.py: the lowest ring beside a near curb, behind parked cars often the only view of it)
  face_step_m: 0.15  # m, a face run has no XY gap over this between neighbours along the ring
  face_gap_m: 0.5  # m, the road and the face's first entry lie at most this far apart (XY; the ego's body hides some: chosen on 002 frame 48, validation, as 00-44 hold no face)
  face_ref_m: 0.5  # m, the road's ground range is the median of the drivable entries this far before the face
  face_lead_m: 0.2  # m, the climb starts at most this far from the last drivable entry
  face_on_m: 0.01  # m, a face run stays at least this high above the road (h = (R - rho) tan(el))
  face_tol_m: 0.02  # m, RMS distance of a run's XY points from their line (a priori: the range noise; 002 frames 00-44 hold no face run, so no face limit was chosen on data)
  face_min_m: 0.5  # m, a face run is at least this long (arc)
  face_max_m: 8.0  # m, a face run ends after this much arc
  face_seed_shift: false  # a face run may start at one drivable entry across the ring's jump inward onto the face (the face's first entry called drivable: 002 frame 48, validation, with a retrained network)
  face_fit: false  # face runs feed the fits too (off: issue 4's curve level fell to 96.8 % of fits within 0.15 m, parked-cars seed 2 0.94 -> 0.68)
  score_gate: 0.0  # 1, with a curb score, cells below it are no candidates (0: no gate; the score is evidence, not a gate)
  score_min: 0.5  # 1, from this calibrated curb probability...
  score_confident: 0.9  # 1, ...to this one the lower limits of the tests (height step, height std, smoothness) scale...
  limit_at_min: 1.0  # ...from this factor (1: as without a score, so an uninformative score changes nothing)...
  limit_at_confident: 0.5  # ...to this one (where it is sure: a 2.5 cm step suffices instead of 5 cm)
  score_weight_floor: 0.5  # 1, fit weight of a candidate the CNN scores 0 (weight floor + (1 - floor) * score)
registration:  # RegistrationConfig (curbnet.stages.registration)
  enabled: true  # false: take the motion from the scans' poses (or identity)
  voxel: 0.5  # m, voxel down-sampling of the previous frame (the ICP target)
  source_voxel: 0.7  # m, voxel down-sampling of the current frame (the ICP source); not in a simple ratio to voxel
  thin: 4  # points, every thin-th off-road point is down-sampled (1: all)
  max_correspondence: 1.5  # m, ICP correspondence distance
  max_iterations: 20  # ICP iterations
  tolerance: 0.0001  # 1, ICP stops when fitness and RMSE change by less than this (relative)
  max_rmse: 0.7  # m, a worse fit resets the queue
  min_fitness: 0.3  # 1, fraction of points matched; fewer resets the queue
  min_points: 50  # points after down-sampling; fewer: no estimate
fitting:  # FitConfig (curbnet.stages.fitting)
  max_lateral: 15.0  # m, |y| of points a side's curb may use (the ego road's curbs)
  min_x: -30.0  # m, points farther behind the ego are not fitted
  iterations: 100  # RANSAC hypotheses per side
  max_distance: 0.1  # m, |y - f(x)| of an inlier
  min_inliers: 10  # points, fewer inliers: no fit
  min_weight: 2.0  # the inliers' weights sum to at least this (with weights per crossing: crossings)
  min_extent: 1.5  # m, inliers must span at least this much in x (2.0 / 1.5 chosen on 002 00-49 and the tuning streets from 3.0 / 2.0: a curb seen 2 m long behind the ego at a standstill fits; docs/results.md, issue 12)
  max_reach_gap: 30.0  # m, some inlier lies within this |x| of the ego (a quadratic from points far behind or ahead only extrapolates badly to the ego)
  max_behind: 30.0  # m, the inliers reach at least to x = -max_behind: a curb seen only behind (often a corner's) says little about the road ahead
  curvature_std: 0.001  # 1/m, zero-mean prior std of a in the final refit, so short far stretches do not bend the fit (0: off)
  slope_std: 0.1  # 1, prior std of b (the curb's angle to the heading) in the final refit (0: off)
  max_curvature: 0.03  # 1/m, |a| above this (radius < ~17 m) is implausible
  max_slope: 0.35  # 1, |b| above this (19 deg to the heading) is not the ego road
  max_points: 1000  # points scored per hypothesis; more are subsampled (seeded)
  seed: 0  # RANSAC random seed
  track_window: 0.0  # m, while a side is tracked only points this close to the track fit (0: off)
  track_hypothesis: true  # while a side is tracked, its curve is one more RANSAC hypothesis (wins only when it scores higher)
  inner_bin: 2.0  # m, x bins in which only the innermost curb points are kept...
  inner_keep: 1.0  # m, ...those within this of the bin's smallest |y| (0: off)
tracking:  # TrackConfig (curbnet.stages.tracking)
  dt: 0.1  # s, nominal frame period
  meas_std: [0.0005, 0.005, 0.03]  # (1/m, 1, m), measurement noise of a, b, c
  accel_std: [0.005, 0.1, 1.0]  # (1/m/s, 1/s, m/s) per sqrt(s), process noise of a, b, c
  init_std: [0.002, 0.02, 0.1]  # initial state std of a, b, c; rates start at 0
  gate_m: 0.5  # m, a fit farther than this from the prediction (max |dy| over 0..gate_x ahead) is an outlier
  gate_x: 20.0  # m, ahead of the ego over which the gate compares curves
  max_misses: 3  # frames without a usable fit before the side is dropped...
  max_coast: 10  # ...or, while this frame's candidates still lie on the predicted curve (support), this many (a curb glimpsed between parked cars keeps its track)
  confidence_m: 0.15  # m, the side confidence is the chance of being within this
  pause_after: 3  # frames in a row with more roads ahead than behind: pause
  resume_after: 2  # frames in a row without: resume
segments:  # SegmentConfig (curbnet.stages.segments)
  enabled: true
  link_m: 2.5  # m, crossings this close (XY) belong to one segment
  min_crossings: 4  # crossings, fewer: no segment
  min_length: 2.0  # m, a shorter segment (end to end along the chain) is dropped
  step_m: 1.0  # m, the chained points are averaged into vertices this far apart
  off_fit_m: 0.3  # m, crossings within this of a side fit (inside its support) are that fit's
queue_frames: 5  # frames, candidate points of this many recent frames are fitted...
queue_hold_frames: 20  # frames, ...and of older ones up to this many in all, while the ego
queue_hold_m: 1.0  # m, has moved at most this far since them (a stop: the curb seen before a passing car stays; 0: off)
max_gap_s: 0.15  # s, a longer time step between frames resets queue and tracker
fit_band_m: 0.15  # m, on-road cells this close (in y) to a fitted curb, within its inliers' x span, are curb too (rings running along a curb; 0: off)
fit_band_reach_m: 5.0  # m, ...and up to this far beyond that span: a ring grazing the curb's foot beside the ego crosses no step, so no inlier lies there (0: the span only)
fit_band_open_m: 0.0  # m, ...but not where the point this far past the curb line, away from the ego, lies on drivable ground (a 0.3 m square holding a drivable cell): a cross street's mouth, a driveway, a lot (0: off)
fit_band_dz: 0.3  # m, ...and within this of the height line z(x) of the fit's inliers (a barrier or wall standing on the curb line is no curb; 0: any height)
column_fit_weight: 0.2  # 1, weight of a foot found along a column (across the rings) in the fits
support_m: 0.15  # m, a tracked side without a fit is supported by this frame's candidates this close to its predicted curve...
support_points: 3  # ...at least this many
memory_frames: 5  # frames, the on-road cells near the curb points found in the last this many frames (moved by the ego motion) are curb too (stages/memory.py; 0: off)
memory_m: 0.075  # m, ...within this (XY)...
memory_dz: 0.3  # m, ...and this height of one
memory_remembers: curb  # what the memory adds each frame: curb, every curb cell found; found, the crossings', face runs' and fit band's cells, not those only the strip marked; fitted, those and the strip's marks within fit_band_m + spread_m of a fit (both measured, not kept: docs/results.md)
threads: 2  # 2: the column search beside the ring search, the road angles beside the features' last steps, the memory's search beside the fits (curbnet/worker.py; the same outputs); 1: in line
