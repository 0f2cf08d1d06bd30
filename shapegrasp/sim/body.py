"""Link frames and link geometry of a PyBullet multibody, in the URDF's link frames.

PyBullet reports base poses and collision shapes relative to centres of mass; these helpers
convert them to the frames the URDF defines, which is where gripper specs put their vectors.
"""

from __future__ import annotations

import numpy as np
import pybullet
import trimesh
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

BASE = -1


def matrix(position, orientation) -> np.ndarray:
    """The 4×4 transform of a position and an x, y, z, w quaternion."""
    out = np.eye(4)
    out[:3, :3] = Rotation.from_quat(orientation).as_matrix()
    out[:3, 3] = position
    return out


def inertial_offset(client: BulletClient, body: int, link: int) -> np.ndarray:
    """The centre-of-mass frame of `link` in its URDF link frame."""
    info = client.getDynamicsInfo(body, link)
    return matrix(info[3], info[4])


def link_frames(client: BulletClient, body: int, links: list[int]) -> dict[int, np.ndarray]:
    """World transforms of the URDF frames of `links` (BASE for the root) as they are now."""
    frames: dict[int, np.ndarray] = {}
    if BASE in links:
        com = matrix(*client.getBasePositionAndOrientation(body))
        frames[BASE] = com @ np.linalg.inv(inertial_offset(client, body, BASE))
    others = [link for link in links if link != BASE]
    if others:
        states = client.getLinkStates(body, others, computeForwardKinematics=True)
        for link, state in zip(others, states, strict=True):
            frames[link] = matrix(state[4], state[5])
    return frames


def _primitive(geometry: int, dimensions) -> trimesh.Trimesh | None:
    if geometry == pybullet.GEOM_BOX:
        return trimesh.creation.box(dimensions)
    if geometry == pybullet.GEOM_SPHERE:
        return trimesh.creation.icosphere(radius=dimensions[0])
    if geometry in (pybullet.GEOM_CYLINDER, pybullet.GEOM_CAPSULE):
        make = (
            trimesh.creation.cylinder
            if geometry == pybullet.GEOM_CYLINDER
            else (trimesh.creation.capsule)
        )
        return make(radius=dimensions[1], height=dimensions[0])
    return None


def collision_mesh(client: BulletClient, body: int, link: int) -> trimesh.Trimesh | None:
    """The collision geometry of one link as one mesh in its URDF link frame (None if none)."""
    parts, seen = [], set()
    com_in_link = inertial_offset(client, body, link)
    for shape in client.getCollisionShapeData(body, link):
        geometry, dimensions, filename = shape[2], shape[3], shape[4]
        key = (filename, tuple(shape[5]), tuple(shape[6]))
        if key in seen:
            continue  # one entry per convex part of the same file
        seen.add(key)
        if geometry == pybullet.GEOM_MESH:
            mesh = trimesh.load(filename.decode(), force="mesh")
            mesh.apply_transform(np.diag([*dimensions, 1.0]))
        else:
            mesh = _primitive(geometry, dimensions)
        if mesh is not None:
            parts.append(mesh.apply_transform(com_in_link @ matrix(shape[5], shape[6])))
    return trimesh.util.concatenate(parts) if parts else None
