"""Depth images to points and back: pinhole deprojection into the world frame, projection."""

from __future__ import annotations

import numpy as np

from shapegrasp.schemas import CameraIntrinsics, Pose
from shapegrasp.schemas.geometry import transformed


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """H×W×3 ray directions in the optical frame, scaled so that z = 1."""
    u, v = np.meshgrid(np.arange(intrinsics.width), np.arange(intrinsics.height))
    return np.dstack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones(u.shape)]
    )


def deproject(depth: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: Pose) -> np.ndarray:
    """H×W×3 world points of a depth image (NaN where the depth is NaN or not positive)."""
    depth = np.where(depth > 0, depth, np.nan)
    camera_points = pixel_rays(intrinsics) * depth[..., None]
    transform = camera_pose.matrix()
    return transformed(camera_points, transform)


def project(
    points: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: Pose
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, depth, inside) of N×3 world points: the pixel each falls on (−1 behind the
    camera), its depth along the optical axis, and whether it lies ahead inside the image."""
    camera = transformed(points, np.linalg.inv(camera_pose.matrix()))
    k, depth = intrinsics, camera[:, 2]
    ahead = depth > 1e-6
    u = np.full(len(points), -1)
    v = np.full(len(points), -1)
    u[ahead] = np.round(k.fx * camera[ahead, 0] / depth[ahead] + k.cx).astype(int)
    v[ahead] = np.round(k.fy * camera[ahead, 1] / depth[ahead] + k.cy).astype(int)
    inside = ahead & (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
    return u, v, depth, inside
