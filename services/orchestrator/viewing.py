"""Keeping the object in view and knowing where it is: the table camera turned to an object at
the image's edge, the wrist view at pre-grasp, the wrist camera's look at the object's far
side after a failed attempt, its survey of the table from above, tracking under the closed
hand, and finding the object again from its shape when the first view no longer registers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.platform.errors import Infeasible, InvalidRequest, ShapeGraspError
from shapegrasp.schemas import (
    MOTION,
    CameraView,
    GraspCandidate,
    PointCloud,
    Pose,
    RGBDFrame,
    RunCheckpoint,
    SegmentResult,
    Stage,
    TrackResult,
)
from shapegrasp.schemas.geometry import optical_pose, transformed
from shapegrasp.services.orchestrator.control import RunControl

SHAPE_SAMPLES = 4000
"""surface points of O_{r-1} that a lost object's new view is registered onto"""
SHAPE_SEEN_THROUGH = 0.10
"""at most this share of O_{r-1}'s points, placed by the pose found from it, may lie where the
camera sees farther: a whole surface has more points at its silhouette than a view (5 % for
a tipped shape at its true pose), a wrong pose puts many where the table shows"""
SURVEY_HEIGHT = 0.6
"""m above the table from which the wrist camera, looking straight down, surveys it: its view
(42° high, 55° wide) spans 0.46 × 0.62 m there"""
FAR_SIDE_DISTANCE = 0.4
"""m from the object's centre to the wrist camera that looks at its far side"""
FAR_SIDE_ELEVATION = np.radians(35.0)
"""how far above the horizontal that camera looks down at the object's centre"""
AIM_TRIES = 2
"""how often the table camera turns towards an object that reaches the image's edge: the
first turn centres the part it saw, the second the whole that this turn brought into view"""


def wrist_view(run: RunControl, r: int, grasp: GraspCandidate, pose: Pose) -> list[PointCloud]:
    """The object seen by the wrist camera at pre-grasp, in the canonical frame; with several
    on the table, the one seen nearest where the table camera last saw it."""
    with run.stage(Stage.wrist, r):
        palm = grasp.pose.backed_off(MOTION.pre_grasp_distance)
        seen = _seen_by_wrist(run, r, palm, pose, "wrist view")
    if seen is None:
        return []
    run.artifacts.write_wrist_view(r, seen.cloud)
    return [seen.cloud]


@dataclass(frozen=True)
class WristView:
    """What the wrist camera saw of the object, and that camera, both in the canonical frame."""

    cloud: PointCloud
    camera: CameraView


def far_side_pose(centre: np.ndarray, camera: np.ndarray) -> Pose:
    """The optical frame of a camera looking at the far side of an object centred at `centre`
    from a camera at `camera` (world, m): `FAR_SIDE_DISTANCE` from the centre, beyond it as
    that camera sees it, looking down at it from `FAR_SIDE_ELEVATION`."""
    away = (centre[:2] - camera[:2]) / np.linalg.norm(centre[:2] - camera[:2])
    eye = centre + FAR_SIDE_DISTANCE * np.array(
        [*(np.cos(FAR_SIDE_ELEVATION) * away), np.sin(FAR_SIDE_ELEVATION)]
    )
    return optical_pose(eye, centre)


def far_side_palm(gathered: RunCheckpoint, pose: Pose) -> Pose:
    """Where the wrist camera looks at the object's far side from (`far_side_pose`): the
    centre of O_{r-1}'s box and the first capture's camera, both at T_r (`pose`)."""
    shape = gathered.mesh.vertices if len(gathered.mesh.faces) else gathered.visual.points
    to_world = pose.matrix()
    centre = transformed((shape.min(axis=0) + shape.max(axis=0))[None] / 2, to_world)[0]
    return far_side_pose(centre, (to_world @ gathered.camera.pose.matrix())[:3, 3])


def far_side_view(run: RunControl, r: int, gathered: RunCheckpoint, pose: Pose) -> WristView | None:
    """The object seen by the wrist camera from its far side (`far_side_palm`), in the
    canonical frame: the side the table camera cannot see, which a failed attempt often
    failed on. None, with why, when the robot cannot take that view or it shows no object."""
    with run.stage(Stage.wrist, r):
        seen = _seen_by_wrist(run, r, far_side_palm(gathered, pose), pose, "far-side view")
    if seen is not None:
        run.artifacts.write_far_side_view(r, seen.cloud)
    return seen


def _seen_by_wrist(run: RunControl, r: int, palm: Pose, pose: Pose, what: str) -> WristView | None:
    """The object in a frame of the wrist camera at `palm`, and that camera, moved by T_r^-1
    (`pose`) into the canonical frame; with several on the table, the object seen nearest
    where the table camera last saw it. None, with why, when there is none."""
    several = run.table is not None
    try:
        frame = run.services.capture(palm)
    except (InvalidRequest, Infeasible) as error:  # a robot that cannot take this view
        run.info(f"{what} not taken: {error.message}", iteration=r)
        return None
    try:
        found = run.services.segment(frame, all_objects=several)
    except ShapeGraspError as error:
        run.info(f"{what} not used: {error.message}", iteration=r)
        return None
    seen = run.table.nearest(found, run.object_id) if several else found.cloud
    if seen is None:
        run.info(f"{what} not used: no object in it", iteration=r)
        return None
    [cloud] = run.services.to_canonical([seen], pose)
    camera = frame.view()
    to_canonical = np.linalg.inv(pose.matrix()) @ camera.pose.matrix()
    return WristView(cloud, camera.model_copy(update={"pose": Pose.from_matrix(to_canonical)}))


def survey(run: RunControl, r: int, over: tuple[float, float, float]) -> RGBDFrame | None:
    """A frame of the wrist camera looking straight down on the table from `SURVEY_HEIGHT`
    above `over` (its x and y): it sees what stands hidden behind other objects from the
    table camera. None, with why, for a robot that refuses to take it."""
    down = Rotation.from_euler("x", np.pi).as_quat()
    palm = Pose(position=(over[0], over[1], SURVEY_HEIGHT), orientation=tuple(down))
    with run.stage(Stage.capture, r):
        try:
            return run.services.capture(palm)
        except (InvalidRequest, Infeasible) as error:
            run.info(f"no survey of the table from above: {error.message}", iteration=r)
            return None


def seen_whole(
    run: RunControl, r: int, frame: RGBDFrame, found: SegmentResult
) -> tuple[RGBDFrame, SegmentResult]:
    """The object in view: while its pixels reach the image's edge (it was pushed or knocked
    partly out of the view, or lies away from where the camera looks), the table camera turns
    to look at the centre of what it saw of it and takes the frame again, up to `AIM_TRIES`
    times. A camera that cannot turn leaves the view as it is."""
    for _ in range(AIM_TRIES):
        if not found.reaches_image_border:
            break
        centre = tuple(float(c) for c in found.cloud.points.mean(axis=0))
        try:
            with run.stage(Stage.capture, r):
                frame = run.services.capture(look_at=centre)
        except InvalidRequest as error:
            run.info(f"the object reaches the image's edge: {error.message}", iteration=r)
            break
        run.camera_turned = True
        run.info(
            "the object reached the image's edge: the table camera turned to look at "
            f"({centre[0]:.3f}, {centre[1]:.3f}, {centre[2]:.3f}) m",
            iteration=r,
        )
        with run.stage(Stage.segment, r):
            found = run.segment(frame)
    return frame, found


def track_closed(
    run: RunControl, gathered: RunCheckpoint, pose: Pose, hand: PointCloud
) -> TrackResult | str:
    """The object tracked with the hand closed on it (ICP from T_r and, when the view
    contradicts that, from around it: the hand pushed the object; what lies near the hand's
    points left out of the view), or why it could not be."""
    frame = run.services.capture()
    limit = run.request.evidence.max_seen_through
    try:
        return run.services.track(
            gathered.visual, frame, initial=pose, exclude=hand, max_seen_through=limit
        )
    except InvalidRequest as error:  # e.g. the hand hides the object
        return error.message


def relocate(
    run: RunControl, r: int, gathered: RunCheckpoint, frame: RGBDFrame, lost: TrackResult
) -> TrackResult | None:
    """T_r from the shape when the first view no longer registers (the object was pushed or
    turned so far that the two views barely overlap): the new view registered onto
    O_{r-1}'s whole surface. None when that fits poorly too, or the camera sees through the
    shape so placed; the run then sees the object anew."""
    if not len(gathered.mesh.faces):
        return None
    shape = trimesh.Trimesh(gathered.mesh.vertices, gathered.mesh.faces)
    points, _ = trimesh.sample.sample_surface_even(shape, SHAPE_SAMPLES, seed=run.request.seed)
    start = Pose() if run.table is not None else None  # among several: where it was seen
    with run.stage(Stage.track, r):
        found = run.services.track(PointCloud(points=points), frame, start, shape=True)
    if not found.ok or found.seen_through > SHAPE_SEEN_THROUGH:
        why = found.reason or (
            f"the camera sees through {found.seen_through:.0%} of it so placed (at most "
            f"{SHAPE_SEEN_THROUGH:.0%})"
        )
        run.info(f"O_{r - 1} does not explain the new view either: {why}", iteration=r)
        return None
    run.info(
        f"tracking the first view failed ({lost.reason}); O_{r - 1} explains the new view "
        f"(fitness {found.fitness:.2f}, seen through {found.seen_through:.1%}): its pose is T_{r}",
        iteration=r,
    )
    return found
