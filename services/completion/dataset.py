"""Training data for the shape prior, made here: procedural shapes, pybullet_data meshes and
the train split of the real household meshes.

Each training instance is a shape at a random yaw with surface samples (points, outward
normals) and space samples (points, signed distance) in the shape's upright frame. Household
objects come in their natural resting poses on the table (as they lie in the set, and their
likely stable poses) with a scale jitter; the test split (household.py) is never used.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from shapegrasp.geometry.raycast import raycasting_scene, signed_distance
from shapegrasp.services.completion import household
from shapegrasp.services.completion.shapes import Shape, random_shape
from shapegrasp.services.completion.surface import extract

RANDOM_URDFS = Path(pybullet_data.getDataPath()) / "random_urdfs"
TRAIN_URDFS = range(0, 800)
"""pybullet_data random_urdfs used for training; 900–999 are held out for testing."""
TEST_URDFS = range(900, 1000)
MESH_PITCH = 0.003
REST_POSE_PROBABILITY = 0.15
"""Stable poses at least this likely (trimesh's estimate) count as natural resting poses."""
SCALE_JITTER = (0.85, 1.15)


@dataclass
class Instance:
    """Samples of one shape in its upright frame, metres."""

    name: str
    surface: np.ndarray
    normals: np.ndarray
    points: np.ndarray
    sdf: np.ndarray


def standing(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """`mesh` moved to rest on z = 0, its bounding box centred on the z axis."""
    centre = mesh.bounds.mean(axis=0)
    return mesh.apply_translation([-centre[0], -centre[1], -mesh.bounds[0, 2]])


def upright_mesh(mesh: trimesh.Trimesh, size: float) -> trimesh.Trimesh:
    """`mesh` scaled so its largest side is `size`, centred on z, resting on z = 0."""
    mesh = mesh.copy()
    mesh.apply_scale(size / mesh.extents.max())
    return standing(mesh)


def urdf_mesh(index: int) -> trimesh.Trimesh | None:
    """random_urdfs mesh `index`, or None where it is missing or not a closed solid."""
    path = RANDOM_URDFS / f"{index:03d}" / f"{index:03d}.obj"
    mesh = trimesh.load(path, force="mesh") if path.is_file() else None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or not mesh.is_watertight:
        return None
    return mesh


def resting_poses(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """The mesh as it lies, then in each stable pose likely enough, each standing on z = 0."""
    transforms, probabilities = trimesh.poses.compute_stable_poses(mesh, n_samples=1)
    poses = [standing(mesh.copy())]
    for transform in transforms[probabilities >= REST_POSE_PROBABILITY][:2]:
        poses.append(standing(mesh.copy().apply_transform(transform)))
    return poses


def shape_mesh(shape: Shape) -> trimesh.Trimesh:
    e = shape.half_extent
    return extract(shape.sdf, [-e, -e, -0.01], [e, e, 2 * e + 0.01], MESH_PITCH)


def mesh_sdf(mesh: trimesh.Trimesh):
    """A signed distance function of a watertight mesh (Open3D raycasting)."""
    scene = raycasting_scene(mesh)
    return lambda points: signed_distance(scene, points)


def sample(
    name: str,
    mesh: trimesh.Trimesh,
    sdf,
    rng: np.random.Generator,
    surface_count: int = 3000,
    space_count: int = 6000,
) -> Instance:
    """Surface and space samples of one shape, turned by a random yaw."""
    surface, faces = trimesh.sample.sample_surface(mesh, surface_count, seed=rng)
    normals = mesh.face_normals[faces]
    near = np.concatenate(
        [
            surface[: space_count // 3] + rng.normal(0, 0.004, (space_count // 3, 3)),
            surface[: space_count // 3] + rng.normal(0, 0.02, (space_count // 3, 3)),
        ]
    )
    reach = mesh.extents.max() / 2 + 0.05
    far = rng.uniform(
        [-reach, -reach, -0.02], [reach, reach, 2 * reach], (space_count - len(near), 3)
    )
    points = np.concatenate([near, far])
    values = sdf(points)
    turn = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)).as_matrix()
    return Instance(name, surface @ turn.T, normals @ turn.T, points @ turn.T, values)


def household_set(per_object: int, rng: np.random.Generator) -> list[Instance]:
    """`per_object` instances of every household train object: resting poses in turn, each
    with a random yaw and scale."""
    instances: list[Instance] = []
    if per_object == 0:
        return instances
    for name in tqdm(household.names("train"), desc="household meshes", unit="mesh"):
        poses = resting_poses(household.mesh(name))
        for copy in range(per_object):
            mesh = standing(poses[copy % len(poses)].copy().apply_scale(rng.uniform(*SCALE_JITTER)))
            instances.append(sample(f"{name}-{copy}", mesh, mesh_sdf(mesh), rng))
    return instances


def training_set(
    procedural: int,
    urdfs: int,
    seed: int,
    household_copies: int = 0,
) -> list[Instance]:
    """`procedural` random shapes, `urdfs` random_urdfs meshes (4–30 cm) and
    `household_copies` instances of each household train object, sampled."""
    rng = np.random.default_rng(seed)
    instances = []
    for index in tqdm(range(procedural), desc="procedural shapes", unit="shape"):
        shape = random_shape(rng, index)
        instances.append(sample(shape.name, shape_mesh(shape), shape.sdf, rng))
    bar = tqdm(total=urdfs, desc="pybullet_data meshes", unit="mesh")
    for index in rng.permutation(np.array(TRAIN_URDFS)):
        if bar.n == urdfs:
            break
        if (found := urdf_mesh(int(index))) is None:
            continue
        mesh = upright_mesh(found, rng.uniform(0.06, 0.25))
        instances.append(sample(f"urdf-{index:03d}", mesh, mesh_sdf(mesh), rng))
        bar.update()
    bar.close()
    return instances + household_set(household_copies, rng)


def stack(instances: list[Instance]) -> dict[str, np.ndarray]:
    """The instances as float32 arrays, one row per instance."""
    return {
        "surface": np.stack([i.surface for i in instances]).astype(np.float32),
        "normals": np.stack([i.normals for i in instances]).astype(np.float32),
        "points": np.stack([i.points for i in instances]).astype(np.float32),
        "sdf": np.stack([i.sdf for i in instances]).astype(np.float32),
        "names": np.array([i.name for i in instances]),
    }
