"""Watertight meshes from signed distance functions: coarse-to-fine marching cubes.

The function is evaluated on a coarse grid, upsampled, and evaluated again only where the
upsampled values say the surface may pass; the volume is padded with outside values so the
marching-cubes surface is closed. Only the largest closed piece is kept.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh
from scipy.ndimage import zoom
from skimage.measure import marching_cubes

Field = Callable[[np.ndarray], np.ndarray]
"""N×3 points → N signed distances (negative inside)."""


def extract(field: Field, low: np.ndarray, high: np.ndarray, pitch: float,
            coarse_factor: int = 4) -> trimesh.Trimesh:  # fmt: skip
    """The zero level set of `field` inside the box [low, high] at grid spacing `pitch`.

    Returns an empty mesh when the field has no inside in the box.
    """
    low, high = np.asarray(low, float), np.asarray(high, float)
    shape = np.maximum(np.ceil((high - low) / pitch).astype(int) + 1, 2)
    coarse_shape = np.maximum((shape - 1) // coarse_factor + 1, 2)
    axes = [np.linspace(low[i], low[i] + (coarse_shape[i] - 1) * coarse_factor * pitch,
                        coarse_shape[i]) for i in range(3)]  # fmt: skip
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    coarse = field(lattice).reshape(coarse_shape)
    fine_shape = (coarse_shape - 1) * coarse_factor + 1
    values = zoom(coarse, fine_shape / coarse_shape, order=1)[
        : fine_shape[0], : fine_shape[1], : fine_shape[2]
    ]
    near = np.abs(values) < 1.5 * coarse_factor * pitch * np.sqrt(3)
    if near.any():
        index = np.argwhere(near)
        values[near] = field(low + index * pitch)
    if not (values < 0).any():
        return trimesh.Trimesh()
    padded = np.pad(values, 1, constant_values=max(float(values.max()), pitch))
    vertices, faces, _, _ = marching_cubes(padded, 0.0, spacing=(pitch,) * 3)
    mesh = trimesh.Trimesh(vertices + low - pitch, faces, process=True)
    return largest_piece(mesh)


def largest_piece(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The connected component of `mesh` enclosing the largest volume."""
    pieces = mesh.split(only_watertight=False)
    if len(pieces) <= 1:
        return mesh
    return max(pieces, key=lambda piece: abs(piece.volume) if piece.is_watertight else 0.0)
