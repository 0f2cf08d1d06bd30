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


VIEWPOINT_COMMENT = "comment viewpoint"
"""a PLY header line `comment viewpoint X Y Z`: where the sensor stood, in the cloud's frame"""
HEADER_BYTES = 4096


def read_viewpoint(path: Path) -> np.ndarray | None:
    """Where a cloud file says its sensor stood: a PLY's `comment viewpoint X Y Z`, or a PCD's
    `VIEWPOINT` (its translation; PCL's default, the origin unrotated, says nothing)."""
    with path.open("rb") as file:
        header = file.read(HEADER_BYTES).decode("latin-1")
    for line in header.splitlines():
        words = line.split()
        if line.startswith(VIEWPOINT_COMMENT) and len(words) == 5:
            return _finite(words[2:], path)
        if words[:1] == ["VIEWPOINT"] and len(words) == 8:
            pose = _finite(words[1:], path)
            return None if np.allclose(pose, [0, 0, 0, 1, 0, 0, 0]) else pose[:3]
        if words[:1] in (["end_header"], ["DATA"]):
            break
    return None


def _finite(words: list[str], path: Path) -> np.ndarray:
    try:
        values = np.array([float(w) for w in words])
    except ValueError:
        values = np.array([np.nan])
    if not np.isfinite(values).all():
        raise InvalidRequest(f"{str(path)!r}: the viewpoint {' '.join(words)!r} is not numbers")
    return values


def write_mesh(mesh: TriangleMesh, path: Path) -> Path:
    """The mesh in the format of the suffix (OBJ, PLY, STL)."""
    trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).export(path)
    return path
