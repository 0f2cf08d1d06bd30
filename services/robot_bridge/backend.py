"""The robot backend interface, and the PyBullet simulated robot that implements it.

A backend for a real robot (a ROS driver, a vendor SDK) implements `RobotBackend`; the
service puts its methods on the robot's keys unchanged. Every method takes and returns the
schema messages of `shapegrasp.schemas.robot` and raises `shapegrasp.platform.errors` types.
"""

from __future__ import annotations

import contextlib
import itertools
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np
import trimesh

from shapegrasp.geometry.camera_file import camera_view
from shapegrasp.geometry.meshes import load_mesh
from shapegrasp.platform.errors import Conflict, Infeasible, InvalidRequest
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
    GroundTruthRequest,
    LiftOutcome,
    LiftRequest,
    PlaceOutcome,
    PlaceRequest,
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
from shapegrasp.schemas.geometry import backed_off, transformed
from shapegrasp.schemas.robot import PLACEMENT_GAP, PLACEMENT_REGION, DepthModel
from shapegrasp.sim.arm import Arm
from shapegrasp.sim.depth_model import D435
from shapegrasp.sim.execution import held, lift_and_hold
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.gripper_spec import resolve_gripper
from shapegrasp.sim.world import SimWorld

PLACE_CLEARANCE = 0.003
"""m above where it was lifted from that `place` lowers a held object to before it lets go"""
PLACEMENT_DRAWS = 400
CARRY_STEPS = 5
"""speeds a carry's ramps step through"""
GRASP_REACH = 0.05
"""m along the approach from the palm that a hand without tactile pads closes at"""


def _footprint_radius(mesh: trimesh.Trimesh) -> float:
    """The radius of the circle about the mesh's centre (x, y) that holds its footprint."""
    return float(np.linalg.norm(mesh.vertices[:, :2], axis=1).max())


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

    def place(self, request: PlaceRequest) -> PlaceOutcome:
        """Set the held object down `request.height` lower, where it was lifted or over
        `request.at` (a drop zone), then release it; say whether it was still held then."""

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
        self._dropping_carries = 0
        self._closes_at = np.zeros(3)
        """where the open hand closes, in the palm frame (`_aimed_at`; set by `scene`)"""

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
        rng = np.random.default_rng(request.seed)
        for other in request.others:
            path = Path(other.object)
            yaw = rng.uniform(-np.pi, np.pi) if other.yaw is None else other.yaw
            position = other.position or self._free_spot(path, yaw, request.scale, rng)
            self.world.load_object(
                path, position, yaw, request.mass, request.friction, request.scale, keep=True
            )
        self.world.select(0)
        if request.camera is not None:
            self.world.place_camera(camera_view(request.camera, "scene camera"))
        elif request.camera_aim is not None:
            self.world.point_camera(request.camera_aim)
        self.gripper = SimGripper(self.world.client, resolved, self.world.TIME_STEP)
        self.arm = None
        if request.arm is ArmName.kuka_iiwa:
            self.arm = Arm(self.world.client, self.world.table)
            self.arm.mount(self.gripper.body)
            for placed in self.world.bodies:
                self.arm.pass_through(placed.body)
            self.gripper.carrier = self.arm.carry
        self.gripper.park()
        pads = self.gripper.sensing.pad_centre()  # open, in the `open` pre-shape
        self._closes_at = (
            np.array([0.0, 0.0, GRASP_REACH])
            if pads is None
            else transformed(pads, np.linalg.inv(self.gripper.palm_pose()))
        )
        self.workspace = request.workspace
        self._failing_lifts = request.failing_lifts
        self._toppling_grasps = request.toppling_grasps
        self._dropping_carries = request.dropping_carries
        self._forget_grasp()
        self.world.come_to_rest()
        poses = [self.world.ground_truth_pose(i) for i in range(len(self.world.bodies))]
        return SceneReady(
            object=request.object,
            extents=tuple(self.world.object_mesh.extents),
            gripper=resolved.spec.name,
            positions=[tuple(p.position[:2]) for p in poses],
        )

    def _free_spot(
        self, path: Path, yaw: float, scale: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """Where an object of `path` stands clear of every object on the table by
        `PLACEMENT_GAP`: the first of seeded draws inside `PLACEMENT_REGION`."""
        radius = _footprint_radius(load_mesh(path, scale))
        taken = [
            (np.array(self.world.ground_truth_pose(i).position[:2]), _footprint_radius(b.mesh))
            for i, b in enumerate(self.world.bodies)
        ]
        low, high = np.array(PLACEMENT_REGION[0]), np.array(PLACEMENT_REGION[1])
        for _ in range(PLACEMENT_DRAWS):
            spot = rng.uniform(low, high)
            if all(np.linalg.norm(spot - c) >= r + radius + PLACEMENT_GAP for c, r in taken):
                return (float(spot[0]), float(spot[1]))
        raise InvalidRequest(
            f"no room on the table for {path.name}: {PLACEMENT_DRAWS} places drawn inside "
            f"{PLACEMENT_REGION} all lie within {PLACEMENT_GAP * 100:.0f} cm of another object"
        )

    def ground_truth(self, request: GroundTruthRequest) -> GroundTruth:
        self._need_scene()
        near = request.near
        index = self.world.target if near is None else self.world.nearest_body(np.array(near))
        mesh = self.world.ground_truth_mesh(index)
        return GroundTruth(
            mesh=TriangleMesh(vertices=mesh.vertices, faces=mesh.faces),
            pose=self.world.ground_truth_pose(index),
            index=index,
            poses=[self.world.ground_truth_pose(i) for i in range(len(self.world.bodies))],
        )

    # -- the backend interface -------------------------------------------------------------

    def capture(self, request: CaptureRequest) -> RGBDFrame:
        self._need_scene()
        if request.camera is CameraName.table:
            if request.look_at is not None:
                self.world.aim_camera(np.array(request.look_at))
            return self.world.capture()
        arm = self.arm.out_of_sight() if self.arm is not None else contextlib.nullcontext()
        with self.gripper.trial(), arm:
            self.gripper.park()  # the simulated wrist camera sees neither the hand nor the arm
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
        self.world.select(self._aimed_at(palm))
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
        touched = [self.gripper.sensing.touches(b.body) for b in self.world.bodies]
        if any(touched) and not touched[self.world.target]:  # closed on a neighbour instead
            self.world.select(touched.index(True))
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

    def place(self, request: PlaceRequest) -> PlaceOutcome:
        """Lower the held object `request.height` straight down, to just above where it was
        lifted from (`PLACE_CLEARANCE`), stopping should it touch the table, then release;
        with `request.at`, first lift it `MOTION.carry_rise` higher and carry it until its
        centre is over that point. Beside the table, it is let go of from there and falls into
        the bin (`SimWorld.into_bin`). Held: whether the hand still touched it as it let go
        (a real hand's fingers stop short of closed on what they hold)."""
        self._need_grasp()
        drop = max(request.height - PLACE_CLEARANCE, 0.0)
        with self._hand_alone() if request.at is not None else contextlib.nullcontext():
            if request.at is not None:
                if self._dropping_carries > 0:  # the test hook: the grip is lost as it begins
                    self._dropping_carries -= 1
                    self.gripper.open()
                self._carry(np.array([0.0, 0.0, MOTION.carry_rise]))
                drop += MOTION.carry_rise
                centre = self.world.ground_truth_mesh().bounds.mean(axis=0)
                self._carry(np.array([*(np.array(request.at) - centre[:2]), 0.0]))
            target = self.gripper.palm_pose()
            target[2, 3] -= drop
            table = self.world.table
            if request.at is None or self.world.over_table(np.array(request.at)):
                self.gripper.move(
                    target,
                    MOTION.lift_speed,
                    until=lambda: bool(
                        self.world.client.getContactPoints(self.world.object, table)
                    ),
                )
        still = self.gripper.sensing.touches(self.world.object)
        self.release(Empty())
        if not self.world.on_table():  # let go of beside the table: into the bin there
            self.world.into_bin()
        return PlaceOutcome(held=still)

    @contextlib.contextmanager
    def _hand_alone(self) -> Iterator[None]:
        """The hand moves without the arm inside the block, the arm waiting in its ready pose:
        the simulated arm follows the hand pose by pose, and over a long carry its IK jumps
        between branches, sweeping through what the hand holds (a real robot plans that
        motion, MoveIt, with the objects in its planning scene)."""
        carrier = self.gripper.carrier
        if carrier is None:
            yield
            return
        self.gripper.carrier = None
        self.arm.ready()
        try:
            yield
        finally:
            self.gripper.carrier = carrier

    def _carry(self, shift: np.ndarray) -> None:
        """Carry the palm `shift` (x, y, z) in a straight line: speeding up over
        `MOTION.carry_ramp` to `MOTION.carry_speed`, and slowing down over the last."""
        start, distance = self.gripper.palm_pose(), float(np.linalg.norm(shift))
        ramp = min(MOTION.carry_ramp, distance / 2)
        marks = [0.0, *(ramp * k / CARRY_STEPS for k in range(1, CARRY_STEPS + 1))]
        marks += [distance - m for m in reversed(marks[:-1])]
        for before, after in itertools.pairwise(marks):
            middle = (before + after) / 2
            speed = MOTION.carry_speed * max(min(middle, distance - middle) / ramp, 0.1)
            target = start.copy()
            target[:3, 3] += shift * after / max(distance, 1e-9)
            self.gripper.move(target, min(speed, MOTION.carry_speed))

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
        root = self.gripper.root_in_palm
        pre_grasp = backed_off(palm, request.pre_grasp_distance) @ root
        spans = {"pre-grasp": pre_grasp, "grasp": palm @ root}
        if self.arm is not None and (refused := self.arm.span_refusal(spans)):
            return refused  # the cheapest of the arm's checks, before any collision's
        self.gripper.use_preshape(request.preshape)
        aimed_at = self.world.bodies[self._aimed_at(palm)].body
        with self.gripper.trial():
            self.gripper.teleport(palm)
            if self.gripper.sensing.collides(self.world.table):
                return f"the hand, {request.preshape}, at the grasp pose would hit the table"
            for name, body in self._objects().items():
                if body != aimed_at and self.gripper.sensing.collides(body):
                    return f"the hand, {request.preshape}, at the grasp pose would hit the {name}"
            self.gripper.teleport(backed_off(palm, request.pre_grasp_distance))
            if self.gripper.sensing.collides(self.world.table):
                return "the hand at pre-grasp would hit the table"
            for name, body in self._objects().items():
                if self.gripper.sensing.collides(body):
                    return f"the hand at pre-grasp would hit the {name}"
        if self.arm is None:
            return None
        depth = self.gripper.press_depth(palm)
        return self.arm.refusal(
            pre_grasp,
            palm @ root,
            {"table": self.world.table, **self._objects()},
            backed_off(palm, -depth) @ root if depth > 0.0 else None,
        )

    def _aimed_at(self, palm: np.ndarray) -> int:
        """The index of the object a grasp at `palm` is for: the nearest to where the hand
        closes (its open pads' centre; `GRASP_REACH` ahead for a hand without pads)."""
        return self.world.nearest_body(transformed(self._closes_at, palm))

    def _objects(self) -> dict[str, int]:
        """Every object's body by the name a refusal gives it: 'object' when alone, else
        'object NAME' (its file's stem)."""
        bodies = self.world.bodies
        if len(bodies) == 1:
            return {"object": bodies[0].body}
        return {f"object {b.name}": b.body for b in bodies}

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
