"""Where a touch teaches most about a shape: the part of it that nothing sensed yet.

A completed shape is only certain where something observed its surface: the cameras' points
and the hand's tactile contacts. Elsewhere it is the prior's guess, and the farther a part lies
from anything observed, the less certain it is. A grasp's fingers touch the shape around the
point its approach aims at (the palm's pose plus the approach distance along its z axis), so
a grasp probes the surface within `PROBE_RADIUS` of that point: its probe value is the mean
uncertainty there.

    values = probe_values(mesh, observed, [g.pose for g in grasps], [g.approach_distance ...])
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from shapegrasp.schemas import Pose

PROBE_RADIUS = 0.04
"""m around the point a grasp aims at that its fingers may touch (half a hand's opening)"""
SURFACE_SAMPLES = 3000
"""points sampled on the shape where its uncertainty is measured"""
UNCERTAIN_BEYOND = 0.03
"""m from anything observed at which a part of the shape counts as wholly unknown: a grasp
is valued by how much of what it touches is unknown, not by how far away the nearest
observation is"""


def uncertainty(surface: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Per point of `surface` (N×3), its distance to the nearest `observed` point (M×3, the
    same frame) as a share of `UNCERTAIN_BEYOND`, at most 1: 0 where it was observed."""
    if len(observed) == 0:
        return np.ones(len(surface))
    distance, _ = cKDTree(observed).query(surface)
    return np.minimum(distance / UNCERTAIN_BEYOND, 1.0)


def aim_point(pose: Pose, approach_distance: float) -> np.ndarray:
    """Where a grasp's approach meets the surface: the palm moved `approach_distance` along
    its approach axis (z)."""
    palm = pose.matrix()
    return palm[:3, 3] + approach_distance * palm[:3, 2]


def probe_values(
    mesh: trimesh.Trimesh,
    observed: np.ndarray,
    poses: list[Pose],
    approach_distances: list[float],
    seed: int = 0,
) -> list[float]:
    """For each grasp (palm pose and approach distance, the frame of `mesh` and `observed`),
    the mean uncertainty of the shape's surface within `PROBE_RADIUS` of its aim point, in
    [0, 1]; 0 for a grasp that aims at no part of the shape."""
    surface, _ = trimesh.sample.sample_surface_even(mesh, SURFACE_SAMPLES, seed=seed)
    unknown = uncertainty(np.asarray(surface), observed)
    tree = cKDTree(surface)
    values = []
    for pose, distance in zip(poses, approach_distances, strict=True):
        near = tree.query_ball_point(aim_point(pose, distance), PROBE_RADIUS)
        values.append(float(unknown[near].mean()) if near else 0.0)
    return values
