"""Convex decomposition of object meshes for collision, cached on disk by mesh content.

PyBullet collides a mesh as its convex hull; a mug needs its hollow and handle, so objects
collide as the union of V-HACD parts. Decomposing is slow, so each mesh is decomposed once
and the parts are kept under `cache_dir()/vhacd/<sha256>.obj`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet
import trimesh

VHACD_RESOLUTION = 50_000
VHACD_MAX_VERTICES_PER_HULL = 32


def cache_dir() -> Path:
    """`$SHAPEGRASP_CACHE`, else `~/.cache/shapegrasp`."""
    root = os.environ.get("SHAPEGRASP_CACHE") or Path.home() / ".cache" / "shapegrasp"
    return Path(root)


def mesh_digest(mesh: trimesh.Trimesh) -> str:
    """A content hash of the vertices (float64) and faces (int64) of a mesh."""
    digest = hashlib.sha256()
    digest.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence C-level writes to stdout (V-HACD prints its progress there)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def canonical_frame(mesh: trimesh.Trimesh) -> np.ndarray:
    """A rigid transform (4×4) into a frame of the mesh's own: the area-weighted centroid of
    its faces at the origin, its principal axes along x, y, z (widest spread first), x and y
    each turned towards the side where more of the surface lies far out, z = x × y. A turned
    copy of a mesh has the same mesh in this frame (but for a symmetric one's free axes)."""
    weights = mesh.area_faces / mesh.area_faces.sum()
    centre = weights @ mesh.triangles_center
    offsets = mesh.triangles_center - centre
    _, vectors = np.linalg.eigh((offsets * weights[:, None]).T @ offsets)
    axes = vectors[:, ::-1].copy()
    skew = weights @ (offsets @ axes[:, :2]) ** 3
    axes[:, :2] *= np.where(skew < 0.0, -1.0, 1.0)
    axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
    frame = np.eye(4)
    frame[:3, :3] = axes.T
    frame[:3, 3] = -axes.T @ centre
    return frame


def convex_parts(mesh: trimesh.Trimesh) -> Path:
    """An OBJ file of convex parts approximating `mesh` (in the mesh's own frame).

    V-HACD voxelises along the axes it is given, so a mesh turned on the table would get other
    parts than the same mesh unturned, off its surface by other millimetres: a planner's copy of
    an object would collide unlike the object. The mesh is decomposed in its `canonical_frame`
    and the parts are turned back, so every pose of a shape collides alike."""
    target = cache_dir() / "vhacd" / f"{mesh_digest(mesh)}-canonical.obj"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    frame = canonical_frame(mesh)
    with tempfile.TemporaryDirectory() as scratch:
        source, parts = Path(scratch) / "mesh.obj", Path(scratch) / "parts.obj"
        mesh.copy().apply_transform(frame).export(source)
        with _quiet_stdout():
            pybullet.vhacd(
                str(source),
                str(parts),
                str(Path(scratch) / "vhacd.log"),
                resolution=VHACD_RESOLUTION,
                maxNumVerticesPerCH=VHACD_MAX_VERTICES_PER_HULL,
            )
        partial = target.with_name(f"{target.stem}.{os.getpid()}.partial.obj")
        if parts.is_file() and parts.stat().st_size > 0:
            partial.write_text(_moved_obj(parts.read_text(), np.linalg.inv(frame)))
        else:
            mesh.convex_hull.export(partial)
        os.replace(partial, target)  # atomic: concurrent workers never read half a file
    return target


def _moved_obj(text: str, transform: np.ndarray) -> str:
    """OBJ text with every vertex (`v x y z`) moved by `transform`; all else kept."""
    lines = text.splitlines()
    at = [i for i, line in enumerate(lines) if line.startswith("v ")]
    points = np.array([lines[i].split()[1:4] for i in at], dtype=np.float64)
    for i, (x, y, z) in zip(at, trimesh.transform_points(points, transform), strict=True):
        lines[i] = f"v {x:.7f} {y:.7f} {z:.7f}"
    return "\n".join(lines) + "\n"
