"""What a run feeds completion: the first capture's camera, and a grasp's evidence only when
the pose that places it in the canonical frame can be trusted."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import (
    CameraIntrinsics,
    CameraView,
    EvidenceLimits,
    PointCloud,
    Pose,
    RunCheckpoint,
    Source,
    TactilePatch,
    Timing,
    TrackResult,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.evidence import (
    available,
    completion_request,
    confirms,
    grasp_doubts,
    moved,
    pressed_onto_table,
    with_grasp,
)
from shapegrasp.services.orchestrator.viewing import (
    FAR_SIDE_DISTANCE,
    FAR_SIDE_ELEVATION,
    far_side_palm,
)

SENSED = [Source.gripper_free_space, Source.tactile]
WRIST = [Source.wrist]


def can(centre=(0.1, 0.0, 0.06), radius=0.04, count=500) -> np.ndarray:
    """Points on a vertical cylinder, canonical frame."""
    rng = np.random.default_rng(0)
    angle, height = rng.uniform(0, 2 * np.pi, count), rng.uniform(-0.06, 0.06, count)
    return np.column_stack([radius * np.cos(angle), radius * np.sin(angle), height]) + centre


def tracked(
    pose: Pose,
    fitness: float = 0.95,
    rmse_m: float = 0.001,
    ok: bool = True,
    reason: str = "",
    seen_through: float = 0.01,
) -> TrackResult:
    return TrackResult(
        pose=pose,
        fitness=fitness,
        rmse_m=rmse_m,
        seen_through=seen_through,
        method="icp",
        ok=ok,
        reason=reason,
        cloud=PointCloud(points=can()),
        timing=Timing(total_s=0.1),
    )


def shifted(x: float) -> Pose:
    return Pose(position=(x, 0.0, 0.0))


def test_a_grasp_that_left_the_object_in_place_keeps_all_its_evidence():
    doubts = grasp_doubts(can(), Pose(), None, tracked(shifted(0.001)))
    assert doubts.shift_m == pytest.approx(0.001)
    assert doubts.closed == shifted(0.001)
    assert doubts.left_out(SENSED, WRIST) is None


def test_what_the_closed_hand_sensed_is_placed_where_the_object_was_once_the_hand_closed():
    doubts = grasp_doubts(can(), Pose(), None, tracked(shifted(0.018)))
    assert doubts.closed == shifted(0.018), "not T_r: closing pushed the object 18 mm"
    assert doubts.shift_m == pytest.approx(0.018)
    assert doubts.left_out(SENSED, WRIST) is None


def test_a_turn_while_the_hand_closed_counts_by_how_far_the_object_s_points_move():
    turn = Rotation.from_euler("z", 10, degrees=True)
    centre = np.array([0.1, 0.0, 0.06])
    about_centre = Pose(
        position=tuple(centre - turn.apply(centre)), orientation=tuple(turn.as_quat())
    )
    doubts = grasp_doubts(can(centre), Pose(), None, tracked(about_centre))
    assert doubts.shift_m == pytest.approx(2 * 0.04 * np.sin(np.radians(5)), rel=0.02)


def test_the_shift_is_measured_from_the_tracked_pose_before_the_grasp_not_from_the_first_view():
    before = shifted(0.05)  # the object was moved 5 cm since the first capture, and tracked
    doubts = grasp_doubts(can(), before, tracked(before), tracked(shifted(0.052)))
    assert doubts.shift_m == pytest.approx(0.002)
    assert doubts.left_out(SENSED, WRIST) is None


def test_the_wrist_view_is_left_out_when_the_pose_before_the_grasp_fits_poorly():
    before = shifted(0.05)
    doubts = grasp_doubts(
        can(), before, tracked(before, fitness=0.7, rmse_m=0.0024), tracked(before)
    )
    left = doubts.left_out(SENSED, WRIST)
    assert left.sources == WRIST, "what the closed hand sensed is placed by the later pose"
    assert left.reasons == ["T_r fits poorly: ICP fitness 0.70 (evidence needs ≥ 0.80)"]
    assert doubts.left_out(SENSED, []) is None, "nothing to leave out without a wrist view"
    limits = EvidenceLimits(min_fitness=0.6, max_rmse_m=0.002)
    strict = grasp_doubts(
        can(),
        before,
        tracked(before, fitness=0.7, rmse_m=0.0024),
        tracked(before, rmse_m=0.001),
        limits,
    )
    assert strict.left_out(SENSED, WRIST).reasons == [
        "T_r fits poorly: ICP RMSE 2.4 mm (evidence needs ≤ 2.0 mm)"
    ]


def test_what_the_closed_hand_sensed_is_left_out_when_the_object_cannot_be_tracked_under_it():
    doubts = grasp_doubts(can(), Pose(), None, "no object left after table removal")
    left = doubts.left_out(SENSED, WRIST)
    assert doubts.closed is None and doubts.shift_m is None and left.sources == SENSED
    assert left.reasons == [
        "the object could not be tracked with the hand closed (no object "
        "left after table removal): where it was then is unknown"
    ]
    hidden = grasp_doubts(can(), Pose(), None, tracked(Pose(), fitness=0.2, ok=False))
    assert hidden.closed is None and hidden.left_out(SENSED, WRIST).reasons == [
        "the pose with the hand closed fits poorly: ICP fitness 0.20 (evidence needs ≥ 0.30)"
    ]


def test_under_the_hand_half_the_object_may_be_hidden_but_the_fit_must_be_close():
    half = tracked(shifted(0.03), fitness=0.47, rmse_m=0.0022, ok=False, reason="poor fit")
    hidden = grasp_doubts(can(), Pose(), None, half)
    assert hidden.closed == shifted(0.03) and hidden.left_out(SENSED, WRIST) is None
    loose = grasp_doubts(can(), Pose(), None, tracked(shifted(0.01), rmse_m=0.003))
    assert loose.closed is None
    assert loose.left_out(SENSED, WRIST).reasons == [
        "the pose with the hand closed fits poorly: ICP RMSE 3.0 mm (evidence needs ≤ 2.5 mm)"
    ]


def test_a_pose_the_view_sees_through_is_not_trusted_however_well_it_fits():
    wrong = tracked(shifted(0.06), fitness=0.76, seen_through=0.125)
    doubts = grasp_doubts(can(), Pose(), None, wrong)
    assert doubts.closed is None
    assert doubts.left_out(SENSED, WRIST).reasons == [
        "the view contradicts the pose with the hand closed: the camera sees through 12% of the "
        "object so placed (evidence allows 4%)"
    ]
    before = shifted(0.02)
    seen_past = grasp_doubts(can(), before, tracked(before, seen_through=0.2), tracked(before))
    assert seen_past.left_out(SENSED, WRIST).sources == WRIST


def gathered(camera: CameraView | None = None) -> RunCheckpoint:
    return RunCheckpoint(
        run_id="r",
        iteration=0,
        visual=PointCloud(frame="canonical", points=can()),
        camera=camera,
        mesh=TriangleMesh(vertices=np.zeros((0, 3)), faces=np.zeros((0, 3), np.int64)),
    )


def test_the_camera_of_the_first_capture_is_the_camera_free_space_of_a_completion():
    camera = CameraView(
        intrinsics=CameraIntrinsics(width=640, height=480, fx=600, fy=600, cx=319.5, cy=239.5),
        pose=Pose(position=(-0.5, 0.0, 0.3)),
    )
    assert Source.camera_free_space in available(gathered(camera))
    assert Source.camera_free_space not in available(gathered())
    request = completion_request(gathered(camera), [Source.visual, Source.camera_free_space], 0)
    assert request.camera == camera and request.free_space == []
    assert completion_request(gathered(camera), [Source.visual], 0).camera is None


def test_the_far_side_views_are_completed_with_as_other_views_when_the_run_uses_them():
    back = PointCloud(frame="canonical", points=can()[:100])
    wrist = PointCloud(frame="canonical", points=can()[100:150])
    both = gathered().model_copy(update={"far_side": [back], "wrist": [wrist]})
    assert {Source.far_side, Source.wrist} <= available(both)
    request = completion_request(both, [Source.visual, Source.far_side, Source.wrist], 0)
    assert [len(v.points) for v in request.views] == [50, 100]
    assert completion_request(both, [Source.visual, Source.wrist], 0).views == [wrist]


def test_the_far_side_camera_stands_beyond_the_object_looking_down_at_its_centre():
    camera = CameraView(
        intrinsics=CameraIntrinsics(width=640, height=480, fx=600, fy=600, cx=319.5, cy=239.5),
        pose=Pose(position=(-0.5, 0.0, 0.3)),
    )
    moved_by = Pose(position=(0.05, 0.1, 0.0))  # T_r: the object was pushed since the view
    palm = far_side_palm(gathered(camera), moved_by).matrix()
    centre = (can().min(axis=0) + can().max(axis=0)) / 2 + [0.05, 0.1, 0.0]
    eye, forward = palm[:3, 3], palm[:3, 2]
    assert np.linalg.norm(eye - centre) == pytest.approx(FAR_SIDE_DISTANCE)
    assert np.allclose(forward, (centre - eye) / FAR_SIDE_DISTANCE)
    assert np.degrees(np.arcsin(-forward[2])) == pytest.approx(np.degrees(FAR_SIDE_ELEVATION))
    table_camera = np.array([-0.5 + 0.05, 0.1])  # moved by T_r as the object is
    away = (centre[:2] - table_camera) / np.linalg.norm(centre[:2] - table_camera)
    assert (eye[:2] - centre[:2]) @ away > 0.99 * FAR_SIDE_DISTANCE * np.cos(FAR_SIDE_ELEVATION)
    assert palm[2, 1] < 0, "the image is upright: its y (down) points down in the world"


def test_left_out_evidence_is_not_gathered_and_the_rest_is():
    free = PointCloud(frame="canonical", points=can(centre=(0.1, 0.0, 0.26)))
    patch = TactilePatch(
        sensor="pad", force=1.0, patch=PointCloud(frame="canonical", points=can()[:20])
    )
    wrist = PointCloud(frame="canonical", points=can()[:100])
    doubts = grasp_doubts(can(), Pose(), None, "the hand hides the object")
    kept = with_grasp(gathered(), free, [patch], [wrist], doubts.left_out(SENSED, WRIST))
    assert kept.gripper_free_space == [] and kept.tactile.patches == []
    assert len(kept.wrist) == 1
    everything = with_grasp(gathered(), free, [patch], [wrist])
    assert available(everything) == {Source.visual, *SENSED, *WRIST}


def test_free_space_wholly_outside_the_last_shape_confirms_it_and_a_point_inside_does_not():
    box = trimesh.creation.box((0.08, 0.08, 0.12))
    box.apply_translation((0.1, 0.0, 0.06))
    shape = gathered().model_copy(
        update={"mesh": TriangleMesh(frame="canonical", vertices=box.vertices, faces=box.faces)}
    )
    outside = can(centre=(0.1, 0.0, 0.06), radius=0.06)  # a hand closed round the box
    free = PointCloud(frame="canonical", points=outside)
    only_free = [Source.gripper_free_space]
    assert confirms(shape, only_free, free)
    into = PointCloud(frame="canonical", points=np.vstack([outside, [[0.1, 0.0, 0.06]]]))
    assert not confirms(shape, only_free, into)
    assert not confirms(shape, [Source.gripper_free_space, Source.tactile], free)
    assert not confirms(gathered(), only_free, free), "no shape yet: nothing to confirm"


def test_a_tipped_completion_is_pressed_onto_the_table_where_it_reached_into_it():
    """A completion tipped 30° by the tracked pose reaches 2 cm into the table; pressed onto
    it, the part above keeps its place and nothing is below z = 0."""
    box = trimesh.creation.box((0.05, 0.07, 0.09))
    box.apply_translation((0.0, 0.0, 0.045))
    tipped = trimesh.transformations.rotation_matrix(np.radians(30), (0, 1, 0))
    tipped[2, 3] = -0.01
    placed = moved(TriangleMesh(vertices=box.vertices, faces=box.faces), Pose.from_matrix(tipped))
    assert placed.vertices[:, 2].min() < -0.015
    pressed = pressed_onto_table(placed)
    above = placed.vertices[:, 2] >= 0
    assert np.array_equal(pressed.vertices[above], placed.vertices[above])
    assert pressed.vertices[:, 2].min() == 0.0 and np.array_equal(pressed.faces, placed.faces)
