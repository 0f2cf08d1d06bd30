"""Open3D raycasting scenes of trimesh meshes: signed distance and occupancy, vectorised."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh


def raycasting_scene(mesh: trimesh.Trimesh) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(mesh.vertices.astype(np.float32)),
        o3d.core.Tensor(mesh.faces.astype(np.uint32)),
    )
    return scene


def signed_distance(scene: o3d.t.geometry.RaycastingScene, points: np.ndarray) -> np.ndarray:
    """Distance to the surface, negative inside (the mesh must be watertight)."""
    values = scene.compute_signed_distance(o3d.core.Tensor(points.astype(np.float32)))
    return values.numpy().astype(np.float64)


def first_hits(
    scene: o3d.t.geometry.RaycastingScene, origins: np.ndarray, directions: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(distance along each ray to the first surface it meets, inf if none; that surface's
    normal) for rays from `origins` along unit `directions` (N×3 each)."""
    rays = o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32))
    hits = scene.cast_rays(rays)
    return hits["t_hit"].numpy(), hits["primitive_normals"].numpy()


def occupied(scene: o3d.t.geometry.RaycastingScene, points: np.ndarray) -> np.ndarray:
    """Whether each point lies inside the (watertight) mesh."""
    return scene.compute_occupancy(o3d.core.Tensor(points.astype(np.float32))).numpy() > 0
