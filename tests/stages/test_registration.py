import numpy as np

from curbnet.stages.registration import RegistrationConfig, pose_motion, register, to_cloud, transform_points
from synthetic_scan import make_scan


def _off_road(scan):
    return scan.xyz[scan.valid & (scan.labels >= 7)]


def test_icp_recovers_forward_motion():
    cars = ((8.0, 12.5, -4.8, -3.0, 1.5), (-15.0, -10.5, 3.0, 4.8, 1.5), (20.0, 24.0, 3.1, 4.9, 1.6),
            (2.0, 6.0, 6.0, 7.8, 1.5), (-6.0, -2.0, -7.8, -6.0, 1.6))
    prev = make_scan(cars=cars, wall=200.0)   # no walls: a wall along the road slides under ICP
    moved = tuple((x0 - 1.0, x1 - 1.0, y0, y1, h) for x0, x1, y0, y1, h in cars)
    cur = make_scan(cars=moved, wall=200.0)    # the ego drove 1 m forward
    cfg = RegistrationConfig()
    m = register(to_cloud(_off_road(cur), cfg.voxel), to_cloud(_off_road(prev), cfg.voxel), np.eye(4), cfg)
    assert m.ok and m.rmse < 0.3
    assert abs(m.transform[0, 3] - 1.0) < 0.2 and abs(m.transform[1, 3]) < 0.1


def test_too_few_points_is_no_estimate():
    cfg = RegistrationConfig()
    few = to_cloud(np.zeros((3, 3)), cfg.voxel)
    assert not register(few, few, np.eye(4), cfg).ok


def test_pose_motion_and_transform():
    a, b = np.eye(4), np.eye(4)
    b[0, 3] = 2.0
    T = pose_motion(b, a)                  # current b -> previous a
    assert np.allclose(transform_points(T, np.zeros((1, 3))), [[2.0, 0, 0]])


def test_source_is_coarser_than_target_and_thinning_applies():
    import dataclasses
    cars = ((8.0, 12.5, -4.8, -3.0, 1.5), (-15.0, -10.5, 3.0, 4.8, 1.5), (20.0, 24.0, 3.1, 4.9, 1.6))
    scan = make_scan(cars=cars, wall=200.0)
    cfg = RegistrationConfig()
    cloud = to_cloud(_off_road(scan), cfg.voxel)
    src, tgt = cloud.down(cfg.source_voxel, cfg.thin), cloud.down(cfg.voxel, cfg.thin)
    assert 0 < len(src.points) < len(tgt.points) <= len(cloud.down(cfg.voxel, 1).points)
    assert cloud.down(cfg.voxel, cfg.thin) is tgt                     # cached: one down-sampling per frame and size
    starved = dataclasses.replace(cfg, thin=len(cloud.xyz))           # one point left: no estimate
    assert not register(to_cloud(cloud.xyz, cfg.voxel), cloud, np.eye(4), starved).ok
