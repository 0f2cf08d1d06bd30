"""The robot backend interface, and the PyBullet simulated robot that implements it.

A backend for a real robot (a ROS driver, a vendor SDK) implements `RobotBackend`; the
service puts its methods on the robot's keys unchanged. Every method takes and returns the
schema messages of `shapegrasp.schemas.robot` and raises `shapegrasp.platform.errors` types.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np

from shapegrasp.geometry.camera_file import camera_view
from shapegrasp.platform.errors import Conflict, Infeasible
from shapegrasp.schemas import (
    MOTION,
    ArmName,
    CameraName,
    CaptureRequest,
    Empty,
    FreeSpace,
    FreeSpaceSource,
    GraspCheck,
    GraspOutcome,
    GraspRequest,
    GroundTruth,
    LiftOutcome,
    LiftRequest,
    PointCloud,
    Pose,
    RGBDFrame,
    SceneReady,
    SceneRequest,
    TactileReading,
    Timing,
    TriangleMesh,
    WorkspaceBox,
)
from shapegrasp.schemas.geometry import backed_off
from shapegrasp.schemas.robot import DepthModel
from shapegrasp.sim.arm import Arm
from shapegrasp.sim.depth_model import D435
from shapegrasp.sim.execution import held, lift_and_hold
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.gripper_spec import resolve_gripper
from shapegrasp.sim.world import SimWorld

PLACE_CLEARANCE = 0.003
"""m above where it was lifted from that `place` lowers a held object to before it lets go"""


class RobotBackend(Protocol):
    """The operations Algorithm 2 needs from a robot with a table camera and a gripper."""

    def capture(self, request: CaptureRequest) -> RGBDFrame:
        """A frame of the table camera (first turned to `look_at`, where given; a fixed
        camera raises InvalidRequest), or of the wrist camera with the palm at a pose."""

    def check_grasp(self, request: GraspRequest) -> GraspCheck:
        """Whether the grasp is safe to execute: reachable, above the table, free at pre-grasp."""

    def execute_grasp(self, request: GraspRequest) -> GraspOutcome:
        """Move to pre-grasp, move in to the grasp pose, close; raises Infeasible if unsafe."""

    def lift(self, request: LiftRequest) -> LiftOutcome:
        """Lift the closed hand straight up and say whether the object is still held."""

    def release(self, request: Empty) -> Empty:
        """Open the hand and retreat along the approach axis."""

    def place(self, request: LiftRequest) -> Empty:
        """Lower the held object `request.height` onto the table, then release it."""

    def tactile(self, request: Empty) -> TactileReading:
        """The tactile patches of the last grasp, in the world frame."""

    def free_space(self, request: Empty) -> FreeSpace:
        """Points of the hand's body at the last grasp, closed, in the world frame."""


def _elapsed(start: float, **stages: float) -> Timing:
    return Timing(total_s=time.perf_counter() - start, **stages)


class SimulatedRobot:
    """The built-in backend: a hand over a table in a PyBullet world, carried by a KUKA iiwa
    (`SceneRequest.arm`) or flying free."""

    def __init__(self, seed: int = 0) -> None:
        self.world = SimWorld(seed=seed)
        self.gripper: SimGripper | None = None
        self.arm: Arm | None = None
        self.workspace = WorkspaceBox()
        self._grasp: GraspRequest | None = None
        self._tactile = TactileReading()
        self._free_space = np.zeros((0, 3))
        self._failing_lifts = 0
        self._toppling_grasps = 0

    def close(self) -> None:
        self.world.close()

    # -- simulation only -----------------------------------------------------------------

    def scene(self, request: SceneRequest) -> SceneReady:
        """A new world: the table, the object, the hand, the sensors with their depth model.

        Built afresh from the request alone (nothing carries over from an earlier scene, not
        even the physics engine's caches), so the same request gives the same run."""
        resolved = resolve_gripper(request.gripper)
        stereo = request.depth is DepthModel.active_stereo
        camera = replace(self.world.camera, depth_model=D435 if stereo else None)
        self.world.close()
        self.world = SimWorld(camera, seed=request.seed)
        self.world.load_object(
            Path(request.object),
            request.position,
            request.yaw,
            request.mass,
            request.friction,
            request.scale,
        )
        if request.camera is not None:
            self.world.place_camera(camera_view(request.camera, "scene camera"))
        elif request.camera_aim is not None:
            self.world.point_camera(request.camera_aim)
        self.gripper = SimGripper(self.world.client, resolved, self.world.TIME_STEP)
        self.arm = None
        if request.arm is ArmName.kuka_iiwa:
            self.arm = Arm(self.world.client, self.world.table)
            self.arm.mount(self.gripper.body)
            self.gripper.carrier = self.arm.carry
        self.gripper.park()
        self.workspace = request.workspace
        self._failing_lifts = request.failing_lifts
        self._toppling_grasps = request.toppling_grasps
        self._forget_grasp()
        self.world.settle(0.5)
        return SceneReady(
            object=request.object,
            extents=tuple(self.world.object_mesh.extents),
            gripper=resolved.spec.name,
        )

    def ground_truth(self, _: Empty) -> GroundTruth:
        self._need_scene()
        mesh = self.world.ground_truth_mesh()
        return GroundTruth(
            mesh=TriangleMesh(vertices=mesh.vertices, faces=mesh.faces),
            pose=self.world.ground_truth_pose(),
        )

    # -- the backend interface -------------------------------------------------------------

    def capture(self, request: CaptureRequest) -> RGBDFrame:
        self._need_scene()
        if request.camera is CameraName.table:
            if request.look_at is not None:
                self.world.aim_camera(np.array(request.look_at))
            return self.world.capture()
        with self.gripper.trial():
            self.gripper.park()  # the simulated wrist camera does not see the hand
            return self.world.capture_from(request.palm.matrix())

    def check_grasp(self, request: GraspRequest) -> GraspCheck:
        self._need_scene()
        reason = self._refusal(request)
        return GraspCheck(feasible=reason is None, reason=reason)

    def execute_grasp(self, request: GraspRequest) -> GraspOutcome:
        self._need_scene()
        start = time.perf_counter()
        if (reason := self._refusal(request)) is not None:
            raise Infeasible(f"grasp refused: {reason}")
        self._forget_grasp()
        palm = request.pose.matrix()
        if self._toppling_grasps > 0:  # the test hook: this approach knocks the object over
            self._toppling_grasps -= 1
            approach = palm[:3, 2]
            self.world.knock_over(approach if np.linalg.norm(approach[:2]) > 0.1 else palm[:3, 0])
        if self.arm is not None:  # in the configuration the check found, not another IK branch
            self.arm.place(self.arm.approach)
        self.gripper.teleport(backed_off(palm, request.pre_grasp_distance))
        self.gripper.move(palm, MOTION.approach_speed)
        moved = time.perf_counter()
        self.gripper.close()
        closed = time.perf_counter()
        self._grasp = request
        self._tactile = self.gripper.sensing.tactile(
            self.world.object, self.world.ground_truth_mesh()
        )
        self._free_space = self.gripper.sensing.free_space()
        return GraspOutcome(
            contact=self.gripper.sensing.touches(self.world.object),
            contact_links=self.gripper.sensing.contact_links(self.world.object),
            finger_positions=self.gripper.sensing.finger_positions(),
            palm=Pose.from_matrix(self.gripper.palm_pose()),
            timing=_elapsed(start, approach_s=moved - start, close_s=closed - moved),
        )

    def lift(self, request: LiftRequest) -> LiftOutcome:
        self._need_grasp()
        start = time.perf_counter()
        if self._failing_lifts > 0:  # the test hook: the grip is lost as the lift begins
            self._failing_lifts -= 1
            self.gripper.open()
        lift_and_hold(self.gripper, request.height)
        return LiftOutcome(held=held(self.gripper, self.world), timing=_elapsed(start))

    def release(self, _: Empty) -> Empty:
        self._need_grasp()
        self.gripper.open()
        palm = self.gripper.palm_pose()
        self.gripper.move(backed_off(palm, self._grasp.pre_grasp_distance), MOTION.approach_speed)
        self.gripper.park()
        self.world.settle(1.0)
        self._grasp = None
        return Empty()

    def place(self, request: LiftRequest) -> Empty:
        """Lower the held object `request.height` straight down, to just above where it was
        lifted from (`PLACE_CLEARANCE`), stopping should it touch the table, then release."""
        self._need_grasp()
        target = self.gripper.palm_pose()
        target[2, 3] -= max(request.height - PLACE_CLEARANCE, 0.0)
        table = self.world.table
        self.gripper.move(
            target,
            MOTION.lift_speed,
            until=lambda: bool(self.world.client.getContactPoints(self.world.object, table)),
        )
        return self.release(Empty())

    def tactile(self, _: Empty) -> TactileReading:
        self._need_scene()
        return self._tactile

    def free_space(self, _: Empty) -> FreeSpace:
        self._need_scene()
        return FreeSpace(source=FreeSpaceSource.gripper, cloud=PointCloud(points=self._free_space))

    # -- safety and state ------------------------------------------------------------------

    def _refusal(self, request: GraspRequest) -> str | None:
        """Why the grasp is unsafe, or None: the limits a real robot's controller enforces."""
        palm = request.pose.matrix()
        position = palm[:3, 3]
        low, high = np.array(self.workspace.minimum), np.array(self.workspace.maximum)
        if np.any(position < low) or np.any(position > high):
            return f"palm position {np.round(position, 3).tolist()} is outside the workspace"
        if position[2] < 0.0:
            return "palm position is below the table"
        self.gripper.use_preshape(request.preshape)
        with self.gripper.trial():
            self.gripper.teleport(palm)
            if self.gripper.sensing.collides(self.world.table):
                return f"the hand, {request.preshape}, at the grasp pose would hit the table"
            self.gripper.teleport(backed_off(palm, request.pre_grasp_distance))
            if self.gripper.sensing.collides(self.world.table):
                return "the hand at pre-grasp would hit the table"
            if self.gripper.sensing.collides(self.world.object):
                return "the hand at pre-grasp would hit the object"
        if self.arm is None:
            return None
        root = self.gripper.root_in_palm
        depth = self.gripper.press_depth(palm)
        return self.arm.refusal(
            backed_off(palm, request.pre_grasp_distance) @ root,
            palm @ root,
            {"table": self.world.table, "object": self.world.object},
            backed_off(palm, -depth) @ root if depth > 0.0 else None,
        )

    def _forget_grasp(self) -> None:
        self._grasp = None
        self._tactile = TactileReading()
        self._free_space = np.zeros((0, 3))

    def _need_scene(self) -> None:
        if self.world.object is None or self.gripper is None:
            raise Conflict("no scene yet: set one with the scene operation first")

    def _need_grasp(self) -> None:
        self._need_scene()
        if self._grasp is None:
            raise Conflict("no grasp in progress: execute_grasp first")
