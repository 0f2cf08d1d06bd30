"""Grasp candidates of Algorithm 1 and their cheap geometric rejection.

For each sampled surface point s with outward normal n and each approach distance d, the
palm sits at p = s + d·n with its +z (the approach axis) along −n, turned about that axis by
each of `rotations` angles in [0, π). A grasp from above that would reach below the table
stops a few mm over it instead. Before any physics, a candidate is rejected when the
open hand's body, at the start pose (pre-grasp, further out) or at the grasp pose, reaches below
the table, at the start pose reaches into the object, or at either reaches into a neighbour
(another object on the table).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.geometry.raycast import first_hits, occupied, raycasting_scene, signed_distance
from shapegrasp.schemas import MOTION

TABLE_CLEARANCE = 0.002
"""A hand whose lowest point is lower than this at the grasp pose hits the table, m."""
OBJECT_CLEARANCE = 0.001
"""Hand points deeper than this inside the object at the start pose collide with it, m."""
TABLE_STOP = 0.003
"""A grasp from above stops with the hand this high over the table, m (a real compliant
grasp of a low object stops a few mm short of it)."""
MAX_STOP_BACKOFF = 0.05
"""A grasp from above backs off at most this far to stop over the table, m."""
FROM_ABOVE = 0.5
"""Approach axes at least this steeply downward (cosine with −z) count as from above."""
CLOSING_INSET = 0.01
"""The fingers close this far short of their tips' reach along the approach, m."""
COM_FALLOFF = 0.03
"""The closing score falls by 1/e per this distance of the closing line from the centre of
mass, m."""


@dataclass(frozen=True)
class OpenHand:
    """The hand in its palm frame, the fingers in a pre-shape, for geometric rejection."""

    surface: np.ndarray
    """points sampled on its links' surfaces"""
    hull: np.ndarray
    """its links' convex-hull vertices: its extreme points in every direction, exactly (over
    the closing motion too, for a hand that must clear the table while it closes)"""


@dataclass(frozen=True)
class Candidates:
    """N palm poses (4×4, world) with their surface point, normal and approach distance."""

    poses: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    distances: np.ndarray


def _approach_frames(normals: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotations (N×3×3) whose z is −normal, turned by `angles` about it.

    At angle 0 the palm's y (the axis a parallel gripper closes along) is horizontal, so a
    side grasp on an upright object closes across it, not from its top to its bottom.
    """
    z = -normals
    helper = np.where(np.abs(z[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    y = np.cross(helper, z)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    base = np.stack([x, y, z], axis=2)
    return base @ Rotation.from_euler("z", angles[:, None]).as_matrix()


def generate(
    mesh: trimesh.Trimesh, samples: int, distances: list[float], rotations: int, seed: int
) -> Candidates:
    """Every (point, distance, rotation) combination on `samples` even surface samples."""
    points, faces = trimesh.sample.sample_surface_even(mesh, samples, seed=seed)
    normals = mesh.face_normals[faces]
    angles = np.pi * np.arange(rotations) / rotations
    grid = np.array(np.meshgrid(np.arange(len(points)), distances, angles, indexing="ij"))
    index, distance, angle = (g.reshape(-1) for g in grid)
    index = index.astype(int)
    poses = np.tile(np.eye(4), (len(index), 1, 1))
    poses[:, :3, :3] = _approach_frames(normals[index], angle)
    poses[:, :3, 3] = points[index] + distance[:, None] * normals[index]
    return Candidates(poses, points[index], normals[index], distance)


def depth_inside(
    scene: o3d.t.geometry.RaycastingScene, bounds: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """How deep each point is inside the mesh of `scene` and `bounds` (negative outside); only
    points within its bounding box are queried, since no point outside the box can be inside."""
    depth = np.full(len(points), -np.inf)
    boxed = np.all((points > bounds[0]) & (points < bounds[1]), axis=1)
    depth[boxed] = -signed_distance(scene, points[boxed])
    return depth


def start_poses(poses: np.ndarray) -> np.ndarray:
    """The poses moved back along their approach axes to where the hand starts."""
    out = poses.copy()
    out[:, :3, 3] -= MOTION.pre_grasp_distance * poses[:, :3, 2]
    return out


class Rejector:
    """Vectorised collision tests of the open hand against table (its exact lowest point),
    mesh and neighbours (its sampled points)."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        hand: OpenHand,
        neighbours: dict[str, trimesh.Trimesh] | None = None,
    ) -> None:
        self.scene = raycasting_scene(mesh)
        self.bounds = mesh.bounds
        self.neighbours = {
            name: (raycasting_scene(n), n.bounds) for name, n in (neighbours or {}).items()
        }
        """each neighbour's raycasting scene and bounds, by name"""
        self.hand = hand.surface
        """hand surface points in the palm frame, open"""
        self.hull = hand.hull
        """the open hand's convex-hull vertices in the palm frame: its lowest point is one"""

    def _depth(self, points: np.ndarray) -> np.ndarray:
        return depth_inside(self.scene, self.bounds, points)

    def _in_world(self, poses: np.ndarray) -> np.ndarray:
        return np.einsum("nij,kj->nki", poses[:, :3, :3], self.hand) + poses[:, None, :3, 3]

    def lowest(self, poses: np.ndarray) -> np.ndarray:
        """The height of the open hand's lowest point at each palm pose (`OpenHand.hull`), m:
        exact, as the robot's collision check sees the hand (surface samples miss a curved
        fingertip's)."""
        return (self.hull @ poses[:, 2, :3].T).min(axis=0) + poses[:, 2, 3]

    def stopped_over_the_table(self, candidates: Candidates) -> Candidates:
        """Candidates from above whose open hand would reach below the table, backed off along
        their approach just far enough to stop `TABLE_STOP` over it (and those that become
        the same pose, once); others are left for `reasons` to judge."""
        poses, distances = candidates.poses.copy(), candidates.distances.copy()
        lowest = self.lowest(poses)
        downward = -poses[:, 2, 2]
        backoff = (TABLE_STOP - lowest) / np.maximum(downward, 1e-9)
        stop = (lowest < TABLE_CLEARANCE) & (downward >= FROM_ABOVE)
        stop &= backoff <= MAX_STOP_BACKOFF
        poses[stop, :3, 3] -= backoff[stop, None] * poses[stop, :3, 2]
        distances[stop] += backoff[stop]
        _, first = np.unique(np.round(poses.reshape(len(poses), -1), 5), axis=0, return_index=True)
        keep = np.sort(first)
        return Candidates(
            poses[keep], candidates.points[keep], candidates.normals[keep], distances[keep]
        )

    def closing_scores(self, poses: np.ndarray, center_of_mass: np.ndarray) -> np.ndarray:
        """A cheap score in [0, 1] per palm pose, for simulating the likelier grasps first.

        The fingers close along the palm's y axis at the depth their tips reach (the open
        hand's farthest points along the approach, less `CLOSING_INSET`). Two rays along that
        line, one from each side of the open hand, find where the fingers would touch: the
        score is the antipodality of the two surface normals there (1 when both face the
        fingers squarely) times a falloff with the line's distance from the centre of mass.
        Zero when a ray misses (nothing to close on) or starts inside (wider than the hand).
        """
        reach = self.hand[:, 2].max() - CLOSING_INSET
        half_open = np.abs(self.hand[:, 1]).max()
        axes = poses[:, :3, 1]
        centres = poses[:, :3, 3] + reach * poses[:, :3, 2]
        starts = np.concatenate([centres + half_open * axes, centres - half_open * axes])
        directions = np.concatenate([-axes, axes])
        t, normals = first_hits(self.scene, starts, directions)
        t, normals = t.reshape(2, -1), normals.reshape(2, -1, 3)
        inside = occupied(self.scene, starts).reshape(2, -1).any(axis=0)
        touches = np.all(t < half_open, axis=0) & ~inside
        facing = np.einsum("nj,nj->n", normals[0], axes) * -np.einsum("nj,nj->n", normals[1], axes)
        antipodal = np.clip(facing, 0.0, 1.0)
        offset = center_of_mass - centres
        off_line = np.linalg.norm(
            offset - np.einsum("nj,nj->n", offset, axes)[:, None] * axes, axis=1
        )
        return np.where(touches, antipodal * np.exp(-off_line / COM_FALLOFF), 0.0)

    def reasons(self, poses: np.ndarray) -> list[str | None]:
        """Why each candidate is rejected before physics, or None to simulate it."""
        at_start = start_poses(poses)
        starts = self._in_world(at_start)
        table = self.lowest(poses) < TABLE_CLEARANCE
        table_start = self.lowest(at_start) < TABLE_CLEARANCE
        depth = self._depth(starts.reshape(-1, 3))
        inside = depth.reshape(len(poses), -1).max(axis=1) > OBJECT_CLEARANCE
        at_grasp = self._in_world(poses).reshape(-1, 3)
        neighbour: list[str | None] = [None] * len(poses)
        for name, (scene, bounds) in self.neighbours.items():
            deepest = np.maximum(
                depth_inside(scene, bounds, starts.reshape(-1, 3)),
                depth_inside(scene, bounds, at_grasp),
            )
            for i in np.flatnonzero(deepest.reshape(len(poses), -1).max(axis=1) > OBJECT_CLEARANCE):
                neighbour[i] = neighbour[i] or name
        out: list[str | None] = []
        for below, below_start, hits, other in zip(
            table, table_start, inside, neighbour, strict=True
        ):
            if below or below_start:
                out.append("hand hits the table")
            elif hits:
                out.append("hand hits the object at the start pose")
            elif other is not None:
                out.append(f"hand hits the neighbour {other}")
            else:
                out.append(None)
        return out
