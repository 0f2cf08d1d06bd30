"""Where a cloud of one view was seen from, and a camera standing there: a bare cloud's free space.

A cloud that one sensor saw has normals that face the sensor (drivers and
`orient_normals_towards_camera_location` orient them so): the sensor lies in front of the
tangent plane of nearly every point. `implied_viewpoint` finds the direction from the cloud
that the most normals face, at a sensor's usual distance. `viewpoint_camera` stands a
virtual pinhole camera there, aimed at the cloud and wide enough to see all of it, so that
the space in front of the seen surface, and beside its silhouette, bounds the shape as a real
camera's does (`camera_space.CameraSpace`)::

    eye = implied_viewpoint(cloud.points, cloud.normals)
    request = CompletionRequest(cloud=cloud, camera=viewpoint_camera(cloud.points, eye))
"""

from __future__ import annotations

import math

import numpy as np

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, CameraView
from shapegrasp.schemas.geometry import optical_pose, vertical

SENSOR_DISTANCE = 0.6
"""m from the cloud's centre: a table camera's distance (where the normals cannot say)"""
DIRECTIONS = 2000
"""candidate directions, spread evenly over the sphere"""
IMAGE_PIXELS = 1024
"""side of the virtual camera's square image"""
MARGIN_DEG = 10.0
"""field of view beyond the cloud's widest angle, degrees"""
MIN_FACING = 0.8
"""the least share of normals that must face the viewpoint found"""
VOTERS = 4000
"""points whose normals choose the viewpoint, at most (a seeded sample of a larger cloud)"""
MAX_FOV_DEG = 150.0


def sphere_directions(count: int = DIRECTIONS) -> np.ndarray:
    """`count` unit vectors spread evenly over the sphere (a Fibonacci lattice)."""
    index = np.arange(count) + 0.5
    z = 1.0 - 2.0 * index / count
    azimuth = math.pi * (1.0 + math.sqrt(5.0)) * index
    ring = np.sqrt(1.0 - z**2)
    return np.column_stack([ring * np.cos(azimuth), ring * np.sin(azimuth), z])


def implied_viewpoint(
    points: np.ndarray, normals: np.ndarray, distance: float = SENSOR_DISTANCE
) -> np.ndarray:
    """The point `distance` from the cloud's centre that the most normals face (ties: the
    one nearest the normals' mean direction); InvalidRequest when too few face any."""
    centre = points.mean(axis=0)
    if len(points) > VOTERS:
        chosen = np.random.default_rng(0).choice(len(points), VOTERS, replace=False)
        points, normals = points[chosen], normals[chosen]
    directions = sphere_directions()
    candidates = centre + distance * directions
    facing = np.einsum("nk,nk->n", normals, points)[None, :]
    margin = candidates @ normals.T - facing  # n · (c − p) for every candidate and point
    share = (margin > 0).mean(axis=1)
    mean_normal = normals.mean(axis=0)
    agreement = directions @ (mean_normal / max(np.linalg.norm(mean_normal), 1e-12))
    best = int(np.lexsort((-agreement, -share))[0])
    if share[best] < MIN_FACING:
        raise InvalidRequest(
            f"the cloud's normals face no single viewpoint (at best {share[best]:.0%} of them "
            "face one): give the viewpoint or a camera file",
            ["cloud"],
        )
    return candidates[best]


def viewpoint_camera(points: np.ndarray, viewpoint: np.ndarray) -> CameraView:
    """A square pinhole camera at `viewpoint` aimed at the cloud's centre, seeing all of it."""
    centre = points.mean(axis=0)
    axis = centre - viewpoint
    length = float(np.linalg.norm(axis))
    rays = points - viewpoint
    if length < 1e-6 or np.any(rays @ axis <= 0):
        raise InvalidRequest(
            "the viewpoint lies among the cloud's points: a sensor sees its points ahead",
            ["viewpoint"],
        )
    cosines = np.clip(rays @ axis / length / np.linalg.norm(rays, axis=1), -1.0, 1.0)
    fov = 2.0 * math.degrees(float(np.arccos(cosines.min()))) + MARGIN_DEG
    if fov > MAX_FOV_DEG:
        raise InvalidRequest(
            f"from the viewpoint the cloud spans {fov - MARGIN_DEG:.0f}°, wider than a camera "
            f"sees ({MAX_FOV_DEG - MARGIN_DEG:.0f}°): the viewpoint is too close to it",
            ["viewpoint"],
        )
    target = centre
    if vertical(axis, tolerance=1e-3):
        target = centre + np.array([1e-3 * length, 0.0, 0.0])  # no image "up" straight down
    return CameraView(
        intrinsics=CameraIntrinsics.from_field_of_view(IMAGE_PIXELS, IMAGE_PIXELS, fov),
        pose=optical_pose(np.asarray(viewpoint, dtype=float), target),
    )
