"""Rigid transforms of clouds, e.g. tactile patches and free space from world to canonical."""

from __future__ import annotations

import numpy as np

from shapegrasp.schemas import PointCloud


def transform_cloud(cloud: PointCloud, matrix: np.ndarray, frame: str) -> PointCloud:
    """`cloud` moved by the 4×4 rigid `matrix` (normals rotated), named `frame`."""
    rotation, translation = matrix[:3, :3], matrix[:3, 3]
    normals = None if cloud.normals is None else cloud.normals @ rotation.T
    return PointCloud(frame=frame, points=cloud.points @ rotation.T + translation, normals=normals)
