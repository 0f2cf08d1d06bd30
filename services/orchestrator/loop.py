"""Algorithm 2 for one run, over the services, recorded as it happens.

capture → segment → complete O_0 → for r = 1..R: track T_r (from the second attempt, or
after a restart) → plan on T_r · O_{r-1} → the first grasp the robot finds feasible →
optional wrist capture at pre-grasp → grasp → free space (always) and tactile (on contact)
→ the object tracked again with the hand closed (closing pushes it), and what the hand sensed
moved by the inverse of that pose into the canonical frame → lift → re-complete O_r → stop
once held.

A grasp's evidence is left out, and the iteration says what and why, when the pose that
places it is doubtful: the wrist view when T_r fits poorly, what the closed hand sensed when
the object cannot be tracked well under it (`evidence.grasp_doubts`).

When tracking flags its pose as poor (the object fell or rolled), the run sees and segments
the object anew: a new canonical frame, and what was gathered in the old one is dropped.
Each stage is an event; each finished iteration is stored (record, files, checkpoint), so
another orchestrator process can resume the run from there. Cancellation and the time
limit are checked at every stage boundary.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np
import trimesh

from shapegrasp import keys
from shapegrasp.camera_file import write_camera
from shapegrasp.errors import InvalidRequest, ShapeGraspError, Timeout, Unreachable
from shapegrasp.files import write_cloud, write_mesh
from shapegrasp.metrics import shape_metrics
from shapegrasp.schemas import (
    CompletionRecord,
    CompletionRequest,
    EventKind,
    GraspCandidate,
    GraspRequest,
    IterationRecord,
    Message,
    PlanJob,
    PlannerParams,
    PointCloud,
    Pose,
    RGBDFrame,
    RunCheckpoint,
    RunState,
    RunStatus,
    SceneRequest,
    SegmentResult,
    ShapeMetrics,
    ShapeUpdate,
    Source,
    Timing,
    TrackResult,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.clients import Services
from shapegrasp.services.orchestrator.evidence import (
    CANONICAL,
    VARIANTS,
    available,
    completion_request,
    grasp_doubts,
    input_points,
    merged,
    moved,
    with_grasp,
)
from shapegrasp.services.orchestrator.store import RunStore

log = logging.getLogger(__name__)

LIFT_HEIGHT = 0.10
PRE_GRASP_DISTANCE = 0.10
PLANNED_KEPT = 20
CHECKPOINT = "checkpoint.json"

Record = Callable[..., None]
"""record(run_id, kind, message, **event fields): store an event and publish it."""


class Cancelled(Exception):
    """The run was asked to stop."""


class Interrupted(Exception):
    """The orchestrator is stopping: the run stays running, to be resumed."""


class RunLoop:
    """One run, from its stored request to a terminal state."""

    def __init__(self, services: Services, store: RunStore, record: Record,
                 publish: Callable[[str, Message], None], run_id: str,
                 stopping: threading.Event | None = None) -> None:  # fmt: skip
        self.store = store
        self._record = record
        self._publish = publish
        self.run_id = run_id
        self.stopping = stopping or threading.Event()
        self.status = store.get(run_id)
        self.request = self.status.request
        self.services = services.waiting(
            self.request.service_wait_s, self._waiting_for, self._check
        )
        self.folder = store.artifacts_dir(run_id)
        self.stage_name = "start"
        self.grasping = False
        self.timing: dict[str, float] = {}
        """stage times of the iteration under way"""

    # -- the run ---------------------------------------------------------------------------

    def execute(self, resume: bool = False) -> RunStatus:
        started = time.perf_counter()
        self._save(state=RunState.running, started_at=self.status.started_at or time.time())
        self._event(EventKind.state, "resumed" if resume else "running", state=RunState.running)
        success = False
        try:
            self.services.require()
            gathered = self._checkpoint() if resume else None
            if gathered is None:
                gathered = self._begin()
            else:
                self._recover(gathered)
            for r in range(gathered.iteration + 1, self.request.max_iters + 1):
                gathered, success = self._iteration(r, gathered, track=r > 1 or resume)
                if success:
                    break
            state, error = RunState.succeeded, None
        except Cancelled:
            self._leave_robot_open()
            state, error = RunState.cancelled, None
        except Interrupted:
            self._leave_robot_open()
            self._event(
                EventKind.info,
                f"interrupted before {self.stage_name}: the orchestrator is stopping; the run "
                "resumes from its last finished iteration",
            )
            return self.status
        except ShapeGraspError as failure:
            self._leave_robot_open()
            state, error = RunState.failed, f"{self.stage_name}: {failure.message}"
        except Exception as failure:  # a bug must end the run with its reason, not hang it
            log.exception("run failed", extra={"run_id": self.run_id})
            state, error = RunState.failed, f"{self.stage_name}: {failure!r}"
        total = (self.status.timing.total_s if resume else 0.0) + time.perf_counter() - started
        self._save(state=state, success=success, error=error, timing=Timing(total_s=total))
        message = error or ("held after the lift" if success else f"state {state.value}")
        kind = EventKind.error if error else EventKind.state
        self._event(kind, message, state=state)
        return self.status

    def _begin(self) -> RunCheckpoint:
        """The object on the table, seen once, completed from the view alone: O_0."""
        request = self.request
        with self._stage("scene", 0):
            self.services.scene(SceneRequest(
                object=request.object, position=request.object_position, yaw=request.object_yaw,
                gripper=request.gripper, seed=request.seed, failing_lifts=request.failing_lifts,
            ))  # fmt: skip
        gathered, metrics = self._first_view(0)
        self.status.initial = CompletionRecord(
            mesh=str(self.folder / "mesh_00.obj"), cloud=str(self.folder / "mesh_00_cloud.ply"),
            sources=self._initial_sources(), metrics=metrics,
        )  # fmt: skip
        self.status.initial.variants = self._variants(gathered, 0)
        self._save()
        self._store_checkpoint(gathered)
        return gathered

    def _first_view(self, iteration: int, seen: tuple[RGBDFrame, SegmentResult] | None = None,
                    ) -> tuple[RunCheckpoint, ShapeMetrics | None]:  # fmt: skip
        """Capture and segment (unless `seen` gives both), fix the canonical frame as the
        world now, and complete from scratch: O_iteration (files `*_restart_*` when seen anew
        later)."""
        restart = seen is not None
        if seen is None:
            with self._stage("capture", iteration):
                frame = self.services.capture()
            with self._stage("segment", iteration):
                found = self.services.segment(frame)
        else:
            frame, found = seen
        truth = self._ground_truth()
        visual = found.cloud.model_copy(update={"frame": CANONICAL})
        gathered = RunCheckpoint(
            run_id=self.run_id, iteration=iteration, visual=visual, camera=frame.view(),
            mesh=TriangleMesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64)),
            ground_truth=truth,
        )  # fmt: skip
        tag = f"restart_{iteration + 1:02d}" if restart else f"{iteration:02d}"
        if truth is not None:
            write_mesh(truth, self.folder / f"ground_truth_{tag}.obj")
        write_cloud(visual, self.folder / f"camera_cloud_{tag}.ply")
        write_camera(frame.view(), self.folder / f"camera_{tag}.json")
        sources = self._initial_sources()
        request = completion_request(gathered, sources, self.request.seed, warm_start=False)
        return self._complete(gathered, sources, request, iteration, f"mesh_{tag}")

    def _iteration(self, r: int, gathered: RunCheckpoint, track: bool,
                   ) -> tuple[RunCheckpoint, bool]:  # fmt: skip
        record = IterationRecord(iteration=r)
        self.timing = {}
        pose = Pose()
        tracked: TrackResult | None = None  # what gave T_r; None while T_r is exact (identity)
        if track:
            with self._stage("capture", r):
                frame = self.services.capture()
            with self._stage("track", r):
                tracked = self.services.track(gathered.visual, frame)
            record.track_fitness = tracked.fitness
            if tracked.ok:
                pose = tracked.pose
            else:
                self._event(EventKind.info, f"tracking failed ({tracked.reason}); seeing the "
                            "object anew", iteration=r)  # fmt: skip
                with self._stage("segment", r):
                    found = self.services.segment(frame)
                gathered, _ = self._first_view(r - 1, (frame, found))
                record.resegmented = True
                tracked = None

        grasp = self._plan_and_choose(r, gathered, pose, record)
        if grasp is None:
            record.grasp_success = False
            self._finish_iteration(record, gathered.model_copy(update={"iteration": r}))
            return gathered.model_copy(update={"iteration": r}), False

        wrist = self._wrist_view(r, grasp, pose) if self._uses(Source.wrist) else []
        with self._stage("grasp", r):
            self.grasping = True
            outcome = self.services.execute_grasp(
                GraspRequest(pose=grasp.pose, pre_grasp_distance=PRE_GRASP_DISTANCE)
            )
        record.grasp, record.contact = grasp, outcome.contact
        with self._stage("sense", r):
            free_space = self.services.free_space().cloud
            patches = self.services.tactile().patches if outcome.contact else []
        record.free_space_points = len(free_space.points)
        record.tactile_points = sum(len(p.patch.points) for p in patches)
        with self._stage("retrack", r):
            closed = self._track_closed(gathered, pose, free_space)
            doubts = grasp_doubts(gathered.visual.points, pose, tracked, closed,
                                  self.request.evidence)  # fmt: skip
            placed = self.services.to_canonical(
                [free_space, *[p.patch for p in patches]], doubts.closed or pose
            )
        patches = [p.model_copy(update={"patch": c}) for p, c in zip(patches, placed[1:],
                                                                      strict=True)]  # fmt: skip
        record.grasp_shift_m = doubts.shift_m
        sensed = [Source.gripper_free_space, *([Source.tactile] if patches else [])]
        record.left_out = doubts.left_out(sensed, [Source.wrist] if wrist else [])
        if record.left_out is not None:
            self._event(
                EventKind.evidence_left_out,
                f"attempt {r}: {', '.join(record.left_out.sources)} left out: "
                f"{'; '.join(record.left_out.reasons)}",
                iteration=r,
            )
        with self._stage("lift", r):
            held = self.services.lift(LIFT_HEIGHT).held
        record.grasp_success = held
        self._event(
            EventKind.grasp_outcome,
            f"attempt {r}: {'held' if held else 'not held'} "
            f"(contact {outcome.contact}, {len(patches)} tactile patches)",
            iteration=r,
        )
        if not held:
            with self._stage("release", r):
                self.services.release()
            self.grasping = False
        write_cloud(placed[0], self.folder / f"gripper_free_space_{r:02d}.ply")
        gathered = with_grasp(gathered, placed[0], patches, wrist, record.left_out)
        planned = [_in_canonical(g.pose, pose) for g in record.planned if g.quality > 0]
        executed = _in_canonical(grasp.pose, pose)
        request = completion_request(gathered, self.request.sources, self.request.seed)
        gathered, record.metrics = self._complete(
            gathered, self.request.sources, request, r, f"mesh_{r:02d}", planned, executed
        )
        record.mesh = str(self.folder / f"mesh_{r:02d}.obj")
        record.variants = self._variants(gathered, r)
        record.input_points = input_points(request)
        self._finish_iteration(record, gathered)
        return gathered, held

    # -- stages ----------------------------------------------------------------------------

    def _plan_and_choose(self, r: int, gathered: RunCheckpoint, pose: Pose,
                         record: IterationRecord) -> GraspCandidate | None:  # fmt: skip
        """Plan on the mesh at its current pose; the best grasp the robot finds feasible."""
        request = self.request
        mesh = gathered.mesh
        if request.plan_on_ground_truth:
            if gathered.ground_truth is None:
                raise InvalidRequest("plan_on_ground_truth needs a robot that knows the truth")
            mesh = gathered.ground_truth
        job = PlanJob(
            job_id=f"{self.run_id}-{r}", mesh=moved(mesh, pose), gripper=request.gripper,
            params=PlannerParams(samples=request.planner_samples, seed=request.seed * 1000 + r),
            first_k=request.planner_first_k,
        )  # fmt: skip
        with self._stage("plan", r):
            planned = self.services.plan(job)
        record.planned = planned.grasps[:PLANNED_KEPT]
        good = [g for g in planned.grasps if g.quality > 0]
        with self._stage("check", r):
            for grasp in good:
                check = self.services.check_grasp(GraspRequest(pose=grasp.pose))
                if check.feasible:
                    return grasp
        record.note = planned.reason or (
            f"no feasible grasp: {len(good)} of {planned.candidates_simulated} simulated "
            "candidates held the object, the robot refused each"
        )
        self._event(EventKind.info, record.note, iteration=r)
        return None

    def _wrist_view(self, r: int, grasp: GraspCandidate, pose: Pose) -> list:
        """The object seen by the wrist camera at pre-grasp, in the canonical frame."""
        pre_grasp = grasp.pose.matrix()
        pre_grasp[:3, 3] -= PRE_GRASP_DISTANCE * pre_grasp[:3, 2]
        with self._stage("wrist", r):
            frame = self.services.capture(Pose.from_matrix(pre_grasp))
            try:
                found = self.services.segment(frame)
            except ShapeGraspError as error:
                self._event(EventKind.info, f"wrist view not used: {error.message}", iteration=r)
                return []
            [cloud] = self.services.to_canonical([found.cloud], pose)
        write_cloud(cloud, self.folder / f"wrist_cloud_{r:02d}.ply")
        return [cloud]

    def _track_closed(self, gathered: RunCheckpoint, pose: Pose, hand: PointCloud,
                      ) -> TrackResult | str:  # fmt: skip
        """The object tracked with the hand closed on it (ICP from T_r, what lies near the
        hand's points left out of the view), or why it could not be."""
        frame = self.services.capture()
        try:
            return self.services.track(gathered.visual, frame, initial=pose, exclude=hand)
        except InvalidRequest as error:  # e.g. the hand hides the object
            return error.message

    def _complete(
        self,
        gathered: RunCheckpoint,
        sources: list[Source],
        request: CompletionRequest,
        r: int,
        name: str,
        grasps: list[Pose] | None = None,
        executed: Pose | None = None,
    ) -> tuple[RunCheckpoint, ShapeMetrics | None]:
        """Complete O_r from `request` (built from `gathered` with `sources`), write `name`.obj
        and `name`_cloud.ply, measure it (simulation), and publish it with what it was
        completed from and the grasps (canonical frame)."""
        with self._stage("complete", r):
            result = self.services.complete(request)
        for warning in result.warnings:
            self._event(EventKind.info, f"completion: {warning}", iteration=r)
        mesh = result.mesh.model_copy(update={"frame": CANONICAL})
        cloud = result.cloud.model_copy(update={"frame": CANONICAL})
        write_mesh(mesh, self.folder / f"{name}.obj")
        write_cloud(cloud, self.folder / f"{name}_cloud.ply")
        gathered = gathered.model_copy(update={
            "iteration": r, "mesh": mesh, "latent": result.latent, "offset": result.offset,
        })  # fmt: skip
        metrics = self._metrics(gathered, r)
        patches = [p.patch for p in gathered.tactile.patches]
        free = [f.cloud for f in gathered.gripper_free_space]
        self._publish(keys.run_shape(self.run_id), ShapeUpdate(
            run_id=self.run_id, iteration=r, restart=name.startswith("mesh_restart"),
            sources=sources, mesh=mesh, cloud=cloud, camera_cloud=gathered.visual,
            tactile=merged(patches) if patches else None,
            free_space=merged(free) if free else None,
            grasps=(grasps or [])[:PLANNED_KEPT], executed=executed, metrics=metrics,
        ))  # fmt: skip
        self._event(EventKind.shape, f"O_{r} from {', '.join(sources)}", iteration=r)
        return gathered, metrics

    def _metrics(self, gathered: RunCheckpoint, r: int) -> ShapeMetrics | None:
        """O_r against the true mesh, in simulation; None without a truth or a solid."""
        if gathered.ground_truth is None:
            return None
        with self._stage("metrics", r):
            try:
                return shape_metrics(_trimesh(gathered.mesh), _trimesh(gathered.ground_truth))
            except InvalidRequest as error:  # e.g. a true mesh that is not a solid
                self._event(EventKind.info, f"no metrics: {error.message}", iteration=r)
                return None

    def _variants(self, gathered: RunCheckpoint, r: int) -> dict[str, ShapeMetrics]:
        """Metrics of one completion per ablation variant, from scratch, when the run asks."""
        if not self.request.variants or gathered.ground_truth is None:
            return {}
        have, truth = available(gathered), _trimesh(gathered.ground_truth)
        wanted = {n: v for n, v in VARIANTS.items() if Source.wrist not in v.sources
                  or self._uses(Source.wrist)}  # fmt: skip
        measured: dict[tuple, ShapeMetrics | None] = {}
        out: dict[str, ShapeMetrics] = {}
        with self._stage("variants", r):
            for name, variant in wanted.items():
                sources = sorted(set(variant.sources) & have)
                key = (variant.method, tuple(sources))
                if key not in measured:
                    request = completion_request(
                        gathered, sources, self.request.seed, False, variant.method
                    )
                    mesh = self.services.complete(request).mesh
                    try:
                        measured[key] = shape_metrics(_trimesh(mesh), truth)
                    except InvalidRequest:
                        measured[key] = None
                if measured[key] is not None:
                    out[name] = measured[key]
        return out

    def _ground_truth(self) -> TriangleMesh | None:
        """The true mesh now, in simulation; None from a robot that cannot know it."""
        try:
            mesh = self.services.ground_truth().mesh
        except Unreachable:
            return None
        return mesh.model_copy(update={"frame": CANONICAL})

    # -- bookkeeping -----------------------------------------------------------------------

    def _waiting_for(self, what: str) -> None:
        self._event(EventKind.info, f"{what} gone: waiting up to "
                    f"{self.request.service_wait_s:g} s for a restarted instance")  # fmt: skip

    @contextmanager
    def _stage(self, name: str, iteration: int) -> Iterator[None]:
        self._check()
        self.stage_name = name
        self._event(EventKind.stage_started, name, stage=name, iteration=iteration)
        start = time.perf_counter()
        yield
        took = time.perf_counter() - start
        self.timing[f"{name}_s"] = self.timing.get(f"{name}_s", 0.0) + took
        self._event(EventKind.stage_ended, f"{name} took {took:.2f} s", stage=name,
                    iteration=iteration, duration_s=took)  # fmt: skip

    def _check(self) -> None:
        if self.stopping.is_set():
            raise Interrupted
        if self.store.cancel_requested(self.run_id):
            raise Cancelled
        elapsed = time.time() - (self.status.started_at or time.time())
        if elapsed > self.request.time_limit_s:
            raise Timeout(f"the run's time limit of {self.request.time_limit_s:g} s is spent")

    def _finish_iteration(self, record: IterationRecord, gathered: RunCheckpoint) -> None:
        record.timing = Timing(total_s=sum(self.timing.values()), **self.timing)
        self.status.iterations = [
            *[it for it in self.status.iterations if it.iteration < record.iteration],
            record,
        ]
        self._save()
        self._store_checkpoint(gathered)

    def _store_checkpoint(self, gathered: RunCheckpoint) -> None:
        path = self.folder / CHECKPOINT
        partial = path.with_suffix(".partial")
        partial.write_text(gathered.model_dump_json())
        partial.replace(path)

    def _checkpoint(self) -> RunCheckpoint | None:
        path = self.folder / CHECKPOINT
        return RunCheckpoint.model_validate_json(path.read_text()) if path.is_file() else None

    def _recover(self, gathered: RunCheckpoint) -> None:
        """Continue after iteration `gathered.iteration`, with the hand open and retracted."""
        self.status.iterations = [
            it for it in self.status.iterations if it.iteration <= gathered.iteration
        ]
        self._save()
        self._event(EventKind.info, f"resuming after iteration {gathered.iteration}")
        self.grasping = True
        self._leave_robot_open()

    def _leave_robot_open(self) -> None:
        """Open and retract the hand if a grasp may be in progress."""
        if not self.grasping:
            return
        try:
            self.services.release()
        except ShapeGraspError as error:
            log.info("release", extra={"run_id": self.run_id, "error": error.message})
        self.grasping = False

    def _initial_sources(self) -> list[Source]:
        return [s for s in (Source.visual, Source.camera_free_space) if self._uses(s)]

    def _uses(self, source: Source) -> bool:
        return source in self.request.sources

    def _save(self, **changes: object) -> None:
        self.status = self.store.save(self.status.model_copy(update=changes))

    def _event(self, kind: EventKind, message: str, **fields: object) -> None:
        self._record(self.run_id, kind, message, **fields)


def _in_canonical(world: Pose, pose: Pose) -> Pose:
    """A world pose in the canonical frame: T_r^-1 · world."""
    return Pose.from_matrix(np.linalg.inv(pose.matrix()) @ world.matrix())


def _trimesh(mesh: TriangleMesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
