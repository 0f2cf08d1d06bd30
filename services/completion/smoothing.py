"""Observed points moved onto their local surface, to take the depth noise out of the evidence.

Each point goes to the plane through its `neighbours` nearest neighbours (a one-step
moving-least-squares projection): noise along the surface normal averages out over the
neighbourhood, flat and gently curved surfaces stay where they are, and sharp edges round by
about the neighbourhood's radius (a few millimetres at the project's point density).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

NEIGHBOURS = 16


def onto_local_planes(points: np.ndarray, neighbours: int = NEIGHBOURS) -> np.ndarray:
    """N×3 points, each projected onto the least-squares plane of its neighbourhood."""
    if len(points) <= neighbours:
        return points
    _, index = cKDTree(points).query(points, k=neighbours)
    around = points[index]
    centre = around.mean(axis=1)
    spread = around - centre[:, None, :]
    _, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", spread, spread))
    normal = vectors[:, :, 0]  # the direction of least spread
    return points - np.einsum("ni,ni->n", points - centre, normal)[:, None] * normal
