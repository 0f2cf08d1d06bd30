"""Watertight meshes from signed distance functions: coarse-to-fine marching cubes.

A costly field is evaluated on a coarse lattice, then on lattices twice as fine in turn, each
upsampled from the one before and evaluated again only where that says the surface may pass
(and where the caller says its value matters); the volume is padded with outside values so the
marching-cubes surface is closed. Only the largest closed piece is kept.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.ndimage import zoom
from skimage.measure import marching_cubes

Field = Callable[[np.ndarray], np.ndarray]
"""N×3 points → N signed distances (negative inside)."""


@dataclass(frozen=True)
class Grid:
    """A regular lattice over the box [low, low + (shape − 1) · pitch]."""

    low: np.ndarray
    pitch: float
    shape: tuple[int, int, int]

    @classmethod
    def covering(cls, low: np.ndarray, high: np.ndarray, pitch: float, multiple: int = 1) -> Grid:
        """The lattice from `low` past `high`, with a number of cells per axis divisible by
        `multiple` (so that a coarse lattice of every `multiple`-th node spans it)."""
        low, high = np.asarray(low, float), np.asarray(high, float)
        cells = np.maximum(np.ceil((high - low) / pitch / multiple).astype(int), 1) * multiple
        return cls(low, pitch, tuple(int(n) + 1 for n in cells))

    def every(self, step: int) -> Grid:
        """The coarser lattice of every `step`-th node."""
        return Grid(self.low, self.pitch * step, tuple((n - 1) // step + 1 for n in self.shape))

    def cropped(self, first: np.ndarray, last: np.ndarray) -> Grid:
        """The sub-lattice from node index `first` to `last` (inclusive, clipped to this one)."""
        first = np.clip(first, 0, np.subtract(self.shape, 1))
        last = np.clip(last, first, np.subtract(self.shape, 1))
        shape = tuple(int(n) for n in last - first + 1)
        return Grid(self.low + first * self.pitch, self.pitch, shape)

    def points(self, index: np.ndarray | None = None) -> np.ndarray:
        """Node positions, all (in C order) or of the given N×3 indices."""
        if index is None:
            index = np.indices(self.shape).reshape(3, -1).T
        return self.low + index * self.pitch


def coarse_to_fine(
    field: Field, grid: Grid, needed: np.ndarray | None = None, coarse_factor: int = 4
) -> np.ndarray:
    """`field` on every node of `grid`: evaluated on every `coarse_factor`-th node (a power of
    2), then level by level on a lattice twice as fine, upsampled from the level before and
    evaluated exactly where that says the surface may pass (within 1.5 of its cells'
    diagonals); with `needed` (a boolean grid), exactly only there. Halving level by level
    evaluates the band around the surface at the fine pitch half as wide as a single jump
    from the coarsest level would, for the same surface."""
    if coarse_factor < 1 or coarse_factor & (coarse_factor - 1):
        raise ValueError(f"the coarse factor must be a power of 2, got {coarse_factor}")
    if coarse_factor == 1:
        return field(grid.points()).reshape(grid.shape)
    coarser = coarse_to_fine(
        field,
        grid.every(2),
        None if needed is None else needed[::2, ::2, ::2],
        coarse_factor // 2,
    )
    values = zoom(coarser, np.divide(grid.shape, coarser.shape), order=1)
    values = values[: grid.shape[0], : grid.shape[1], : grid.shape[2]]
    near = np.abs(values) < 1.5 * 2 * grid.pitch * np.sqrt(3)
    if needed is not None:
        near &= needed
    if near.any():
        values[near] = field(grid.points(np.argwhere(near)))
    return values


def closed_surface(values: np.ndarray, grid: Grid) -> trimesh.Trimesh:
    """The largest closed piece of the zero level set of grid values; empty when nothing is
    inside."""
    if not (values < 0).any():
        return trimesh.Trimesh()
    padded = np.pad(values, 1, constant_values=max(float(values.max()), grid.pitch))
    vertices, faces, _, _ = marching_cubes(padded, 0.0, spacing=(grid.pitch,) * 3)
    return largest_piece(trimesh.Trimesh(vertices + grid.low - grid.pitch, faces, process=True))


def extract(
    field: Field, low: np.ndarray, high: np.ndarray, pitch: float, coarse_factor: int = 4
) -> trimesh.Trimesh:
    """The zero level set of `field` inside the box [low, high] at grid spacing `pitch`.

    Returns an empty mesh when the field has no inside in the box.
    """
    grid = Grid.covering(low, high, pitch, coarse_factor)
    return closed_surface(coarse_to_fine(field, grid, coarse_factor=coarse_factor), grid)


def largest_piece(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The connected component of `mesh` enclosing the largest volume."""
    pieces = mesh.split(only_watertight=False)
    if len(pieces) <= 1:
        return mesh
    return max(pieces, key=lambda piece: abs(piece.volume) if piece.is_watertight else 0.0)
