"""The solid the evidence supports: what must be inside the object, whatever the prior says.

- The hull of what the camera saw, extruded down to the table (`baselines.convex_hull`): the
  least solid that explains the view, since the object rests on the table.
- Around each place the hand felt the object (a group of nearby contacts), the hull of those
  contacts and of the evidence within `reach` of them. A contact shows the object reaches
  that far, and the object's surface around it closes it in; but a global hull through
  contacts spans every concavity between them and the view: a cup's handle, felt on its
  unseen side, would fill the gap between it and the body, and a contact behind a
  screwdriver's shaft makes a wedge of the whole tool.

- Behind each point the camera saw, along the camera's ray, a skin `skin_depth` thick: a
  seen point lies on material. Where the view's hull ends at a seen surface (the inner face
  of a cup's far wall, seen through its opening), nothing else puts solid behind it, and a
  wall thinner than the meshing grid drops out of the mesh: the completed cup would lose its
  far rim, and grasps planned on it would close on the rim that is there.

`Support.distance` is a signed distance to the union of these pieces, from each piece's own
(`baselines.hull_distance`; the skin's, to balls along the rays): inside, at least that deep;
outside, at most that far. A local piece counts only within `NEAR` of its box: beyond, it is
farther than that.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import QhullError, cKDTree

from shapegrasp.services.completion.baselines import convex_hull, hull_distance

MIN_VOLUME = 1e-9
"""A local hull smaller than this (m³, a 1 mm cube) is flat: it supports nothing."""
NEAR = 0.01
"""A local piece's distance is evaluated within this margin of its box only (m): farther, no
zero crossing of the shape's surface can depend on it."""
CONTACT_LINK = 0.01
"""Contacts this near one another (a pad's elements, m) bound the shape with one local hull:
a hull per element would multiply the distance evaluations for the same solid."""


def contact_groups(touched: np.ndarray, link: float = CONTACT_LINK) -> list[np.ndarray]:
    """The touched points split into groups, each linked by steps of at most `link`."""
    if not len(touched):
        return []
    pairs = cKDTree(touched).query_pairs(link, output_type="ndarray")
    links = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), (len(touched),) * 2)
    count, label = connected_components(links, directed=False)
    return [touched[label == group] for group in range(count)]


def touch_hulls(evidence: np.ndarray, touched: np.ndarray, reach: float) -> list[trimesh.Trimesh]:
    """Per group of touched points (`contact_groups`), the convex hull of it and of the
    `evidence` points (seen or touched) within `reach` of one of them; none where those
    points span no volume."""
    tree = cKDTree(evidence)
    hulls = []
    for group in contact_groups(touched):
        near = np.unique(np.concatenate(tree.query_ball_point(group, reach))).astype(int)
        piece = evidence[near]  # the group's own points among them
        if len(piece) < 4:
            continue
        try:
            hull = trimesh.convex.convex_hull(piece)
        except QhullError:  # all in a plane or on a line
            continue
        if hull.is_watertight and hull.volume > MIN_VOLUME:
            hulls.append(hull)
    return hulls


def skin_balls(seen: np.ndarray, viewpoint: np.ndarray, depth: float) -> tuple[np.ndarray, float]:
    """(centres, radius) of balls that fill the first `depth` behind each seen point along
    the ray from `viewpoint`, none reaching in front of it: two per point, a radius apart."""
    radius = depth / 2.5
    rays = seen - viewpoint
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return np.concatenate([seen + radius * rays, seen + (depth - radius) * rays]), radius


class Support:
    """The union of the seen hull, the touch hulls and the seen skin, as a signed distance and
    a box."""

    def __init__(
        self,
        seen: np.ndarray,
        touched: np.ndarray,
        reach: float,
        viewpoint: np.ndarray | None = None,
        skin_depth: float = 0.0,
        also_seen: np.ndarray | None = None,
    ) -> None:
        """`viewpoint`: where the camera that saw `seen` was (no skin without it);
        `also_seen`: what other views saw (the wrist camera's), in the hull but without skin
        (the skin is that of the camera at `viewpoint`)."""
        every_view = seen if also_seen is None else np.concatenate([seen, also_seen])
        self.seen_hull = convex_hull(every_view)
        self.seen_distance = hull_distance(self.seen_hull)
        """Signed distance to the hull of what the cameras saw alone, m."""
        local = touch_hulls(np.concatenate([every_view, touched]), touched, reach)
        self._local = [
            (piece.bounds[0] - NEAR, piece.bounds[1] + NEAR, hull_distance(piece))
            for piece in local
        ]
        pieces = [self.seen_hull.bounds, *(piece.bounds for piece in local)]
        self._skin: tuple[cKDTree, float] | None = None
        if viewpoint is not None and skin_depth > 0.0:
            centres, radius = skin_balls(seen, viewpoint, skin_depth)
            self._skin = (cKDTree(centres), radius)
            pieces.append(np.array([centres.min(axis=0) - radius, centres.max(axis=0) + radius]))
        self.low = np.min([bounds[0] for bounds in pieces], axis=0)
        self.high = np.max([bounds[1] for bounds in pieces], axis=0)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance to the supported solid (negative inside), m."""
        distance = self.seen_distance(points)
        for low, high, to_piece in self._local:
            near = np.all((points >= low) & (points <= high), axis=1)
            distance[near] = np.minimum(distance[near], to_piece(points[near]))
        if self._skin is not None:
            tree, radius = self._skin
            to_ball = tree.query(points, distance_upper_bound=NEAR + radius)[0] - radius
            distance = np.minimum(distance, to_ball)
        return distance
