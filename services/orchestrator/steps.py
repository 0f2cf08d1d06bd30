"""The steps of an attempt that take more than one call: choosing a grasp, the wrist view,
tracking under the closed hand."""

from __future__ import annotations

from typing import TYPE_CHECKING

from shapegrasp.errors import InvalidRequest, ShapeGraspError
from shapegrasp.schemas import (
    GraspCandidate,
    GraspRequest,
    IterationRecord,
    PlanJob,
    PlannerParams,
    PointCloud,
    Pose,
    RunCheckpoint,
    Stage,
    TrackResult,
)
from shapegrasp.services.orchestrator.evidence import moved

if TYPE_CHECKING:
    from shapegrasp.services.orchestrator.control import RunControl

PLANNED_KEPT = 20
PRE_GRASP_DISTANCE = 0.10


def plan_and_choose(
    run: RunControl, r: int, gathered: RunCheckpoint, pose: Pose, record: IterationRecord
) -> GraspCandidate | None:
    """Plan on the mesh at its current pose; the best grasp the robot finds feasible."""
    q, mesh = run.request, gathered.mesh
    if q.plan_on_ground_truth:
        if gathered.ground_truth is None:
            raise InvalidRequest("plan_on_ground_truth needs a robot that knows the truth")
        mesh = gathered.ground_truth
    job = PlanJob(
        job_id=f"{run.run_id}-{r}",
        mesh=moved(mesh, pose),
        gripper=q.gripper,
        params=PlannerParams(samples=q.planner_samples, seed=q.seed * 1000 + r),
        first_k=q.planner_first_k,
    )
    with run.stage(Stage.plan, r):
        planned = run.services.plan(job)
    record.planned = planned.grasps[:PLANNED_KEPT]
    good = [g for g in planned.grasps if g.quality > 0]
    with run.stage(Stage.check, r):
        for grasp in good:
            if run.services.check_grasp(GraspRequest(pose=grasp.pose)).feasible:
                return grasp
    record.note = planned.reason or (
        f"no feasible grasp: {len(good)} of {planned.candidates_simulated} simulated "
        "candidates held the object, the robot refused each"
    )
    run.info(record.note, iteration=r)
    return None


def wrist_view(run: RunControl, r: int, grasp: GraspCandidate, pose: Pose) -> list[PointCloud]:
    """The object seen by the wrist camera at pre-grasp, in the canonical frame."""
    with run.stage(Stage.wrist, r):
        frame = run.services.capture(grasp.pose.backed_off(PRE_GRASP_DISTANCE))
        try:
            found = run.services.segment(frame)
        except ShapeGraspError as error:
            run.info(f"wrist view not used: {error.message}", iteration=r)
            return []
        [cloud] = run.services.to_canonical([found.cloud], pose)
    run.artifacts.write_wrist_view(r, cloud)
    return [cloud]


def track_closed(
    run: RunControl, gathered: RunCheckpoint, pose: Pose, hand: PointCloud
) -> TrackResult | str:
    """The object tracked with the hand closed on it (ICP from T_r, what lies near the hand's
    points left out of the view), or why it could not be."""
    frame = run.services.capture()
    try:
        return run.services.track(gathered.visual, frame, initial=pose, exclude=hand)
    except InvalidRequest as error:  # e.g. the hand hides the object
        return error.message
