"""Depth images to points: pinhole deprojection into the world frame."""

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
