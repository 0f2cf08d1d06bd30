"""Baseline completions on the same inputs: convex hull, and mirror symmetry (Bohg et al. 2011).

Both give watertight meshes resting on the table (z = 0 in the canonical frame).
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from shapegrasp.platform.errors import InvalidRequest

MIRROR_ANGLES = 18
"""Vertical plane orientations tried, over 180°."""
MIRROR_OFFSETS = np.arange(-0.10, 0.1001, 0.005)
"""Plane positions tried along each normal, relative to the cloud's centroid, m."""
FREE_SPACE_GAP = 0.004
"""A reflected point this close to a free-space point contradicts what the camera saw, m."""
MAX_VIOLATIONS = 0.03
SEARCH_POINTS = 500
"""Points the plane search reflects (a subsample of the cloud)."""


def with_table_footprint(points: np.ndarray) -> np.ndarray:
    """`points` plus their projection onto the table plane z = 0."""
    return np.concatenate([points, points * [1.0, 1.0, 0.0]])


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """The convex hull of the points extruded down to the table."""
    if len(points) < 4:
        raise InvalidRequest(f"a convex hull needs at least 4 points, got {len(points)}")
    hull = trimesh.convex.convex_hull(with_table_footprint(points))
    if not hull.is_watertight or hull.volume <= 0:
        raise InvalidRequest("the observed points are degenerate (flat or collinear)")
    return hull


def hull_distance(hull: trimesh.Trimesh):
    """Signed distance to a convex mesh: exact inside, a lower bound outside (the largest
    distance beyond one of its face planes)."""
    offsets = np.einsum("ij,ij->i", hull.face_normals, hull.vertices[hull.faces[:, 0]])
    planes = np.unique(np.column_stack([hull.face_normals, offsets]).round(9), axis=0)
    normals, offsets = planes[:, :3].astype(np.float32), planes[:, 3].astype(np.float32)

    def distance(points: np.ndarray) -> np.ndarray:
        chunks = np.array_split(points.astype(np.float32), max(1, len(points) // 8192))
        values = [(chunk @ normals.T - offsets).max(axis=1) for chunk in chunks]
        return np.concatenate(values).astype(np.float64)

    return distance


def mirror_plane(points: np.ndarray, free_space: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit normal, offset) of the vertical symmetry plane n·x = offset.

    Of all planes whose reflection of `points` leaves at most MAX_VIOLATIONS of them in the
    camera's free space, the one giving the most compact completed cloud; when none does, the
    one with the fewest violations.
    """
    centroid = points.mean(axis=0)
    points = points[:: max(1, len(points) // SEARCH_POINTS)]
    tree = cKDTree(free_space) if len(free_space) else None
    best, best_key = (np.array([1.0, 0.0, 0.0]), float(centroid[0])), (np.inf, np.inf)
    for angle in np.linspace(0, np.pi, MIRROR_ANGLES, endpoint=False):
        normal = np.array([np.cos(angle), np.sin(angle), 0.0])
        for shift in MIRROR_OFFSETS:
            offset = float(normal @ centroid + shift)
            reflected = points - 2 * ((points @ normal) - offset)[:, None] * normal
            if tree is None:
                violations = 0.0
            else:
                distance, _ = tree.query(reflected, distance_upper_bound=FREE_SPACE_GAP)
                violations = float(np.mean(np.isfinite(distance)))
            spread = float(np.ptp(np.concatenate([points, reflected]) @ normal))
            key = (0.0, spread) if violations <= MAX_VIOLATIONS else (violations, spread)
            if key < best_key:
                best, best_key = (normal, offset), key
    return best


def mirror(points: np.ndarray, free_space: np.ndarray) -> trimesh.Trimesh:
    """The hull of the observed points and their reflection through the symmetry plane."""
    normal, offset = mirror_plane(points, free_space)
    reflected = points - 2 * ((points @ normal) - offset)[:, None] * normal
    return convex_hull(np.concatenate([points, reflected]))
