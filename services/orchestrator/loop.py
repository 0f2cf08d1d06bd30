"""Algorithm 2 for one run, over the services.

capture → segment (the camera turned to the object should it reach the image's edge) →
complete O_0 → for r = 1..R: track T_r (from the second attempt, or after a restart) → after
a failed attempt, the wrist camera's look at the object's far side, and O_{r-1} completed
again with it → plan on T_r · O_{r-1} → the first grasp the robot finds feasible → optional
wrist capture at pre-grasp → grasp → free space (always) and tactile (on contact)
→ the object tracked again with the hand closed (closing pushes it), and what the hand sensed
moved by the inverse of that pose into the canonical frame → lift → re-complete O_r → stop
once held.

A grasp's evidence is left out, and the iteration says what and why, when the pose that
places it is doubtful (`evidence.grasp_doubts`). When tracking flags its pose as poor (the
object fell or rolled), the new view is registered onto O_{r-1} itself (`viewing.relocate`);
only when that fails too does the run see the object anew: a new canonical frame, and what
was gathered in the old one is dropped. `RunLoop` holds the sequence only: the run's states and
checks are `RunControl`'s, its files the `Artifacts`', its events and stage times the
`Journal`'s, its metrics the `Evaluator`'s.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from shapegrasp.platform.errors import InvalidRequest, NotFound, ShapeGraspError
from shapegrasp.schemas import (
    MOTION,
    CompletionRecord,
    CompletionRequest,
    CompletionResult,
    EventKind,
    GraspRequest,
    IterationRecord,
    ObjectRecord,
    Pose,
    RGBDFrame,
    RunCheckpoint,
    RunRequest,
    RunState,
    RunStatus,
    SegmentResult,
    ShapeMetrics,
    ShapeUpdate,
    Source,
    Stage,
    Timing,
    TrackResult,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.artifacts import view_tag
from shapegrasp.services.orchestrator.choice import PLANNED_KEPT, plan_and_choose, plan_touch
from shapegrasp.services.orchestrator.control import Cancelled, Interrupted, RunControl
from shapegrasp.services.orchestrator.evaluation import in_drop_zone, neighbours_moved
from shapegrasp.services.orchestrator.evidence import (
    CANONICAL,
    completion_request,
    confirms,
    grasp_doubts,
    in_canonical,
    input_points,
    kept_shape,
    merged,
    new_evidence,
    pose_doubts,
    with_grasp,
)
from shapegrasp.services.orchestrator.scene import Table
from shapegrasp.services.orchestrator.viewing import (
    far_side_view,
    relocate,
    seen_whole,
    survey,
    track_closed,
    wrist_view,
)

log = logging.getLogger(__name__)

TABLE_AIM_HEIGHT = 0.05
"""m above the table where the table camera's optical axis first met it (`aim_of`)"""
AIM_DISTANCE = 0.6
"""m ahead of a table camera whose axis meets the table farther, or not at all"""
DROPPED = "dropped on the way to the drop zone"
"""the note of an attempt, and of an object's record, whose object the robot's `place` found
no longer in the hand"""


class RunLoop:
    """The attempts of one run, each a sequence of stages over the services."""

    def __init__(self, run: RunControl) -> None:
        self.run = run
        self.services = run.services
        self.sources = run.request.sources

    def begin(self) -> RunCheckpoint:
        """The object on the table, seen once, completed from the view alone: O_0."""
        with self.run.stage(Stage.scene, 0):
            self.services.scene(self.run.request.scene())
        gathered, metrics = self.first_view(0)
        initial = CompletionRecord(
            mesh=str(self.run.artifacts.mesh(view_tag(0))),
            cloud=str(self.run.artifacts.mesh_cloud(view_tag(0))),
            sources=self.initial_sources(),
            metrics=metrics,
            variants=self._variants(gathered, 0),
        )
        self.run.began(initial, gathered)
        return gathered

    def iteration(
        self, r: int, gathered: RunCheckpoint, track: bool, touch: bool = False
    ) -> tuple[RunCheckpoint, bool]:
        """Attempt r: returns what was gathered after it and whether the object is held. A
        `touch` (after the hold, `RunRequest.explore`) sets a held object down first, closes
        where the shape is least certain and opens again without a lift: it returns whether
        a grasp was executed."""
        run = self.run
        record = IterationRecord(iteration=r, object_id=run.object_id, touch=touch)
        name = f"touch {r}" if touch else f"attempt {r}"
        if touch and run.aloft:
            with run.stage(Stage.place, r):
                self.services.place(MOTION.lift_height)
            run.grasping = run.aloft = False
        tracked = None  # what gave T_r; None while T_r is exact
        if track:
            gathered, tracked = self._found_again(r, gathered, record)
        pose = Pose() if tracked is None else tracked.pose
        if track and self._looks_at_far_side(touch):
            gathered = self._far_side(r, gathered, tracked, pose, record)
        if touch:
            grasp, taught_nothing = plan_touch(run, r, gathered, pose, record), []
        else:
            seen_far_side = record.far_side_points > 0 or self._far_side_seen()

            def look(seen: RunCheckpoint) -> RunCheckpoint:
                return seen if seen_far_side else self._far_side(r, seen, tracked, pose, record)

            grasp, taught_nothing, gathered = plan_and_choose(run, r, gathered, pose, record, look)
        fruitless = [*gathered.fruitless, *taught_nothing]
        if grasp is None:
            gathered = gathered.model_copy(update={"iteration": r, "fruitless": fruitless})
            record.grasp_success = None if touch else False
            run.finished(record, gathered)
            return gathered, False
        wrist = wrist_view(run, r, grasp, pose) if Source.wrist in self.sources else []
        with run.stage(Stage.grasp, r):
            run.grasping = True
            request = GraspRequest(pose=grasp.pose, preshape=grasp.preshape)
            outcome = self.services.execute_grasp(request)
        record.grasp, record.contact = grasp, outcome.contact
        with run.stage(Stage.sense, r):
            free_space = self.services.free_space().cloud
            patches = self.services.tactile().patches if outcome.contact else []
        record.free_space_points = len(free_space.points)
        record.tactile_points = sum(len(p.patch.points) for p in patches)
        with run.stage(Stage.retrack, r):
            closed = track_closed(run, gathered, pose, free_space)
            doubts = grasp_doubts(
                gathered.visual.points, pose, tracked, closed, run.request.evidence
            )
            sensed = [free_space, *[p.patch for p in patches]]
            placed = self.services.to_canonical(sensed, doubts.closed or pose)
        patches = [
            p.model_copy(update={"patch": c}) for p, c in zip(patches, placed[1:], strict=True)
        ]
        record.grasp_shift_m = doubts.shift_m
        kinds = [Source.gripper_free_space, *([Source.tactile] if patches else [])]
        record.left_out = left_out = doubts.left_out(kinds, [Source.wrist] if wrist else [])
        if left_out is not None:
            what, why = ", ".join(left_out.sources), "; ".join(left_out.reasons)
            run.journal.event(
                EventKind.evidence_left_out, f"{name}: {what} left out: {why}", iteration=r
            )
        held, said = False, ""
        if not touch:
            with run.stage(Stage.lift, r):
                held = record.grasp_success = self.services.lift(MOTION.lift_height).held
            said = "held " if held else "not held "
        run.aloft = held
        run.journal.event(
            EventKind.grasp_outcome,
            f"{name}: {said}(contact {outcome.contact}, {len(patches)} tactile patches)",
            iteration=r,
        )
        if not held:
            with run.stage(Stage.release, r):
                self.services.release()
            run.grasping = False
        run.artifacts.write_gripper_free_space(r, placed[0])
        executed = in_canonical(grasp.pose, pose)
        if touch:
            update = {"touched": [*gathered.touched, executed]}
        else:
            nothing = f"{name}: the hand closed without touching the object"
            update = {
                "fruitless": [] if outcome.contact else [*fruitless, nothing],
                "failed_grasps": gathered.failed_grasps + ([] if held else [executed]),
            }
        before = gathered
        gathered = with_grasp(gathered, placed[0], patches, wrist, left_out).model_copy(
            update=update
        )
        planned = [in_canonical(g.pose, pose) for g in record.planned if g.quality > 0]
        request = completion_request(gathered, self.sources, run.request.seed)
        kept, added = None, new_evidence(before, gathered, self.sources)
        if not added or confirms(gathered, added, placed[0]):
            kept = kept_shape(gathered, run.request.seed)
            what = (
                f"only confirms O_{r - 1}: the hand's free space, none of it inside the shape"
                if added
                else "added nothing to complete from"
            )
            run.info(f"{name} {what}: O_{r} is the last shape", iteration=r)
        gathered, record.metrics = self._complete(
            gathered, self.sources, request, r, self.tag(r), planned, executed, kept, pose
        )
        record.mesh = str(run.artifacts.mesh(self.tag(r)))
        record.variants = self._variants(gathered, r)
        record.input_points = input_points(request)
        run.finished(record, gathered)
        return gathered, touch or held

    def _looks_at_far_side(self, touch: bool) -> bool:
        """Whether this iteration looks at the object's far side before it plans: after an
        attempt at this object that did not hold it, and before the first touch (`explore`),
        once the held object is set down; not when nothing touched the object since it was
        last seen so (`_far_side_seen`)."""
        iterations = self.run.status.iterations
        last = iterations[-1] if iterations else None
        if last is None or last.object_id != self.run.object_id or last.touch:
            return False
        return (touch or last.grasp_success is False) and not self._far_side_seen()

    def _far_side_seen(self) -> bool:
        """Whether the wrist camera saw this object's far side since a grasp last closed on it:
        a look now would show the same."""
        for earlier in reversed(self.run.status.iterations):
            if earlier.object_id != self.run.object_id or earlier.grasp is not None:
                return False
            if earlier.far_side_points:
                return True
        return False

    def _far_side(
        self,
        r: int,
        gathered: RunCheckpoint,
        tracked: TrackResult | None,
        pose: Pose,
        record: IterationRecord,
    ) -> RunCheckpoint:
        """The object seen by the wrist camera from the side the table camera cannot see
        (`Source.far_side`), placed with T_r, and O_{r-1} completed again with it: attempt
        (or touch) r plans on what the object's back shows. Nothing changes when T_r is
        doubtful (the view would be misplaced) or the view shows no object, and in a run that
        plans on the true mesh, whose plans no view changes."""
        run = self.run
        unused = Source.far_side not in self.sources or run.request.plan_on_ground_truth
        if unused or gathered.camera is None:
            return gathered
        if doubts := pose_doubts(tracked, run.request.evidence):
            run.info(f"no far-side view: {'; '.join(doubts)}", iteration=r)
            return gathered
        seen = far_side_view(run, r, gathered, pose)
        if seen is None:
            return gathered
        record.far_side_points = len(seen.cloud.points)
        # a new view teaches something: the ladder of plans starts again at its foot
        update = {
            "far_side": [*gathered.far_side, seen.cloud],
            "far_side_cameras": [*gathered.far_side_cameras, seen.camera],
            "fruitless": [],
        }
        gathered = gathered.model_copy(update=update)
        request = completion_request(gathered, self.sources, run.request.seed)
        tag = f"{self.tag(r)}_far_side"
        gathered, record.metrics = self._complete(
            gathered, self.sources, request, r, tag, pose=pose
        )
        record.mesh = record.far_side_mesh = str(run.artifacts.mesh(tag))
        record.input_points = input_points(request)
        return gathered

    def _found_again(
        self, r: int, gathered: RunCheckpoint, record: IterationRecord
    ) -> tuple[RunCheckpoint, TrackResult | None]:
        """T_r, tracked in a new frame from the first view. When tracking flags its pose (the
        object fell, rolled or was pushed), the camera turns to the object should it reach
        the image's edge and tracking tries the whole view; then the view is registered onto
        O_{r-1} (`relocate`); failing that too, the object is seen anew, in a new canonical
        frame where T_r is exact (None)."""
        run = self.run
        with run.stage(Stage.capture, r):
            frame = self.services.capture()
        start = Pose() if run.table is not None else None  # among several: where it was seen
        with run.stage(Stage.track, r):
            tracked = self.services.track(gathered.visual, frame, start)
        record.track_fitness = tracked.fitness
        if tracked.ok:
            return gathered, tracked
        with run.stage(Stage.segment, r):
            found = run.segment(frame)
        turned, found = seen_whole(run, r, frame, found)
        if turned is not frame:
            frame = turned
            with run.stage(Stage.track, r):
                tracked = self.services.track(gathered.visual, frame, start)
            record.track_fitness = tracked.fitness
        if not tracked.ok and (shaped := relocate(run, r, gathered, frame, tracked)):
            tracked, record.relocated = shaped, True
        if tracked.ok:
            return gathered, tracked
        run.info(f"tracking failed ({tracked.reason}); seeing the object anew", iteration=r)
        gathered, _ = self.first_view(r - 1, (frame, found))
        record.resegmented = True
        return gathered, None

    def first_view(
        self,
        iteration: int,
        seen: tuple[RGBDFrame, SegmentResult] | None = None,
        restart: bool | None = None,
    ) -> tuple[RunCheckpoint, ShapeMetrics | None]:
        """Capture and segment (unless `seen` gives both), with the object whole in view
        (`seen_whole`), fix the canonical frame as the world now, and complete from scratch:
        O_iteration (a restart view when `seen`, unless `restart` says otherwise). Among
        several objects, the others completed first where they have no shape yet or moved
        (`complete_neighbours`): the planner keeps clear of them."""
        run = self.run
        restart = seen is not None if restart is None else restart
        if seen is None:
            with run.stage(Stage.capture, iteration):
                frame = self.services.capture()
            with run.stage(Stage.segment, iteration):
                found = run.segment(frame)
            seen = seen_whole(run, iteration, frame, found)
        frame, found = seen
        centre = tuple(float(c) for c in found.cloud.points.mean(axis=0))
        neighbours = None
        if run.table is not None:
            self.complete_neighbours(iteration)
            neighbours = run.table.neighbour_points(run.object_id)
        gathered = RunCheckpoint(
            run_id=run.run_id,
            iteration=iteration,
            object_id=run.object_id,
            neighbours=None
            if neighbours is None
            else neighbours.model_copy(update={"frame": CANONICAL}),
            visual=found.cloud.model_copy(update={"frame": CANONICAL}),
            camera=frame.view(),
            mesh=TriangleMesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64)),
            ground_truth=run.evaluator.truth(centre if run.table is not None else None),
        )
        tag = self.tag(iteration, restart)
        self.run.artifacts.write_view(tag, gathered.visual, frame.view(), gathered.ground_truth)
        sources = self.initial_sources()
        request = completion_request(gathered, sources, self.run.request.seed, warm_start=False)
        return self._complete(gathered, sources, request, iteration, tag)

    def complete_neighbours(self, r: int) -> None:
        """Complete each object but the target that has no shape yet or moved since its last
        (world frame, from the view that last saw it, the objects around it occupied): the
        shapes the planner keeps clear of."""
        run = self.run
        for other in run.table.neighbours(run.object_id):
            if not other.stale:
                continue
            around = run.table.neighbour_points(other.object_id)
            request = CompletionRequest(
                cloud=other.seen.cloud,
                camera=other.camera,
                neighbours=around,
                seed=run.request.seed,
            )
            with run.stage(Stage.complete, r):
                other.mesh = self.services.complete(request).mesh
            other.completed_from = other.centre

    def tag(self, iteration: int, restart: bool = False) -> str:
        return view_tag(iteration, restart, self.run.object_id if self.run.table else None)

    def _complete(
        self,
        gathered: RunCheckpoint,
        sources: list[Source],
        request: CompletionRequest,
        r: int,
        tag: str,
        grasps: list[Pose] | None = None,
        executed: Pose | None = None,
        kept: CompletionResult | None = None,
        pose: Pose | None = None,
    ) -> tuple[RunCheckpoint, ShapeMetrics | None]:
        """Complete O_r (or take `kept` as it), keep its files, measure it (simulation), and
        publish it with what it was completed from and the grasps (canonical frame), and T_r
        (`pose`; identity at a view)."""
        with self.run.stage(Stage.complete, r):
            result = kept or self.services.complete(request)
        for warning in result.warnings:
            self.run.info(f"completion: {warning}", iteration=r)
        mesh = result.mesh.model_copy(update={"frame": CANONICAL})
        cloud = result.cloud.model_copy(update={"frame": CANONICAL})
        self.run.artifacts.write_shape(tag, mesh, cloud)
        update = {"iteration": r, "mesh": mesh, "latent": result.latent, "offset": result.offset}
        gathered = gathered.model_copy(update=update)
        with self.run.stage(Stage.metrics, r):
            metrics, why_not = self.run.evaluator.metrics(gathered)
        if why_not:
            self.run.info(why_not, iteration=r)
        patches = [p.patch for p in gathered.tactile.patches]
        free = [f.cloud for f in gathered.gripper_free_space]
        self.run.journal.shape(
            ShapeUpdate(
                run_id=self.run.run_id,
                object_id=self.run.object_id,
                iteration=r,
                restart=tag.startswith("restart"),
                sources=sources,
                mesh=mesh,
                cloud=cloud,
                camera_cloud=gathered.visual,
                tactile=merged(patches) if patches else None,
                free_space=merged(free) if free else None,
                grasps=(grasps or [])[:PLANNED_KEPT],
                executed=executed,
                metrics=metrics,
                object_pose=pose or Pose(),
                depth=self.run.request.depth,
            ),
            several=self.run.table is not None,
        )
        what = f"object {self.run.object_id}: " if self.run.table is not None else ""
        self.run.journal.event(
            EventKind.shape, f"{what}O_{r} from {', '.join(sources)}", iteration=r
        )
        return gathered, metrics

    def _variants(self, gathered: RunCheckpoint, r: int) -> dict[str, ShapeMetrics]:
        if not self.run.evaluator.wants_variants(gathered):
            return {}
        with self.run.stage(Stage.variants, r):
            measured, earlier = self.run.evaluator.variants(gathered)
        if earlier:
            self.run.info(
                f"variants {', '.join(earlier)}: their evidence is unchanged, so their earlier "
                "completions stand",
                iteration=r,
            )
        return measured

    def initial_sources(self) -> list[Source]:
        return [s for s in (Source.visual, Source.camera_free_space) if s in self.sources]


def alone(run: RunControl, loop: RunLoop, resume: bool) -> bool:
    """One object: O_0 (or the checkpoint), attempts until it is held, then the touches
    (`RunRequest.explore`). Returns whether it was held."""
    gathered = run.store.checkpoint(run.run_id) if resume else None
    gathered = loop.begin() if gathered is None else run.recover(gathered)
    success = any(it.grasp_success for it in run.status.iterations)
    r = gathered.iteration
    while not success and r < run.request.max_iters:
        r += 1
        gathered, success = loop.iteration(r, gathered, track=r > 1 or resume)
    touched = sum(it.touch for it in run.status.iterations)
    for _ in range(touched, run.request.explore if success else 0):
        r += 1
        try:
            gathered, grasped = loop.iteration(r, gathered, track=True, touch=True)
        except ShapeGraspError as failure:  # the object was held: the run succeeded
            run.leave_robot_open()
            run.info(
                f"touch {r} ended at {run.journal.current}: {failure.message}; no more touches",
                iteration=r,
            )
            break
        if not grasped:  # the next plan, on the same shape, would find none either
            break
    return success


def aim_of(frame: RGBDFrame) -> tuple[float, float, float]:
    """The point the camera of `frame` looks at: where its optical axis meets the table (5 cm
    up), or 0.6 m ahead where it meets it farther or not at all."""
    optical = frame.camera_pose.matrix()
    eye, forward = optical[:3, 3], optical[:3, 2]
    ahead = (TABLE_AIM_HEIGHT - eye[2]) / forward[2] if forward[2] < -1e-3 else np.inf
    return tuple(float(v) for v in eye + min(ahead, AIM_DISTANCE) * forward)


def look_at_the_table(run: RunControl, home: tuple[float, float, float] | None) -> RGBDFrame:
    """A frame of the table camera, turned back first to `home` should it have turned to an
    object since (a camera that cannot turn stays as it is)."""
    if home is not None and run.camera_turned:
        try:
            frame = run.services.capture(look_at=home)
            run.camera_turned = False
            return frame
        except InvalidRequest:
            run.camera_turned = False
    return run.services.capture()


def _turn(
    run: RunControl,
    loop: RunLoop,
    r: int,
    gathered: RunCheckpoint,
    record: ObjectRecord,
    records: dict[int, ObjectRecord],
) -> tuple[int, ObjectRecord, bool, bool]:
    """One object's turn of a run with several: attempts until it is held (then set down in
    the drop zone) or `max_iters` are spent, each recorded in `records` as it ends; an object
    dropped on the way to the drop zone ends the turn, to be looked at anew. Returns the last
    iteration, the object's record, whether it was set down in the drop zone and whether it
    was dropped on the way there."""
    request, object_id = run.request, record.object_id
    truth = run.evaluator.identify(record.centre)  # which it is, before a grasp moves it
    held = False
    while not held and record.attempts < request.max_iters:
        r += 1
        standing = run.evaluator.poses()
        try:
            gathered, held = loop.iteration(r, gathered, track=record.attempts > 0)
        except (NotFound, InvalidRequest) as lost:  # knocked off, out of view, view unusable
            run.leave_robot_open()
            update = {"attempts": record.attempts + 1, "note": lost.message}
            run.info(f"object {object_id}: {lost.message}; on to the next", iteration=r)
            return r, record.model_copy(update=update), False, False
        dropped = False
        if held:
            with run.stage(Stage.place, r):
                dropped = not run.services.place(MOTION.lift_height, at=request.drop_zone)
            run.grasping = run.aloft = False
            message = DROPPED if dropped else "held and set down in the drop zone"
            run.info(f"object {object_id} {message}", iteration=r)
        last, now = run.status.iterations[-1], run.evaluator.poses()
        if dropped:
            last = last.model_copy(update={"note": DROPPED})
            run.save(iterations=[*run.status.iterations[:-1], last])
        if (moved := neighbours_moved(standing, now)) is not None:
            last = last.model_copy(update={"neighbours_moved_m": moved})
            run.save(iterations=[*run.status.iterations[:-1], last])
        update = {
            "attempts": record.attempts + 1,
            "mesh": last.mesh or record.mesh,
            "metrics": last.metrics or record.metrics,
        }
        if now is not None and truth is not None:
            placed = held and not dropped
            update["truth_index"] = truth
            update["placed"] = placed and in_drop_zone(now.poses[truth], request.drop_zone)
        record = records[object_id] = record.model_copy(update=update)
        run.save(objects=list(records.values()))
        if dropped:
            return r, record.model_copy(update={"note": DROPPED}), False, True
    return r, record, held, False


def _note_seen(run: RunControl, records: dict[int, ObjectRecord]) -> None:
    """Record where the last view saw each object on the table (a new one gets its record)."""
    for object_id, on_table in run.table.objects.items():
        kept = records.get(object_id)
        seen = on_table.record()
        records[object_id] = (
            seen
            if kept is None
            else kept.model_copy(update={"centre": seen.centre, "points": seen.points})
        )
    run.save(objects=list(records.values()))


def _survey_due(
    request: RunRequest, records: dict[int, ObjectRecord], found: list[int] | None
) -> bool:
    """Whether to survey the table from above now that no object seen waits: with `target:
    all`, first, and again only while every object the last survey found anew (`found`) was
    cleared, so that one it finds but the hand cannot hold ends the run, not another survey."""
    if request.target != "all":
        return False
    return found is None or (bool(found) and all(records[i].success for i in found))


def _wanted(request: RunRequest, records: dict[int, ObjectRecord]) -> list[int]:
    """The objects the run grasps: every one known (`target: all`), or the one."""
    return list(records) if request.target == "all" else [request.target]


def _waiting(request: RunRequest, records: dict[int, ObjectRecord]) -> list[int]:
    """The objects to grasp that have no outcome yet."""
    return [i for i in _wanted(request, records) if i not in records or records[i].success is None]


def clear(run: RunControl, loop: RunLoop, resume: bool) -> bool:
    """Several objects (`RunRequest.several`): look at the table; grasp the target, or each
    object in turn (`target: all`, by id), each with up to `max_iters` attempts of its own
    that plan around the others; set each held object down in the drop zone, look again, go
    on (an object dropped on the way is found where it fell, and its turn goes on with the
    attempts it has left). Returns whether every target was held. A resumed run finds its
    objects again where they stood, and begins its current object anew with the attempts it
    has left."""
    request, table = run.request, run.table
    records = {o.object_id: o for o in run.status.objects}
    checkpoint = run.store.checkpoint(run.run_id) if resume else None
    if checkpoint is None:
        with run.stage(Stage.scene, 0):
            run.services.scene(request.scene())
    else:
        run.table = table = Table(request.drop_zone, list(records.values()))
        run.recover(checkpoint)
    r = max((it.iteration for it in run.status.iterations), default=0)
    home = None  # where the table camera looked at the first view
    fell = None  # the object dropped on the way to the drop zone, to be found where it fell
    survey_found: list[int] | None = None  # the ids the last survey from above found anew
    while True:
        with run.stage(Stage.capture, r):
            frame = look_at_the_table(run, home)
        home = home or aim_of(frame)
        with run.stage(Stage.segment, r):
            found = run.look(frame, fell)
        fell, from_above = None, False
        _note_seen(run, records)
        waiting = _waiting(request, records)
        if not waiting and _survey_due(request, records, survey_found):
            known, survey_found = set(records), []
            if (above := survey(run, r, home)) is not None:
                with run.stage(Stage.segment, r):
                    frame, found, from_above = above, run.look(above), True
                _note_seen(run, records)
                survey_found = [i for i in records if i not in known]
                waiting = _waiting(request, records)
        if not waiting:
            break
        run.object_id = object_id = waiting[0]
        if object_id not in table.objects:
            seen = ", ".join(str(i) for i in table.objects) or "none"
            if request.target != "all":
                raise NotFound(f"object {object_id} is not on the table (objects seen: {seen})")
            note = f"no longer on the table (objects seen: {seen})"
            records[object_id] = records[object_id].model_copy(
                update={"success": False, "note": note}
            )
            run.info(f"object {object_id} is {note}")
            continue
        kept = records[object_id]
        try:
            targeted = run.targeted(found)
            seen = (frame, targeted) if from_above else seen_whole(run, r, frame, targeted)
            gathered, metrics = loop.first_view(r, seen, restart=kept.attempts > 0)
        except (NotFound, InvalidRequest) as unusable:  # e.g. too large to be one object
            records[object_id] = kept.model_copy(
                update={"success": False, "note": unusable.message}
            )
            run.info(f"object {object_id}: {unusable.message}; on to the next", iteration=r)
            continue
        record = kept.model_copy(
            update={
                "initial": kept.initial or metrics,
                "hull": kept.hull or run.evaluator.hull(gathered),
                "mesh": str(run.artifacts.mesh(loop.tag(r))),
                "metrics": metrics,
            }
        )
        if r == 0:
            initial = CompletionRecord(
                mesh=record.mesh, sources=loop.initial_sources(), metrics=metrics
            )
            run.began(initial, gathered)
        else:
            run.store.save_checkpoint(gathered)
        r, record, held, dropped = _turn(run, loop, r, gathered, record, records)
        if dropped and record.attempts < request.max_iters:
            records[object_id] = record.model_copy(update={"note": None})  # on, from a new view
            fell = object_id
            continue
        if not held and record.note is None:
            record = record.model_copy(update={"note": f"not held in {record.attempts} attempts"})
        records[object_id] = record.model_copy(update={"success": held})
        run.save(objects=list(records.values()))
    return all(records[i].success for i in _wanted(request, records))


def execute(run: RunControl, resume: bool = False) -> RunStatus:
    """Move the stored run to a terminal state: running (or resumed from its checkpoint), then
    succeeded, failed (with the stage and the reason), cancelled, or left running for another
    orchestrator when this one stops."""
    started, success = time.perf_counter(), False
    run.save(state=RunState.running, started_at=run.status.started_at or time.time())
    how = "resumed" if resume else "running"
    run.journal.event(EventKind.state, how, state=RunState.running)
    loop = RunLoop(run)
    try:
        run.services.require(run.request.ready_wait_s)
        success = clear(run, loop, resume) if run.request.several else alone(run, loop, resume)
        state, error = RunState.succeeded, None
    except Cancelled:
        run.leave_robot_open()
        state, error = RunState.cancelled, None
    except Interrupted:
        run.leave_robot_open()
        run.info(
            f"interrupted before {run.journal.current}: the orchestrator is stopping; "
            "the run resumes from its last finished iteration"
        )
        return run.status
    except ShapeGraspError as failure:
        run.leave_robot_open()
        state, error = RunState.failed, f"{run.journal.current}: {failure.message}"
    except Exception as failure:  # a bug must end the run with its reason, not hang it
        log.exception("run failed", extra={"run_id": run.run_id})
        state, error = RunState.failed, f"{run.journal.current}: {failure!r}"
    total = (run.status.timing.total_s if resume else 0.0) + time.perf_counter() - started
    run.save(state=state, success=success, error=error, timing=Timing(total_s=total))
    message = error or ("held after the lift" if success else f"state {state.value}")
    run.journal.event(EventKind.error if error else EventKind.state, message, state=state)
    return run.status
