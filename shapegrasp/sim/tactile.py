"""Tactile arrays on gripper links: element layout on the real surface, and their readings.

An element (a PapillArray pillar, a Barrett taxel) is active when the object touches the pad
at the element — a short ray through the element hits the object — and its share of the
pad's contact normal force exceeds the pad's threshold. Each active element adds a square
patch of points where its ray met the object, with normals pointing from the object to the pad.

Where the object's true mesh is given, an element reports where its normal meets that mesh:
PyBullet touches the object's convex decomposition grown by its 1 mm collision margin, which
lies millimetres outside the mesh the camera renders, and a sensor should feel the object the
camera sees, not the simulator's stand-in for it. An element whose normal does not meet that
mesh within `SURFACE_REACH` touches only the stand-in (at a pad's edge, where the object
curves away under a hull that does not): it is not active.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from pybullet_utils.bullet_client import BulletClient

from shapegrasp.geometry.raycast import first_hits, occupied, raycasting_scene
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import PointCloud, TactilePad, TactilePatch, TactileReading
from shapegrasp.schemas.geometry import transformed
from shapegrasp.sim.body import link_frames

STANDOFF = 0.02
"""Rays that place elements start this far outside the pad, m."""
TOUCH_GAP = 0.004
"""An element touches when the object's surface is within this distance of it, m."""
SEAM_TOLERANCE = 0.003
"""A ray landing this much off the pad's median depth went through a seam between convex
parts; its element is placed on the median surface instead, m."""
PATCH_POINTS = 5
"""Points along each side of a patch."""
SURFACE_REACH = 0.012
"""How far past the collision surface an element looks for the true mesh, m: beyond the
largest gap between the two measured on the household objects."""


@dataclass(frozen=True)
class Pad:
    """The elements of one pad, in its link's URDF frame."""

    link: int
    name: str
    centres: np.ndarray
    """E×3 element centres on the surface"""
    normals: np.ndarray
    """E×3 outward unit normals"""
    alongs: np.ndarray
    """E×3 unit row directions, perpendicular to the normals"""
    sizes: np.ndarray
    """E×2 patch size along and across"""
    threshold: float
    force_links: tuple[int, ...]
    """the links whose contacts press the pad: its own and those its spec names"""


def lay_out(
    client: BulletClient, body: int, link: int, spec: TactilePad, force_links: tuple[int, ...] = ()
) -> Pad:
    """Place the grid of `spec` on the collision surface of `link` as PyBullet sees it.

    Rays are cast in the world with the body where it stands; only hits on `link` count.
    """
    frame = link_frames(client, body, [link])[link]
    normal, along = np.array(spec.normal), np.array(spec.along)
    across = np.cross(normal, along)
    rows = (np.arange(spec.rows) - (spec.rows - 1) / 2) * spec.pitch[0]
    cols = (np.arange(spec.cols) - (spec.cols - 1) / 2) * spec.pitch[1]
    grid = np.array([r * along + c * across for r in rows for c in cols]) + spec.centre
    on_link = transformed(grid, frame)
    reach = STANDOFF * (frame[:3, :3] @ normal)
    rays = client.rayTestBatch((on_link + reach).tolist(), (on_link - reach).tolist())
    hit = np.array([ray[0] == body and ray[1] == link for ray in rays])
    if hit.sum() < len(grid) / 2:
        raise InvalidRequest(
            f"tactile pad on {spec.link!r}: {int(len(grid) - hit.sum())} of {len(grid)} "
            "elements miss the link surface; check its centre and normal"
        )
    inverse = np.linalg.inv(frame)
    depth = np.full(len(grid), np.nan)
    normals = np.repeat(normal[None], len(grid), axis=0)
    for i in np.flatnonzero(hit):
        depth[i] = (inverse[:3, :3] @ rays[i][3] + inverse[:3, 3] - grid[i]) @ normal
        normals[i] = inverse[:3, :3] @ rays[i][4]
    seams = ~(np.abs(depth - np.nanmedian(depth)) <= SEAM_TOLERANCE)  # misses are NaN: seams too
    depth[seams], normals[seams] = np.nanmedian(depth), normal
    centres = grid + depth[:, None] * normal
    tangents = along - (normals @ along)[:, None] * normals
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    sizes = np.tile(spec.patch, (len(grid), 1))
    if spec.tip_rows:
        sizes[-spec.tip_rows * spec.cols :] = spec.tip_patch
    return Pad(
        link, spec.link, centres, normals, tangents, sizes, spec.threshold, (link, *force_links)
    )


def _patch(centre, normal, along, size) -> np.ndarray:
    across = np.cross(normal, along)
    steps = np.linspace(-0.5, 0.5, PATCH_POINTS)
    u, v = np.meshgrid(steps * size[0], steps * size[1], indexing="ij")
    return centre + u.reshape(-1, 1) * along + v.reshape(-1, 1) * across


def read(
    client: BulletClient,
    gripper: int,
    target: int,
    pads: list[Pad],
    surface: trimesh.Trimesh | None = None,
) -> TactileReading:
    """The active elements of every pad touching `target`, as patches in the world frame;
    placed on `surface` (the target's true mesh in the world frame now) where given."""
    scene = raycasting_scene(surface) if surface is not None else None
    frames = link_frames(client, gripper, sorted({pad.link for pad in pads}))
    patches: list[TactilePatch] = []
    for pad in pads:
        force = sum(
            c[9] for link in pad.force_links for c in client.getContactPoints(gripper, target, link)
        )
        if force <= 0.0:
            continue
        rotation, origin = frames[pad.link][:3, :3], frames[pad.link][:3, 3]
        centres = pad.centres @ rotation.T + origin
        normals = pad.normals @ rotation.T
        alongs = pad.alongs @ rotation.T
        rays = client.rayTestBatch(  # from inside the pad outwards: the pad itself is not hit
            (centres - normals * TOUCH_GAP).tolist(), (centres + normals * TOUCH_GAP).tolist()
        )
        touching = np.array([i for i, ray in enumerate(rays) if ray[0] == target], int)
        hits = np.array([rays[i][3] for i in touching]).reshape(-1, 3)
        if scene is not None and len(touching):
            starts = centres[touching] - normals[touching] * TOUCH_GAP
            reach, _ = first_hits(scene, starts, normals[touching])
            inside = occupied(scene, starts)  # pressed into the true surface: felt where it is
            found = (reach <= SURFACE_REACH) & ~inside
            hits[found] = starts[found] + reach[found, None] * normals[touching][found]
            felt = found | inside  # the rest touch only PyBullet's stand-in, not the object
            touching, hits = touching[felt], hits[felt]
        if not len(touching) or force / len(touching) < pad.threshold:
            continue
        share = force / len(touching)
        for i, hit in zip(touching, hits, strict=True):
            points = _patch(hit, normals[i], alongs[i], pad.sizes[i])
            cloud = PointCloud(points=points, normals=np.repeat(-normals[i][None], len(points), 0))
            patches.append(TactilePatch(sensor=f"{pad.name}/{i}", force=share, patch=cloud))
    return TactileReading(patches=patches)
