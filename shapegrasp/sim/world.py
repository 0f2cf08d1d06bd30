"""The simulated world (PyBullet, DIRECT mode): a table, one object, a table camera.

World frame z up with the table top at z = 0. The object is placed upright on the table at
(x, y) with a yaw; its ground truth (mesh and pose) is available through `ground_truth_*`
for evaluation only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
import trimesh
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from shapegrasp.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, Pose, RGBDFrame

TABLE_SIZE = (1.2, 0.8, 0.05)
MESH_SUFFIXES = (".obj", ".stl", ".ply")
FAR_FRACTION = 0.999


@dataclass(frozen=True)
class CameraSpec:
    """A RealSense D435-like table camera looking at the object from `distance` metres."""

    width: int = 640
    height: int = 480
    vertical_fov_deg: float = 42.0
    distance: float = 0.60
    eye_height: float = 0.30
    target_height: float = 0.05
    azimuth_deg: float = 180.0
    near: float = 0.05
    far: float = 3.0
    depth_noise_std: float = 0.0

    def intrinsics(self) -> CameraIntrinsics:
        fy = 0.5 * self.height / math.tan(math.radians(self.vertical_fov_deg) / 2)
        return CameraIntrinsics(
            width=self.width, height=self.height, fx=fy, fy=fy,
            cx=(self.width - 1) / 2, cy=(self.height - 1) / 2,
        )  # fmt: skip

    def eye(self, target_xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(eye, target) in the world for an object at `target_xy`."""
        target = np.array([*target_xy, self.target_height])
        rise = self.eye_height - self.target_height
        run = math.sqrt(max(self.distance**2 - rise**2, 1e-6))
        azimuth = math.radians(self.azimuth_deg)
        eye = target + np.array([run * math.cos(azimuth), run * math.sin(azimuth), rise])
        return eye, target


def optical_pose(eye: np.ndarray, target: np.ndarray) -> Pose:
    """The OpenCV optical frame (x right, y down, z forward) at `eye` looking at `target`."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = Rotation.from_matrix(np.column_stack([right, down, forward]))
    return Pose(position=tuple(eye), orientation=tuple(rotation.as_quat()))


def load_mesh(path: Path, scale: float = 1.0) -> trimesh.Trimesh:
    """A mesh file as a single trimesh in metres, or a typed error saying what is wrong."""
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InvalidRequest(f"object {path.name!r} is not a mesh ({', '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise InvalidRequest(f"object file {str(path)!r} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as error:
        raise InvalidRequest(f"object file {path.name!r} is unreadable: {error}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InvalidRequest(f"object file {path.name!r} holds no triangles")
    return mesh.apply_scale(scale)


class SimWorld:
    """One PyBullet world with a table, at most one object, and a table camera."""

    def __init__(self, camera: CameraSpec | None = None, seed: int = 0) -> None:
        self.camera = camera or CameraSpec()
        self.rng = np.random.default_rng(seed)
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setGravity(0, 0, -9.81)
        half = np.array(TABLE_SIZE) / 2
        table_shape = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        table_visual = self.client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.45, 0.35, 1]
        )
        self.table = self.client.createMultiBody(
            0, table_shape, table_visual, basePosition=[0, 0, -half[2]]
        )
        self.object: int | None = None
        self.object_mesh: trimesh.Trimesh | None = None
        self.object_xy = (0.0, 0.0)

    def close(self) -> None:
        self.client.disconnect()

    def load_object(
        self,
        path: Path,
        position: tuple[float, float] = (0.0, 0.0),
        yaw: float = 0.0,
        mass: float = 0.2,
        friction: float = 1.0,
        scale: float = 1.0,
    ) -> int:
        """Place a mesh upright on the table: its lowest point on z = 0, centred at `position`."""
        mesh = load_mesh(Path(path), scale)
        centre = mesh.bounds.mean(axis=0)
        mesh.apply_translation([-centre[0], -centre[1], -mesh.bounds[0, 2]])
        if self.object is not None:
            self.client.removeBody(self.object)
        vertices, faces = mesh.vertices.tolist(), mesh.faces.reshape(-1).tolist()
        collision = self.client.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices)
        visual = self.client.createVisualShape(
            pybullet.GEOM_MESH, vertices=vertices, indices=faces, rgbaColor=[0.2, 0.5, 0.9, 1]
        )
        orientation = self.client.getQuaternionFromEuler([0, 0, yaw])
        self.object = self.client.createMultiBody(
            mass, collision, visual, basePosition=[*position, 0.0], baseOrientation=orientation
        )
        self.client.changeDynamics(self.object, -1, lateralFriction=friction)
        self.object_mesh = mesh
        self.object_xy = position
        return self.object

    def set_object_pose(self, pose: Pose) -> None:
        self.client.resetBasePositionAndOrientation(self.object, pose.position, pose.orientation)

    def settle(self, seconds: float = 1.0) -> None:
        for _ in range(int(seconds * 240)):
            self.client.stepSimulation()

    def capture(self) -> RGBDFrame:
        """An RGB-D frame of the table camera: depth in metres along the optical axis."""
        spec = self.camera
        eye, target = spec.eye(self.object_xy)
        view = self.client.computeViewMatrix(eye.tolist(), target.tolist(), [0, 0, 1])
        projection = self.client.computeProjectionMatrixFOV(
            spec.vertical_fov_deg, spec.width / spec.height, spec.near, spec.far
        )
        _, _, rgba, depth_buffer, _ = self.client.getCameraImage(
            spec.width, spec.height, view, projection, renderer=pybullet.ER_TINY_RENDERER
        )
        buffer = np.reshape(depth_buffer, (spec.height, spec.width))
        depth = spec.far * spec.near / (spec.far - (spec.far - spec.near) * buffer)
        depth[depth >= FAR_FRACTION * spec.far] = np.nan  # nothing within range
        if spec.depth_noise_std > 0:
            depth += self.rng.normal(0.0, spec.depth_noise_std, depth.shape)
        color = np.reshape(rgba, (spec.height, spec.width, 4))[..., :3].astype(np.uint8)
        return RGBDFrame(
            color=color,
            depth=depth.astype(np.float32),
            intrinsics=spec.intrinsics(),
            camera_pose=optical_pose(eye, target),
        )

    def ground_truth_pose(self) -> Pose:
        """The object's pose in the world (evaluation only)."""
        position, orientation = self.client.getBasePositionAndOrientation(self.object)
        return Pose(position=position, orientation=orientation)

    def ground_truth_mesh(self) -> trimesh.Trimesh:
        """The object's mesh in the world frame, as it stands now (evaluation only)."""
        return self.object_mesh.copy().apply_transform(self.ground_truth_pose().matrix())
