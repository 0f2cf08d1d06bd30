"""Clouds as PLY and meshes as OBJ/PLY: the files Open3D, trimesh, MeshLab and ROS tools read."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import PointCloud, TriangleMesh


def write_cloud(cloud: PointCloud, path: Path) -> Path:
    points = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    if cloud.normals is not None:
        points.normals = o3d.utility.Vector3dVector(cloud.normals)
    o3d.io.write_point_cloud(str(path), points)
    return path


def read_cloud(path: Path) -> PointCloud:
    """The points (and normals, if the file has them) of a PLY/PCD/XYZ file."""
    if not path.is_file():
        raise InvalidRequest(f"cloud file {str(path)!r} does not exist")
    found = o3d.io.read_point_cloud(str(path))
    if not found.has_points():
        raise InvalidRequest(f"{str(path)!r} holds no points")
    normals = np.asarray(found.normals) if found.has_normals() else None
    return PointCloud(points=np.asarray(found.points), normals=normals)


def write_mesh(mesh: TriangleMesh, path: Path) -> Path:
    """The mesh in the format of the suffix (OBJ, PLY, STL)."""
    trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(path)
    return path
