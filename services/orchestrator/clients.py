"""Typed calls from the orchestrator to the other services, over Zenoh only.

The orchestrator imports no service's internals: each call is a query on the service's key
with its request schema, answered by its reply schema or a typed error.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from shapegrasp import keys
from shapegrasp.errors import Unreachable
from shapegrasp.schemas import (
    CameraName,
    CaptureRequest,
    CompletionRequest,
    CompletionResult,
    Empty,
    FreeSpace,
    GraspCheck,
    GraspOutcome,
    GraspRequest,
    GroundTruth,
    LiftOutcome,
    LiftRequest,
    Message,
    PlanJob,
    PlanResult,
    PointCloud,
    Pose,
    RGBDFrame,
    SceneReady,
    SceneRequest,
    SegmentRequest,
    SegmentResult,
    TactileReading,
    TrackRequest,
    TrackResult,
    TransformRequest,
    TransformResult,
)
from shapegrasp.transport import Node

NEEDED = ("perception", "completion", "planner", "robot_bridge")
MAX_CLOUDS_PER_TRANSFORM = 256

R = TypeVar("R", bound=Message)


@dataclass(frozen=True)
class Timeouts:
    """Seconds to wait for each kind of reply."""

    robot_s: float = 60.0
    perception_s: float = 60.0
    completion_s: float = 300.0
    plan_s: float = 900.0


class Services:
    """The perception, completion, planner and robot services of one cluster.

    A call whose service is gone fails at once, or with `wait_s` > 0 waits that long for a
    restarted instance and asks it again; `on_wait` hears what it waits for, and `check`,
    called every second of a wait, may raise to end it (a cancel, a stop, the time limit).
    Robot operations are never asked again: a motion whose bridge died has an unknown outcome.
    """

    def __init__(
        self, node: Node, robot_id: str = "sim", timeouts: Timeouts | None = None,
        wait_s: float = 0.0, on_wait: Callable[[str], None] = lambda _: None,
        check: Callable[[], None] = lambda: None,
    ) -> None:  # fmt: skip
        self.node = node
        self.robot_id = robot_id
        self.timeouts = timeouts or Timeouts()
        self.wait_s = wait_s
        self.on_wait = on_wait
        self.check = check

    def waiting(
        self, wait_s: float, on_wait: Callable[[str], None], check: Callable[[], None]
    ) -> Services:
        """These services, waiting up to `wait_s` for a restarted instance of a gone one."""
        return Services(self.node, self.robot_id, self.timeouts, wait_s, on_wait, check)

    def _wait(self, what: str, back: Callable[[], bool]) -> bool:
        """Whether `back()` (taking about a second) turns True within `wait_s`."""
        if self.wait_s <= 0:
            return False
        self.on_wait(what)
        deadline = time.monotonic() + self.wait_s
        while time.monotonic() < deadline:
            self.check()
            if back():
                return True
        return False

    def _missing(self, services: tuple[str, ...]) -> str:
        alive = {service for service, _ in self.node.members(timeout=1.0)}
        return ", ".join(s for s in services if s not in alive)

    def require(self, services: tuple[str, ...] = NEEDED) -> None:
        """Fail, naming every service without a live instance (after `wait_s`, if set)."""
        missing = self._missing(services)
        if missing and not self._wait(f"service {missing}", lambda: not self._missing(services)):
            raise Unreachable(f"service {missing} not reachable (no live instance)")

    def _call(self, key: str, request: Message, reply: type[R], timeout: float) -> R:
        try:
            return self.node.request(key, request, reply, timeout)
        except Unreachable:
            if not self._wait(key, lambda: self.node.wait_for(key, 1.0)):
                raise
        return self.node.request(key, request, reply, timeout)

    # -- robot ---------------------------------------------------------------------------

    def _robot(self, operation: str, request: Message, reply: type[R]) -> R:
        return self.node.request(
            keys.robot(self.robot_id, operation), request, reply, self.timeouts.robot_s
        )

    def scene(self, request: SceneRequest) -> SceneReady:
        return self._robot("scene", request, SceneReady)

    def ground_truth(self) -> GroundTruth:
        """Simulation only: a robot without it is Unreachable."""
        return self._robot("ground_truth", Empty(), GroundTruth)

    def capture(self, palm: Pose | None = None) -> RGBDFrame:
        """The table camera, or the wrist camera with the palm at `palm`."""
        camera = CameraName.table if palm is None else CameraName.wrist
        return self._robot("capture", CaptureRequest(camera=camera, palm=palm), RGBDFrame)

    def check_grasp(self, request: GraspRequest) -> GraspCheck:
        return self._robot("check_grasp", request, GraspCheck)

    def execute_grasp(self, request: GraspRequest) -> GraspOutcome:
        return self._robot("execute_grasp", request, GraspOutcome)

    def lift(self, height: float) -> LiftOutcome:
        return self._robot("lift", LiftRequest(height=height), LiftOutcome)

    def release(self) -> None:
        self._robot("release", Empty(), Empty)

    def tactile(self) -> TactileReading:
        return self._robot("tactile", Empty(), TactileReading)

    def free_space(self) -> FreeSpace:
        return self._robot("free_space", Empty(), FreeSpace)

    # -- perception ----------------------------------------------------------------------

    def segment(self, frame: RGBDFrame) -> SegmentResult:
        request = SegmentRequest(frame=frame)
        return self._call(
            keys.PERCEPTION_SEGMENT, request, SegmentResult, self.timeouts.perception_s
        )

    def track(self, canonical: PointCloud, frame: RGBDFrame, initial: Pose | None = None,
              exclude: PointCloud | None = None) -> TrackResult:  # fmt: skip
        """T_r from `frame`: ICP from `initial` when given; what lies near `exclude` (the
        closed hand) is not the object."""
        request = TrackRequest(canonical=canonical, frame=frame, initial=initial, exclude=exclude)
        return self._call(keys.PERCEPTION_TRACK, request, TrackResult, self.timeouts.perception_s)

    def to_canonical(self, clouds: list[PointCloud], pose: Pose) -> list[PointCloud]:
        """World clouds moved by T_r^-1 into the canonical frame."""
        out: list[PointCloud] = []
        for start in range(0, len(clouds), MAX_CLOUDS_PER_TRANSFORM):
            request = TransformRequest(
                clouds=clouds[start : start + MAX_CLOUDS_PER_TRANSFORM], pose=pose, inverse=True
            )
            reply = self._call(
                keys.PERCEPTION_TRANSFORM, request, TransformResult, self.timeouts.perception_s
            )
            out.extend(reply.clouds)
        return out

    # -- completion and planning ---------------------------------------------------------

    def complete(self, request: CompletionRequest) -> CompletionResult:
        return self._call(
            keys.COMPLETION_COMPLETE, request, CompletionResult, self.timeouts.completion_s
        )

    def plan(self, job: PlanJob) -> PlanResult:
        return self._call(keys.PLANNER_PLAN, job, PlanResult, self.timeouts.plan_s)
