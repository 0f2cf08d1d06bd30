"""Poses, point clouds and meshes (SI units, z up, quaternions x, y, z, w as in ROS)."""

from __future__ import annotations

import math
from typing import Self

import numpy as np
from pydantic import Field, field_validator, model_validator
from scipy.spatial.transform import Rotation

from .base import Faces, Message, Points, Vector3

UNIT_TOLERANCE = 1e-3


class Pose(Message):
    """A rigid transform: position in metres and orientation as a unit quaternion x, y, z, w."""

    position: Vector3 = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = Field(
        (0.0, 0.0, 0.0, 1.0), description="unit quaternion x, y, z, w"
    )

    @field_validator("orientation")
    @classmethod
    def _unit_quaternion(cls, q: tuple[float, float, float, float]) -> tuple[float, ...]:
        norm = math.sqrt(sum(c * c for c in q))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise ValueError(
                f"quaternion norm is {norm:.6f}; a unit quaternion (x, y, z, w) is required"
            )
        return tuple(c / norm for c in q)

    @classmethod
    def from_matrix(cls, matrix: np.ndarray) -> Pose:
        """The pose of a 4×4 rigid transform."""
        quaternion = Rotation.from_matrix(matrix[:3, :3]).as_quat()
        return cls(position=tuple(matrix[:3, 3]), orientation=tuple(quaternion))

    def rounded(self, decimals: int = 9) -> Pose:
        """This pose with its position (m) and quaternion rounded to `decimals` places: two
        registrations that differ only in the order of multithreaded float sums (about 1e-16)
        give the same pose, and what is planned on it repeats."""
        quaternion = np.round(self.orientation, decimals)
        quaternion /= np.linalg.norm(quaternion)
        return Pose(
            position=tuple(np.round(self.position, decimals)), orientation=tuple(quaternion)
        )

    def matrix(self) -> np.ndarray:
        """The 4×4 homogeneous matrix of this pose."""
        rotation = Rotation.from_quat(self.orientation).as_matrix()
        out = np.eye(4)
        out[:3, :3] = rotation
        out[:3, 3] = self.position
        return out

    def backed_off(self, distance: float) -> Pose:
        """This palm pose `distance` back along its approach axis (the pre-grasp pose)."""
        return Pose.from_matrix(backed_off(self.matrix(), distance))


def vertical(direction: np.ndarray, tolerance: float = 1e-6) -> bool:
    """Whether `direction` points straight up or down (within `tolerance`, the sine of its
    angle to z), where `optical_pose` has no image "up"."""
    unit = direction / np.linalg.norm(direction)
    return bool(np.linalg.norm(np.cross(unit, [0.0, 0.0, 1.0])) < tolerance)


def optical_pose(eye: np.ndarray, target: np.ndarray) -> Pose:
    """The OpenCV optical frame (x right, y down, z forward) at `eye` looking at `target`,
    its image upright (the world's +z up in it)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = Rotation.from_matrix(np.column_stack([right, down, forward]))
    return Pose(position=tuple(eye), orientation=tuple(rotation.as_quat()))


def transformed(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Points (N×3) moved by a 4×4 rigid transform."""
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def backed_off(palm: np.ndarray, distance: float) -> np.ndarray:
    """The 4×4 palm pose `distance` back along its approach axis (its z, toward the object)."""
    out = palm.copy()
    out[:3, 3] -= distance * palm[:3, 2]
    return out


class PointCloud(Message):
    """Points (and optional normals) in the frame named by `frame`."""

    frame: str = Field("world", max_length=128)
    points: Points
    normals: Points | None = None

    @model_validator(mode="after")
    def _normals_match_points(self) -> Self:
        if self.normals is not None and self.normals.shape != self.points.shape:
            raise ValueError(
                f"normals shape {self.normals.shape} differs from points shape {self.points.shape}"
            )
        return self


class TriangleMesh(Message):
    """A triangle mesh: vertices in metres, faces as indices into them."""

    frame: str = Field("world", max_length=128)
    vertices: Points
    faces: Faces

    @model_validator(mode="after")
    def _faces_index_vertices(self) -> Self:
        if self.faces.size and (self.faces.min() < 0 or self.faces.max() >= len(self.vertices)):
            raise ValueError(
                f"face indices span [{self.faces.min()}, {self.faces.max()}] but there are "
                f"{len(self.vertices)} vertices"
            )
        return self
