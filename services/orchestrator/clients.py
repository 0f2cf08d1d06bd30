"""Typed calls from the orchestrator to the other services, over Zenoh only.

The orchestrator imports no service's internals: each call is an operation of
`shapegrasp.platform.keys`, which fixes its key, request, reply and timeout.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from shapegrasp.platform import keys
from shapegrasp.platform.errors import Unreachable
from shapegrasp.platform.keys import Operation
from shapegrasp.platform.transport import Node
from shapegrasp.schemas import (
    CameraName,
    CaptureRequest,
    CompletionRequest,
    CompletionResult,
    Empty,
    FreeSpace,
    GraspCandidate,
    GraspCheck,
    GraspOutcome,
    GraspRequest,
    GroundTruth,
    GroundTruthRequest,
    LiftOutcome,
    LiftRequest,
    Message,
    PlaceRequest,
    PlanJob,
    PlanResult,
    PointCloud,
    Pose,
    PreparedJob,
    RGBDFrame,
    SceneReady,
    SceneRequest,
    SegmentRequest,
    SegmentResult,
    TactileReading,
    TrackRequest,
    TrackResult,
    TransformRequest,
)
from shapegrasp.services.planner.board import Refusal, Usable
from shapegrasp.services.planner.jobs import plan_on_workers
from shapegrasp.services.planner.robustness import (
    given_up_after,
    held_share,
    perturbed,
    trial_seed,
)

MAX_CLOUDS_PER_TRANSFORM = 256

Req = TypeVar("Req", bound=Message)
R = TypeVar("R", bound=Message)


class Services:
    """The perception, completion, planner and robot services of one cluster.

    A call whose service is gone fails at once, or with `wait_s` > 0 waits that long for a
    restarted instance and asks it again; `on_wait` hears each wait and why, and `check`,
    called every second of a wait, may raise to end it (a cancel, a stop, the time limit).
    Robot operations are never asked again: a motion whose bridge died has an unknown outcome.
    """

    def __init__(
        self,
        node: Node,
        robot_id: str = "sim",
        wait_s: float = 0.0,
        on_wait: Callable[[str], None] = lambda _: None,
        check: Callable[[], None] = lambda: None,
    ) -> None:
        self.node = node
        self.robot_id = robot_id
        self.wait_s = wait_s
        self.on_wait = on_wait
        self.check = check

    def waiting(
        self, wait_s: float, on_wait: Callable[[str], None], check: Callable[[], None]
    ) -> Services:
        """These services, waiting up to `wait_s` for a restarted instance of a gone one."""
        return Services(self.node, self.robot_id, wait_s, on_wait, check)

    def _wait(self, wait_s: float, message: str, back: Callable[[], bool]) -> bool:
        """Whether `back()` (taking about a second) turns True within `wait_s`; `on_wait`
        hears `message` first."""
        if wait_s <= 0:
            return False
        self.on_wait(message)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            self.check()
            if back():
                return True
        return False

    def _missing(self, services: tuple[str, ...]) -> str:
        alive = {service for service, _ in self.node.members(timeout=1.0)}
        return ", ".join(s for s in services if s not in alive)

    def require(self, wait_s: float, services: tuple[str, ...] = keys.RUN_SERVICES) -> None:
        """Wait up to `wait_s` until each of `services` has a live instance (a service is
        alive once warmed up); then fail, naming every one still missing."""
        missing = self._missing(services)
        if not missing:
            return
        waiting = f"{missing} not ready yet: waiting up to {wait_s:g} s"
        if not self._wait(wait_s, waiting, lambda: not self._missing(services)):
            missing = self._missing(services) or missing
            raise Unreachable(f"service {missing} not ready (no live instance in {wait_s:g} s)")

    def _call(self, op: Operation[Req, R], request: Req) -> R:
        try:
            return self.node.call(op, request)
        except Unreachable:
            gone = f"{op.key} gone: waiting up to {self.wait_s:g} s for a restarted instance"
            if not self._wait(self.wait_s, gone, lambda: self.node.reachable(op, 1.0)):
                raise
        return self.node.call(op, request)

    # -- robot ---------------------------------------------------------------------------

    def _robot(self, op: Operation[Req, R], request: Req) -> R:
        return self.node.call(op, request, robot_id=self.robot_id)

    def scene(self, request: SceneRequest) -> SceneReady:
        return self._robot(keys.ROBOT_SCENE, request)

    def ground_truth(self, near: tuple[float, float, float] | None = None) -> GroundTruth:
        """Simulation only (a robot without it is Unreachable): the target's truth, or that
        of the object nearest `near`."""
        return self._robot(keys.ROBOT_GROUND_TRUTH, GroundTruthRequest(near=near))

    def capture(
        self, palm: Pose | None = None, look_at: tuple[float, float, float] | None = None
    ) -> RGBDFrame:
        """The table camera (turned to `look_at` first, where given), or the wrist camera
        with the palm at `palm`."""
        camera = CameraName.table if palm is None else CameraName.wrist
        request = CaptureRequest(camera=camera, palm=palm, look_at=look_at)
        return self._robot(keys.ROBOT_CAPTURE, request)

    def check_grasp(self, request: GraspRequest) -> GraspCheck:
        return self._robot(keys.ROBOT_CHECK_GRASP, request)

    def execute_grasp(self, request: GraspRequest) -> GraspOutcome:
        return self._robot(keys.ROBOT_EXECUTE_GRASP, request)

    def lift(self, height: float) -> LiftOutcome:
        return self._robot(keys.ROBOT_LIFT, LiftRequest(height=height))

    def release(self) -> None:
        self._robot(keys.ROBOT_RELEASE, Empty())

    def place(self, height: float, at: tuple[float, float] | None = None) -> bool:
        """Set the held object down (`PlaceRequest`); whether it was still held."""
        return self._robot(keys.ROBOT_PLACE, PlaceRequest(height=height, at=at)).held

    def tactile(self) -> TactileReading:
        return self._robot(keys.ROBOT_TACTILE, Empty())

    def free_space(self) -> FreeSpace:
        return self._robot(keys.ROBOT_FREE_SPACE, Empty())

    # -- perception ----------------------------------------------------------------------

    def segment(self, frame: RGBDFrame, all_objects: bool = False) -> SegmentResult:
        request = SegmentRequest(frame=frame, all_objects=all_objects)
        return self._call(keys.PERCEPTION_SEGMENT, request)

    def track(
        self,
        canonical: PointCloud,
        frame: RGBDFrame,
        initial: Pose | None = None,
        exclude: PointCloud | None = None,
        shape: bool = False,
        max_seen_through: float = 0.04,
    ) -> TrackResult:
        """T_r from `frame`: ICP from `initial` when given (and from around it when the frame
        sees through more than `max_seen_through` of that pose); what lies near `exclude` (the
        closed hand) is not the object; `shape`: `canonical` samples a completed shape."""
        request = TrackRequest(
            canonical=canonical,
            frame=frame,
            initial=initial,
            exclude=exclude,
            shape=shape,
            max_seen_through=max_seen_through,
        )
        return self._call(keys.PERCEPTION_TRACK, request)

    def to_canonical(self, clouds: list[PointCloud], pose: Pose) -> list[PointCloud]:
        """World clouds moved by T_r^-1 into the canonical frame."""
        out: list[PointCloud] = []
        for start in range(0, len(clouds), MAX_CLOUDS_PER_TRANSFORM):
            batch = clouds[start : start + MAX_CLOUDS_PER_TRANSFORM]
            request = TransformRequest(clouds=batch, pose=pose, inverse=True)
            out.extend(self._call(keys.PERCEPTION_TRANSFORM, request).clouds)
        return out

    # -- completion and planning ---------------------------------------------------------

    def complete(self, request: CompletionRequest) -> CompletionResult:
        return self._call(keys.COMPLETION_COMPLETE, request)

    def plan(
        self, job: PlanJob, usable: Usable | None = None, refusal: Refusal | None = None
    ) -> PlanResult:
        """Prepared by a planner instance, then held by this process while the planner pool
        simulates it: the loss of any planner process does not lose the job. An early answer
        (`first_k`) counts only the grasps `usable` accepts, where given; with `refusal`, the
        robot's check, only the candidates it accepts are simulated."""
        prepared = self._call(keys.PLANNER_PREPARE, job)
        return plan_on_workers(
            self.node, job, prepared, usable=usable, check=self.check, refusal=refusal
        )

    def robustness(
        self, job: PlanJob, grasp: GraspCandidate, trials: int, index: int, to_beat: int = -1
    ) -> float:
        """The share of `trials` from perturbed palm poses (`services.planner.robustness`) in
        which `grasp`, the `index`-th of `job`'s plan that is checked, holds: simulated on the
        planner pool as a job of its own whose candidates are those poses, one per chunk. Once
        its first trials show that it cannot hold in more than `to_beat` of them, the rest are
        given up and the share is that of the trials done (`given_up_after`: the same trials
        whichever worker ran which)."""
        palms = perturbed(grasp.pose.matrix(), trials, trial_seed(job.params.seed, index))
        poses = [Pose.from_matrix(p) for p in palms]
        robust = job.model_copy(
            update={
                "job_id": f"{job.job_id}-robust-{index}",
                "first_k": None,
                "chunk_size": 1,
                "params": job.params.model_copy(update={"turns": False}),
            }
        )
        prepared = PreparedJob(
            job_id=robust.job_id,
            poses=poses,
            approach_distances=[grasp.approach_distance] * trials,
            preshapes=[grasp.preshape] * trials,
            candidates_generated=trials,
        )

        def in_order(simulated: list[GraspCandidate]) -> list[float]:
            """The qualities of the first trials, in trial order, up to one not yet done."""
            quality = {_position(g.pose): g.quality for g in simulated}
            done: list[float] = []
            for pose in poses:
                if (q := quality.get(_position(pose))) is None:
                    break
                done.append(q)
            return done

        def settled(simulated: list[GraspCandidate]) -> bool:
            return given_up_after(in_order(simulated), trials, to_beat) is not None

        planned = plan_on_workers(self.node, robust, prepared, check=self.check, settled=settled)
        qualities = in_order(planned.grasps)
        return held_share(qualities[: given_up_after(qualities, trials, to_beat)])


def _position(pose: Pose) -> tuple[float, ...]:
    """What matches a simulated trial to the pose it was asked for: its position to the µm
    (a worker hands back the orientation recomputed from the pose's matrix)."""
    return tuple(round(v, 6) for v in pose.position)
