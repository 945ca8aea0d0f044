"""Stage 7a: ego motion between frames by ICP of the off-road points (open3d).

The off-road points (buildings, poles, parked cars) are the static structure; the road itself is
flat and slides under point-to-point ICP, so it is left out. The estimate maps the current frame
into the previous one; `detector` uses it to move the candidate queue into the current frame.

Speed and accuracy: a 0.5 m voxel near the sensor holds dozens of returns, so every `thin`-th
off-road point is enough to down-sample from. The previous frame (the ICP target) is down-sampled
at `voxel`, the current one (the source) more coarsely at `source_voxel`: fewer nearest-neighbour
queries, and centroids of two grids of unrelated sizes do not lock the fit onto a shared grid
(with equal sizes, or sizes in a simple ratio such as 1.5, the estimate is pulled towards grid
steps). ICP starts from the last motion and stops once fitness and RMSE change by less than
`tolerance` (2-4 iterations from a good start). On PandaSet 002 the stage takes 5-6 ms instead
of 10 ms, and the error against the poses drops (translation mean 4.3 -> 2.2 cm, max 14.7 ->
6.1 cm; rotation mean 0.11 -> 0.07 deg, median unchanged at 0.05 deg).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..config import require, require_positive


@dataclass
class RegistrationConfig:
    enabled: bool = True          # false: take the motion from the scans' poses (or identity)
    voxel: float = 0.5            # m, voxel down-sampling of the previous frame (the ICP target)
    source_voxel: float = 0.7     # m, voxel down-sampling of the current frame (the ICP source);
                                  # coarser, and not in a simple ratio to voxel (see module doc)
    thin: int = 4                 # points, every thin-th off-road point is down-sampled (1: all)
    max_correspondence: float = 1.5  # m, ICP correspondence distance
    max_iterations: int = 20      # ICP iterations
    tolerance: float = 1e-4       # 1, ICP stops when fitness and RMSE change by less than this (relative)
    max_rmse: float = 0.7         # m, a worse fit resets the queue
    min_fitness: float = 0.3      # 1, fraction of points matched; fewer resets the queue
    min_points: int = 50          # points after down-sampling; fewer: no estimate

    def check(self) -> None:
        require(self.voxel > 0 and self.source_voxel > 0 and self.max_correspondence > 0 and self.max_rmse > 0,
                "registration", "voxel, source_voxel, max_correspondence, max_rmse must be > 0 m")
        require(self.thin >= 1 and self.tolerance >= 0, "registration", "thin >= 1, tolerance >= 0")
        require_positive(self, "registration", "max_iterations", "min_points")
        require(0 <= self.min_fitness <= 1, "registration", f"min_fitness must lie in 0..1, got {self.min_fitness}")


@dataclass
class Motion:
    transform: np.ndarray   # (4, 4) float64, current sensor frame -> previous sensor frame
    ok: bool                # the fit is good enough to carry the queue over
    rmse: float             # m, inlier RMSE of the ICP fit (NaN without a fit)
    fitness: float          # 1, matched fraction


@dataclass
class Cloud:
    """One frame's off-road points for ICP, down-sampled on first use (as source, then as target)."""

    xyz: np.ndarray                      # (N, 3) m, sensor frame, all off-road points of the frame
    voxel: float                         # m, the target down-sampling the cloud was made for
    _down: dict = field(default_factory=dict, repr=False)   # thin, (voxel, thin) -> open3d PointCloud

    def down(self, voxel: float, thin: int = 1):
        """An open3d point cloud of every thin-th point, voxel down-sampled (cached)."""
        if (voxel, thin) not in self._down:
            if thin not in self._down:
                import open3d as o3d  # imported late: only registration needs it
                pts = np.asarray(self.xyz[::thin], dtype=np.float64)    # (N / thin, 3) m
                self._down[thin] = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
            self._down[(voxel, thin)] = self._down[thin].voxel_down_sample(voxel)
        return self._down[(voxel, thin)]


def to_cloud(xyz: np.ndarray, voxel: float) -> Cloud:
    """A frame's (N, 3) off-road points (metres, sensor frame) for `register`; voxel: target size (m)."""
    return Cloud(np.asarray(xyz).reshape(-1, 3), voxel)


def register(current: Cloud, previous: Cloud, init: np.ndarray, cfg: RegistrationConfig) -> Motion:
    """ICP of `current` onto `previous` (clouds from `to_cloud`), starting from `init` (4, 4)."""
    import open3d as o3d
    fail = Motion(np.eye(4), False, float("nan"), 0.0)
    source = current.down(cfg.source_voxel, cfg.thin)
    target = previous.down(previous.voxel, cfg.thin)
    if len(source.points) < cfg.min_points or len(target.points) < cfg.min_points:
        return fail
    reg = o3d.pipelines.registration
    result = reg.registration_icp(
        source, target, cfg.max_correspondence, init,
        reg.TransformationEstimationPointToPoint(),
        reg.ICPConvergenceCriteria(relative_fitness=cfg.tolerance, relative_rmse=cfg.tolerance,
                                   max_iteration=cfg.max_iterations))
    ok = result.fitness >= cfg.min_fitness and result.inlier_rmse <= cfg.max_rmse
    return Motion(np.asarray(result.transformation).copy(), bool(ok), float(result.inlier_rmse), float(result.fitness))


def pose_motion(pose_cur: np.ndarray, pose_prev: np.ndarray) -> np.ndarray:
    """(4, 4) current sensor frame -> previous sensor frame from two sensor->world poses."""
    return np.linalg.inv(pose_prev) @ pose_cur


def transform_points(T: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """(N, 3) points moved by the (4, 4) rigid transform T."""
    return xyz @ T[:3, :3].T + T[:3, 3]
