"""The solid the evidence supports: what must be inside the object, whatever the prior says.

- The hull of what the camera saw, extruded down to the table (`baselines.convex_hull`): the
  least solid that explains the view, since the object rests on the table.
- Around each place the hand felt the object, the hull of that contact and of the evidence
  within `reach` of it. A contact shows the object reaches that far, and the object's surface
  around it closes it in; but a global hull through contacts spans every concavity between
  them and the view: a cup's handle, felt on its unseen side, would fill the gap between it
  and the body, and a contact behind a screwdriver's shaft makes a wedge of the whole tool.

`Support.distance` is a signed distance to the union of these convex pieces, from each
piece's own (`baselines.hull_distance`): inside, at least that deep; outside, at most that far.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import QhullError, cKDTree

from shapegrasp.services.completion.baselines import convex_hull, hull_distance

MIN_VOLUME = 1e-9
"""A local hull smaller than this (m³, a 1 mm cube) is flat: it supports nothing."""


def touch_hulls(evidence: np.ndarray, touched: np.ndarray, reach: float) -> list[trimesh.Trimesh]:
    """Per touched point, the convex hull of it and of the `evidence` points (seen or touched)
    within `reach`; none where those points span no volume."""
    if not len(touched):
        return []
    near = cKDTree(evidence).query_ball_point(touched, reach)
    hulls = []
    for point, rows in zip(touched, near, strict=True):
        piece = np.concatenate([evidence[rows], point[None]])
        if len(piece) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(piece)
        except QhullError:  # all in a plane or on a line
            continue
        if hull.is_watertight and hull.volume > MIN_VOLUME:
            hulls.append(hull)
    return hulls


class Support:
    """The union of the seen hull and the touch hulls, as a signed distance and a box."""

    def __init__(self, seen: np.ndarray, touched: np.ndarray, reach: float) -> None:
        self.seen_hull = convex_hull(seen)
        self.pieces = [
            self.seen_hull,
            *touch_hulls(np.concatenate([seen, touched]), touched, reach),
        ]
        self._distances = [hull_distance(piece) for piece in self.pieces]
        self.low = np.min([piece.bounds[0] for piece in self.pieces], axis=0)
        self.high = np.max([piece.bounds[1] for piece in self.pieces], axis=0)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the supported solid (negative inside), m."""
        return np.min([distance(points) for distance in self._distances], axis=0)

    def seen_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the hull of what the camera saw alone, m."""
        return self._distances[0](points)
