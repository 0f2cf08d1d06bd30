"""Object meshes: which files are taken, loading them in metres, and the checks a simulated
object must pass. The REST API, the CLI, the simulated world and the planner all check here.
"""

from __future__ import annotations

from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas.robot import OBJECT_SUFFIXES

MESH_SUFFIXES = tuple(s for s in OBJECT_SUFFIXES if s != ".urdf")


def object_file_problem(path: Path) -> str | None:
    """What makes `path` unusable as an object file at a glance (its suffix, its absence)."""
    if path.suffix.lower() not in OBJECT_SUFFIXES:
        return f"object must be one of {', '.join(OBJECT_SUFFIXES)}, got {path.name!r}"
    try:
        found = path.is_file()
    except (OSError, ValueError) as error:  # a name too long for the file system, say
        return f"object file {str(path)!r} cannot be looked up: {error}"
    return None if found else f"object file {str(path)!r} does not exist"


def load_mesh(path: Path, scale: float = 1.0) -> trimesh.Trimesh:
    """A mesh file (or the visual mesh of a one-link URDF) as one trimesh in metres.

    Raises InvalidRequest naming the problem: a wrong suffix, a missing or unreadable file,
    no triangles, or edges shared by more than two faces (non-manifold).
    """
    if problem := object_file_problem(path):
        raise InvalidRequest(problem)
    if path.suffix.lower() == ".urdf":
        return _urdf_visual_mesh(path, scale)
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as error:
        raise InvalidRequest(f"object file {path.name!r} is unreadable: {error}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidRequest(f"object file {path.name!r} holds no triangles")
    mesh.merge_vertices()
    _, uses = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    if (shared := int(np.sum(uses > 2))) > 0:
        raise InvalidRequest(
            f"object file {path.name!r} is non-manifold: {shared} edges belong to more than "
            "two faces"
        )
    return mesh.apply_scale(scale)


def _urdf_visual_mesh(path: Path, scale: float) -> trimesh.Trimesh:
    """The first visual mesh of a URDF, with its origin and scale applied."""
    try:
        visual = ElementTree.parse(path).getroot().find("link/visual")
    except ElementTree.ParseError as error:
        raise InvalidRequest(f"object URDF {path.name!r} is not valid XML: {error}") from None
    geometry = None if visual is None else visual.find("geometry/mesh")
    if geometry is None:
        raise InvalidRequest(f"object URDF {path.name!r} has no link with a visual mesh")
    mesh_scale = [float(v) for v in geometry.get("scale", "1 1 1").split()]
    mesh = load_mesh(path.parent / geometry.get("filename", ""))
    mesh.apply_transform(np.diag([*mesh_scale, 1.0]))
    if (origin := visual.find("origin")) is not None:
        rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
        transform = np.eye(4)
        transform[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
        transform[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        mesh.apply_transform(transform)
    return mesh.apply_scale(scale)


def closed_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh repaired where trimesh can (merge, fill holes, fix winding) into the closed,
    non-degenerate solid a simulator needs, else InvalidRequest naming the problem."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight:
        raise InvalidRequest("the mesh is not watertight and trimesh cannot repair it")
    if mesh.volume <= 1e-9 or mesh.extents.min() < 1e-3:
        raise InvalidRequest(f"the mesh is degenerate (extents {np.round(mesh.extents, 4)} m)")
    return mesh
