"""The simulated world (PyBullet, DIRECT mode): a table, its objects, a table camera.

World frame z up with the table top at z = 0. Each object is placed upright on the table at
(x, y) with a yaw; one of them is the target (`select`), which `object` and the
`ground_truth_*` (evaluation only) speak of.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet
import trimesh
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from shapegrasp.geometry.meshes import load_mesh
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import CameraIntrinsics, CameraView, Pose, RGBDFrame
from shapegrasp.schemas.geometry import optical_pose, transformed, vertical
from shapegrasp.sim.collision import convex_parts
from shapegrasp.sim.depth_model import ActiveStereo, active_stereo_depth

TABLE_SIZE = (1.2, 0.8, 0.05)
BIN_DEPTH = -1.0
"""m: where an object let go of beside the table rests, in the bin there"""
FAR_FRACTION = 0.999
STILL = (0.002, 0.02)
"""an object moving slower than this (m/s, rad/s) is at rest"""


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
    depth_model: ActiveStereo | None = None
    """how the camera measures depth; None: perfect depth"""

    def intrinsics(self) -> CameraIntrinsics:
        return CameraIntrinsics.from_field_of_view(self.width, self.height, self.vertical_fov_deg)

    def eye(self, target_xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """(eye, target) in the world for an object at `target_xy`."""
        target = np.array([*target_xy, self.target_height])
        rise = self.eye_height - self.target_height
        run = math.sqrt(max(self.distance**2 - rise**2, 1e-6))
        azimuth = math.radians(self.azimuth_deg)
        eye = target + np.array([run * math.cos(azimuth), run * math.sin(azimuth), rise])
        return eye, target


def projection(intrinsics: CameraIntrinsics, near: float, far: float) -> list[float]:
    """The OpenGL projection (column-major, as PyBullet takes it) of pinhole `intrinsics`,
    whose pixel (0, 0) is the centre of the top-left pixel."""
    k, w, h = intrinsics, intrinsics.width, intrinsics.height
    rows = np.array(
        [
            [2 * k.fx / w, 0.0, 1 - (2 * k.cx + 1) / w, 0.0],
            [0.0, 2 * k.fy / h, (2 * k.cy + 1) / h - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return rows.T.reshape(-1).tolist()


@dataclass(frozen=True)
class View:
    """A virtual camera for pictures of the scene (not a sensor)."""

    eye: tuple[float, float, float] = (0.45, -0.45, 0.40)
    target: tuple[float, float, float] = (0.0, 0.0, 0.06)
    width: int = 800
    height: int = 600
    vertical_fov_deg: float = 40.0


OBJECT_COLOURS = (
    (0.2, 0.5, 0.9),
    (0.9, 0.35, 0.2),
    (0.25, 0.75, 0.3),
    (0.85, 0.75, 0.2),
    (0.6, 0.3, 0.8),
    (0.2, 0.75, 0.75),
    (0.9, 0.45, 0.65),
    (0.5, 0.5, 0.5),
)
"""each object's colour, in the order they are loaded: neighbours differ, as real ones mostly
do (the first is the colour a lone object always had)"""


@dataclass
class Body:
    """One object in the world: its PyBullet body and its mesh in the object frame."""

    body: int
    name: str
    mesh: trimesh.Trimesh
    placement: np.ndarray
    """the file's frame in the object frame: the mesh is re-centred on loading"""
    centre_of_mass: np.ndarray = field(default_factory=lambda: np.zeros(3))


class SimWorld:
    """One PyBullet world with a table, its objects, and a table camera.

    The object frame is the mesh frame after placement (origin at the bottom centre of its
    bounding box); PyBullet tracks the centre of mass, so poses are converted both ways.
    Contact pairs are kept in a fixed order, whatever pairs came and went before, which an
    exact replay from a saved state needs (the planner scores every candidate from one).
    """

    TIME_STEP = 1.0 / 240.0

    def __init__(self, camera: CameraSpec | None = None, seed: int = 0) -> None:
        self.camera = camera or CameraSpec()
        self.rng = np.random.default_rng(seed)
        self.client = BulletClient(connection_mode=pybullet.DIRECT)
        self.client.setGravity(0, 0, -9.81)
        self.client.setTimeStep(self.TIME_STEP)
        self.client.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        half = np.array(TABLE_SIZE) / 2
        table_shape = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        table_visual = self.client.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.45, 0.35, 1]
        )
        self.table = self.client.createMultiBody(
            0, table_shape, table_visual, basePosition=[0, 0, -half[2]]
        )
        self.bodies: list[Body] = []
        self.target = 0
        """which of `bodies` `object` and the ground truth speak of"""
        self.object_xy = (0.0, 0.0)
        self.camera_eye, self.camera_target = np.zeros(3), np.zeros(3)
        """where the table camera is and the point it looks at, world (`point_camera`)"""
        self.placed_camera: CameraView | None = None
        """a camera placed by its pose and intrinsics (`place_camera`) instead"""
        self.point_camera(self.object_xy)

    def close(self) -> None:
        self.client.disconnect()

    @property
    def object(self) -> int | None:
        """The target's PyBullet body; None before any object is loaded."""
        return self.bodies[self.target].body if self.bodies else None

    @property
    def object_mesh(self) -> trimesh.Trimesh:
        return self.bodies[self.target].mesh

    @property
    def placement(self) -> np.ndarray:
        return self.bodies[self.target].placement

    def select(self, index: int) -> None:
        """Make `bodies[index]` the target."""
        self.target = index

    def load_object(
        self,
        path: Path,
        position: tuple[float, float] = (0.0, 0.0),
        yaw: float = 0.0,
        mass: float = 0.2,
        friction: float = 1.0,
        scale: float = 1.0,
        keep: bool = False,
    ) -> int:
        """Place a mesh upright on the table: its lowest point on z = 0, centred at `position`,
        and make it the target; every object before it is removed unless `keep`.

        Collision is the mesh's cached convex decomposition; the centre of mass is the
        centroid of the solid when the mesh is watertight, else of its bounding box.
        """
        mesh = load_mesh(Path(path), scale)
        centre = mesh.bounds.mean(axis=0)
        placement = np.eye(4)
        placement[:3, 3] = [-centre[0], -centre[1], -mesh.bounds[0, 2]]
        mesh.apply_transform(placement)
        if not keep:
            for body in self.bodies:
                self.client.removeBody(body.body)
            self.bodies = []
        com = mesh.center_mass if mesh.is_watertight else mesh.bounds.mean(0)
        offset = (-com).tolist()
        collision = self.client.createCollisionShape(
            pybullet.GEOM_MESH, fileName=str(convex_parts(mesh)), collisionFramePosition=offset
        )
        visual = self.client.createVisualShape(
            pybullet.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.reshape(-1).tolist(),
            rgbaColor=[*OBJECT_COLOURS[len(self.bodies) % len(OBJECT_COLOURS)], 1],
            visualFramePosition=offset,
        )
        body = self.client.createMultiBody(mass, collision, visual)
        self.client.changeDynamics(  # anchored friction: a still grip does not creep
            body,
            -1,
            lateralFriction=friction,
            rollingFriction=1e-4,
            spinningFriction=1e-3,
            frictionAnchor=1,
        )
        names = [b.name for b in self.bodies]
        name = Path(path).stem
        name = f"{name} #{names.count(name) + 1}" if name in names else name
        self.bodies.append(Body(body, name, mesh, placement, com))
        self.select(len(self.bodies) - 1)
        if not keep:
            self.object_xy = position
            self.point_camera(position)
        orientation = Rotation.from_euler("z", yaw).as_quat()
        self.set_object_pose(Pose(position=(*position, 0.0), orientation=tuple(orientation)))
        return body

    def set_object_pose(self, pose: Pose, index: int | None = None) -> None:
        """Teleport the target (or `bodies[index]`) so that its frame is at `pose` (at rest)."""
        body = self.bodies[self.target if index is None else index]
        com = pose.matrix() @ np.append(body.centre_of_mass, 1.0)
        self.client.resetBasePositionAndOrientation(body.body, com[:3], pose.orientation)
        self.client.resetBaseVelocity(body.body, [0, 0, 0], [0, 0, 0])

    def knock_over(self, direction: np.ndarray) -> None:
        """Tip the object over onto its side, its top falling along the horizontal
        `direction`, and let it come to rest (a test hook's clumsy approach)."""
        heading = np.array([direction[0], direction[1], 0.0])
        heading /= np.linalg.norm(heading)
        tip = Rotation.from_rotvec(np.cross([0.0, 0.0, 1.0], heading) * np.pi / 2)
        now = self.ground_truth_pose().matrix()
        turned = tip.as_matrix() @ now[:3, :3]
        corners = self.object_mesh.vertices @ turned.T
        height = float(np.ptp(self.object_mesh.vertices @ now[2, :3]))  # as it stands now
        centre = now[:3, 3] + heading * height / 2
        position = np.array([*centre[:2], 0.0]) - [
            *corners[:, :2].mean(axis=0),
            corners[:, 2].min(),
        ]
        quaternion = Rotation.from_matrix(turned).as_quat()
        self.set_object_pose(Pose(position=tuple(position), orientation=tuple(quaternion)))
        self.settle(1.0)

    def settle(self, seconds: float = 1.0) -> None:
        for _ in range(int(seconds / self.TIME_STEP)):
            self.client.stepSimulation()

    def come_to_rest(self, at_least: float = 0.5, at_most: float = 5.0) -> None:
        """Step until every object is still (`STILL`), `at_least` seconds and at most
        `at_most`: an object placed upright on a base it cannot stand on topples first, as it
        would have before a real camera saw the table."""
        self.settle(at_least)
        waited = at_least
        while waited < at_most and not self._still():
            self.settle(0.1)
            waited += 0.1

    def _still(self) -> bool:
        for placed in self.bodies:
            linear, angular = self.client.getBaseVelocity(placed.body)
            if np.linalg.norm(linear) > STILL[0] or np.linalg.norm(angular) > STILL[1]:
                return False
        return True

    def render(
        self,
        eye: np.ndarray,
        target: np.ndarray,
        width: int,
        height: int,
        vertical_fov_deg: float,
        near: float = 0.05,
        far: float = 3.0,
        up: tuple[float, float, float] = (0.0, 0.0, 1.0),
        projection: list[float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(RGB uint8 H×W×3, depth buffer H×W in [0, 1]) from TinyRenderer, which is headless;
        `projection` (OpenGL, column-major) replaces the one of the field of view."""
        view = self.client.computeViewMatrix(list(eye), list(target), list(up))
        if projection is None:
            projection = self.client.computeProjectionMatrixFOV(
                vertical_fov_deg, width / height, near, far
            )
        _, _, rgba, depth_buffer, _ = self.client.getCameraImage(
            width,
            height,
            view,
            projection,
            renderer=pybullet.ER_TINY_RENDERER,
            lightDirection=[0.4, -0.6, 1.0],
            shadow=1,
        )
        color = np.reshape(rgba, (height, width, 4))[..., :3].astype(np.uint8)
        return color, np.reshape(depth_buffer, (height, width))

    def picture(self, view: View | None = None) -> np.ndarray:
        """An RGB picture of the scene from `view` (a 3/4 view of the table by default)."""
        view = view or View()
        color, _ = self.render(
            np.array(view.eye),
            np.array(view.target),
            view.width,
            view.height,
            view.vertical_fov_deg,
        )
        return color

    def point_camera(self, target_xy: tuple[float, float]) -> None:
        """Place the table camera as `CameraSpec` says for an object at `target_xy`."""
        self.placed_camera = None
        self.camera_eye, self.camera_target = self.camera.eye(target_xy)

    def place_camera(self, view: CameraView) -> None:
        """Stand the table camera at `view`'s pose, projecting with its intrinsics."""
        self.placed_camera = view
        self.camera_eye = np.array(view.pose.position)
        self.camera_target = self.camera_eye + view.pose.matrix()[:3, 2]

    def aim_camera(self, target: np.ndarray) -> None:
        """Turn the table camera where it stands (a pan-tilt head) to look at `target`."""
        if vertical(np.asarray(target, dtype=float) - self.camera_eye):
            raise InvalidRequest("the table camera cannot turn to look straight up or down")
        self.camera_target = np.asarray(target, dtype=float)
        if self.placed_camera is not None:
            pose = optical_pose(self.camera_eye, self.camera_target)
            self.placed_camera = self.placed_camera.model_copy(update={"pose": pose})

    def capture(self) -> RGBDFrame:
        """An RGB-D frame of the table camera: depth in metres along the optical axis."""
        if self.placed_camera is not None:
            view = self.placed_camera
            return self.capture_from(view.pose.matrix(), view.intrinsics)
        return self.capture_from(optical_pose(self.camera_eye, self.camera_target).matrix())

    def capture_from(
        self, optical: np.ndarray, intrinsics: CameraIntrinsics | None = None
    ) -> RGBDFrame:
        """An RGB-D frame of a camera with the table camera's depth model at `optical`, with
        `intrinsics` (default: the table camera's).

        `optical` is the OpenCV optical frame in the world (x right, y down, z forward).
        """
        spec = self.camera
        eye, forward, down = optical[:3, 3], optical[:3, 2], optical[:3, 1]
        size = (
            (spec.width, spec.height)
            if intrinsics is None
            else (intrinsics.width, intrinsics.height)
        )
        color, buffer = self.render(
            eye,
            eye + forward,
            *size,
            spec.vertical_fov_deg,
            spec.near,
            spec.far,
            up=tuple(-down),
            projection=None if intrinsics is None else projection(intrinsics, spec.near, spec.far),
        )
        intrinsics = intrinsics or spec.intrinsics()
        depth = spec.far * spec.near / (spec.far - (spec.far - spec.near) * buffer)
        depth[depth >= FAR_FRACTION * spec.far] = np.nan  # nothing within range
        if spec.depth_model is not None:
            depth = active_stereo_depth(depth, intrinsics, self.rng, spec.depth_model)
        return RGBDFrame(
            color=color,
            depth=depth.astype(np.float32),
            intrinsics=intrinsics,
            camera_pose=Pose.from_matrix(optical),
        )

    def ground_truth_pose(self, index: int | None = None) -> Pose:
        """The target's (or `bodies[index]`'s) object frame in the world (evaluation only)."""
        body = self.bodies[self.target if index is None else index]
        com, orientation = self.client.getBasePositionAndOrientation(body.body)
        rotation = Rotation.from_quat(orientation)
        origin = np.array(com) - rotation.apply(body.centre_of_mass)
        return Pose(position=tuple(origin), orientation=orientation)

    def ground_truth_mesh(self, index: int | None = None) -> trimesh.Trimesh:
        """The target's (or `bodies[index]`'s) mesh in the world frame, as it stands now
        (evaluation only)."""
        mesh = self.bodies[self.target if index is None else index].mesh
        return mesh.copy().apply_transform(self.ground_truth_pose(index).matrix())

    @staticmethod
    def over_table(xy: np.ndarray) -> bool:
        """Whether the point (x, y) lies over the table top."""
        return bool(np.all(np.abs(xy[:2]) <= np.array(TABLE_SIZE[:2]) / 2))

    def on_table(self, index: int | None = None) -> bool:
        """Whether the target's (or `bodies[index]`'s) centre stands over the table."""
        return self.over_table(self.ground_truth_mesh(index).bounds.mean(axis=0))

    def into_bin(self, index: int | None = None) -> None:
        """The target (or `bodies[index]`), let go of beside the table, is in the bin there:
        held still below the table top, out of every camera's view."""
        body = self.bodies[self.target if index is None else index]
        position, orientation = self.client.getBasePositionAndOrientation(body.body)
        self.client.changeDynamics(body.body, -1, mass=0.0)
        bin_position = [position[0], position[1], BIN_DEPTH]
        self.client.resetBasePositionAndOrientation(body.body, bin_position, orientation)
        self.client.resetBaseVelocity(body.body, [0, 0, 0], [0, 0, 0])  # still, not drifting

    def nearest_body(self, point: np.ndarray) -> int:
        """The index of the object whose true surface lies nearest `point`, world."""
        if len(self.bodies) == 1:
            return 0
        distances = []
        for i, body in enumerate(self.bodies):  # in its own frame, where its mesh keeps its tree
            local = transformed(point, np.linalg.inv(self.ground_truth_pose(i).matrix()))
            distances.append(float(body.mesh.nearest.on_surface([local])[1][0]))
        return int(np.argmin(distances))
