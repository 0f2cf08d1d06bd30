"""Where the object is now relative to its canonical cloud: ICP, with a global fallback.

`track` returns T with p_now = T · p_canonical. It tries ICP from the centroid-aligned
start (point-to-point within 2 cm, then point-to-plane within 5 mm); when that fits poorly
(the object fell or rolled) it initialises from FPFH features matched by RANSAC and refines
with ICP again. A pose whose fitness or
RMSE is poor, or that the overlap leaves weakly constrained (a thin edge seen after the
object tipped), is returned flagged (`ok = False`) with the reason, never as good.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

reg = o3d.pipelines.registration


@dataclass(frozen=True)
class TrackConfig:
    voxel: float = 0.004
    coarse_distance: float = 0.02
    fine_distance: float = 0.005
    min_fitness: float = 0.6
    max_rmse: float = 0.0025
    min_constraint: float = 0.004
    lever_arm: float = 0.05
    ransac_iterations: int = 100_000
    seed: int = 0


@dataclass
class Track:
    transform: np.ndarray
    fitness: float
    rmse: float
    method: str
    ok: bool
    reason: str


def _cloud(points: np.ndarray, voxel: float) -> o3d.geometry.PointCloud:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points)).voxel_down_sample(voxel)
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(3 * voxel, 30))
    return cloud


def _refine(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    start: np.ndarray,
    config: TrackConfig,
) -> reg.RegistrationResult:
    point = reg.TransformationEstimationPointToPoint()
    coarse = reg.registration_icp(source, target, config.coarse_distance, start, point)
    plane = reg.TransformationEstimationPointToPlane()
    return reg.registration_icp(source, target, config.fine_distance, coarse.transformation, plane)


def _global_start(
    source: o3d.geometry.PointCloud, target: o3d.geometry.PointCloud, config: TrackConfig
) -> np.ndarray:
    feature = o3d.geometry.KDTreeSearchParamHybrid(5 * config.voxel, 100)
    source_features = reg.compute_fpfh_feature(source, feature)
    target_features = reg.compute_fpfh_feature(target, feature)
    o3d.utility.random.seed(config.seed)
    result = reg.registration_ransac_based_on_feature_matching(
        source, target, source_features, target_features, True, 3 * config.voxel,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(3 * config.voxel)],
        reg.RANSACConvergenceCriteria(config.ransac_iterations, 0.999),
    )  # fmt: skip
    return result.transformation


def track(canonical: np.ndarray, current: np.ndarray, config: TrackConfig | None = None) -> Track:
    """The rigid transform from the canonical cloud to the current one, judged."""
    config = config or TrackConfig()
    source, target = _cloud(canonical, config.voxel), _cloud(current, config.voxel)
    start = np.eye(4)
    start[:3, 3] = np.asarray(target.points).mean(axis=0) - np.asarray(source.points).mean(axis=0)
    result, method = _refine(source, target, start, config), "icp"
    if not _good(result, config):
        fallback = _refine(source, target, _global_start(source, target, config), config)
        if fallback.fitness > result.fitness:
            result, method = fallback, "fpfh_ransac+icp"
    transform = np.asarray(result.transformation)
    reason = ""
    if not _good(result, config):
        reason = (
            f"poor fit: fitness {result.fitness:.2f} (need ≥ {config.min_fitness}), "
            f"RMSE {result.inlier_rmse * 1e3:.1f} mm (need ≤ {config.max_rmse * 1e3:.1f} mm)"
        )
    elif (weakest := constraint(source, target, transform, config)) < config.min_constraint:
        reason = (
            f"poorly constrained: the overlap pins the pose down to {weakest:.4f} "
            f"(need ≥ {config.min_constraint})"
        )
    return Track(transform, result.fitness, result.inlier_rmse, method, not reason, reason)


def constraint(
    source: o3d.geometry.PointCloud,
    target: o3d.geometry.PointCloud,
    transform: np.ndarray,
    config: TrackConfig,
) -> float:
    """How firmly the matched points pin the pose down: the smallest eigenvalue of their
    point-to-plane information, rotations scaled by `lever_arm`. 1 means pinned in every
    direction; near 0, a direction in which the match can slide or turn freely.

    A free turn about the vertical alone (an upright can or bottle) is left out: the view is
    symmetric about that axis and so is the shape completed from it, so planning on the
    shape does not depend on that angle.
    """
    points = np.asarray(source.points) @ transform[:3, :3].T + transform[:3, 3]
    distance, nearest = cKDTree(np.asarray(target.points)).query(
        points, distance_upper_bound=config.fine_distance
    )
    matched = np.isfinite(distance)
    if matched.sum() < 6:
        return 0.0
    normals = np.asarray(target.normals)[nearest[matched]]
    lever = points[matched] - points[matched].mean(axis=0)
    jacobian = np.hstack([np.cross(lever, normals) / config.lever_arm, normals])
    values, vectors = np.linalg.eigh(jacobian.T @ jacobian / len(jacobian))
    kept = [v for v, direction in zip(values, vectors.T, strict=True)
            if not _turn_about_vertical(direction)]  # fmt: skip
    return float(min(kept))


def _turn_about_vertical(direction: np.ndarray) -> bool:
    """A motion (rotation, translation) that is mostly a turn about a vertical axis."""
    turn, shift = direction[:3], direction[3:]
    turning = np.linalg.norm(turn)
    return bool(turning > 0.7 and abs(turn[2]) / turning > 0.95 and abs(shift[2]) < 0.1)


def _good(result: reg.RegistrationResult, config: TrackConfig) -> bool:
    return result.fitness >= config.min_fitness and result.inlier_rmse <= config.max_rmse
