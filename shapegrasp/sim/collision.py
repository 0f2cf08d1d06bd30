"""Convex decomposition of object meshes for collision, cached on disk by mesh content.

PyBullet collides a mesh as its convex hull; a mug needs its hollow and handle, so objects
collide as the union of V-HACD parts. Decomposing takes about a second, so each mesh is
decomposed once and the parts are kept under `cache_dir()/vhacd/<sha256>.obj`.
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


def convex_parts(mesh: trimesh.Trimesh) -> Path:
    """An OBJ file of convex parts approximating `mesh` (in the mesh's own frame)."""
    target = cache_dir() / "vhacd" / f"{mesh_digest(mesh)}.obj"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as scratch:
        source = Path(scratch) / "mesh.obj"
        mesh.export(source)
        parts = target.with_name(f"{target.stem}.{os.getpid()}.partial.obj")
        with _quiet_stdout():
            pybullet.vhacd(
                str(source),
                str(parts),
                str(Path(scratch) / "vhacd.log"),
                resolution=VHACD_RESOLUTION,
                maxNumVerticesPerCH=VHACD_MAX_VERTICES_PER_HULL,
            )
        if not parts.is_file() or parts.stat().st_size == 0:
            mesh.convex_hull.export(parts)
        os.replace(parts, target)  # atomic: concurrent workers never read half a file
    return target
