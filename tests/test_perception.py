"""Perception on frames of the simulated world, where ground truth is known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import trimesh
from pydantic import ValidationError
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from shapegrasp.platform import keys
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    CaptureRequest,
    Empty,
    GraspRequest,
    PointCloud,
    Pose,
    RGBDFrame,
    SceneRequest,
    SegmentRequest,
    TrackRequest,
    TransformRequest,
)
from shapegrasp.services.completion.household import HOUSEHOLD
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.perception.tracking import seen_through, track, track_shape
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.services.robot_bridge.picture import top_grasp
from shapegrasp.sim.world import SimWorld

from .conftest import wait_until

DATA = Path(pybullet_data.getDataPath())
BOTTLE = Path(__file__).parents[1] / "shapegrasp" / "assets" / "objects" / "bottle.obj"
OBJECTS = {
    "box": (None, 1.0),
    "mug": (DATA / "objects" / "mug.obj", 1.0),
    "blob": (DATA / "random_urdfs" / "000" / "000.obj", 0.015),
}


def world_with(name: str, tmp_path: Path, yaw: float = 0.3) -> SimWorld:
    path, scale = OBJECTS[name]
    if path is None:
        path = tmp_path / "box.obj"
        trimesh.creation.box((0.06, 0.08, 0.12)).export(path)
    world = SimWorld()
    world.load_object(path, yaw=yaw, scale=scale)
    return world


@pytest.fixture(params=sorted(OBJECTS))
def world(request, tmp_path):
    world = world_with(request.param, tmp_path)
    yield world
    world.close()


def surface_distance(world: SimWorld, points: np.ndarray) -> np.ndarray:
    return np.abs(trimesh.proximity.signed_distance(world.ground_truth_mesh(), points))


def test_segmented_points_lie_on_the_true_surface_with_normals_to_the_camera(world):
    found = segment(world.capture())
    assert len(found.points) == 3000
    assert np.mean(surface_distance(world, found.points) < 0.003) >= 0.99
    to_camera = np.einsum("ij,ij->i", found.eye - found.points, found.normals)
    assert np.mean(to_camera > 0) >= 0.95
    assert found.plane[2] == pytest.approx(1.0, abs=1e-3)  # the table, normal up


def move(world: SimWorld, offset: tuple[float, float], yaw_deg: float, tip_deg: float = 0.0):
    """Move the object; returns the true T with p_now = T · p_before."""
    before = world.ground_truth_pose()
    turn = Rotation.from_euler("zx", [yaw_deg, tip_deg], degrees=True)
    position = np.array(before.position) + np.array([*offset, 0.0])
    if tip_deg:
        position[2] = max(world.object_mesh.extents[:2]) / 2 + 0.002
    orientation = turn * Rotation.from_quat(before.orientation)
    world.set_object_pose(Pose(position=tuple(position), orientation=tuple(orientation.as_quat())))
    return world.ground_truth_pose().matrix() @ np.linalg.inv(before.matrix())


def pose_error(estimate: np.ndarray, truth: np.ndarray, at: np.ndarray) -> tuple[float, float]:
    """Position error (m) at the object's centre and rotation error (degrees)."""
    moved = estimate[:3, :3] @ at + estimate[:3, 3]
    expected = truth[:3, :3] @ at + truth[:3, 3]
    angle = Rotation.from_matrix(estimate[:3, :3] @ truth[:3, :3].T).magnitude()
    return float(np.linalg.norm(moved - expected)), float(np.degrees(angle))


def test_known_rigid_motion_is_tracked_within_5_mm_and_3_degrees(world):
    canonical = segment(world.capture()).points
    centre = world.ground_truth_mesh().centroid
    truth = move(world, (0.03, 0.04), 30.0)  # 5 cm and 30° about z
    result = track(canonical, segment(world.capture()).points)
    assert result.ok, result.reason
    position_error, angle_error = pose_error(result.transform, truth, centre)
    assert position_error < 0.005
    assert angle_error < 3.0


def test_a_round_objects_free_turn_is_not_flagged_and_the_pose_places_it_on_its_surface():
    """A peach's view pins its position but not its turn about its centre; that turn is a
    symmetry of what was seen, so the pose is good: the canonical points land on the surface."""
    world = SimWorld()
    world.load_object(HOUSEHOLD / "plastic_peach.ply", yaw=0.3)
    canonical = segment(world.capture()).points
    move(world, (0.02, 0.01), 20.0)
    result = track(canonical, segment(world.capture()).points)
    assert result.ok, result.reason
    placed = canonical @ result.transform[:3, :3].T + result.transform[:3, 3]
    assert np.mean(surface_distance(world, placed) < 0.003) >= 0.95
    world.close()


@pytest.mark.parametrize("name", ["box", "mug", "blob"])
def test_tipped_object_is_tracked_correctly_or_flagged_never_wrong_and_good(name, tmp_path):
    world = world_with(name, tmp_path)
    canonical = segment(world.capture()).points
    centre = world.ground_truth_mesh().centroid
    truth = move(world, (0.0, 0.0), 0.0, tip_deg=90.0)
    result = track(canonical, segment(world.capture()).points)
    position_error, angle_error = pose_error(result.transform, truth, centre)
    correct = position_error < 0.005 and angle_error < 3.0
    assert correct or not result.ok, (position_error, angle_error, result)
    if not result.ok:
        assert result.reason.startswith(("poor fit", "poorly constrained"))
    world.close()


@pytest.mark.parametrize("name", ["box", "mug", "blob"])
def test_a_tipped_object_is_found_again_from_its_whole_shape_never_wrong_and_good(name, tmp_path):
    """After a tip and a turn the first view and the new one barely overlap; the whole shape
    (here the true one, standing in for O_{r-1}) still explains the new view. Right means
    the shape so placed lies on the object (a box turned half round is the same box); a pose
    that is not right is flagged (the mug's handle hides, and its body fits any turn)."""
    world = world_with(name, tmp_path)
    shape, _ = trimesh.sample.sample_surface_even(world.ground_truth_mesh(), 4000, seed=0)
    move(world, (0.02, 0.0), 40.0, tip_deg=90.0)
    frame = world.capture()
    result = track_shape(shape, segment(frame).points, frame)
    placed = shape @ result.transform[:3, :3].T + result.transform[:3, 3]
    off = float(np.mean(surface_distance(world, placed)))
    assert off < 0.003 or not result.ok, (off, result)
    assert result.ok or name == "mug", result.reason
    assert not result.ok or seen_through(placed, frame) < 0.1
    world.close()


@pytest.mark.parametrize("name", ["box", "mug", "blob"])
def test_a_view_sees_through_a_pose_centimetres_off_but_not_one_a_pixel_off(name, tmp_path):
    """Moved 1.5 mm across the view, the first view's points along the silhouette land on the
    table behind: pixel by pixel the camera sees through some of them, within the 2 mm
    tolerance it sees through none. Moved 3 cm, it sees through many either way."""
    world = world_with(name, tmp_path)
    frame = world.capture()
    points = segment(frame).points
    across = np.cross(frame.camera_pose.matrix()[:3, 2], (0.0, 0.0, 1.0))
    across /= np.linalg.norm(across)
    assert seen_through(points, frame) == 0.0
    assert seen_through(points + 0.0015 * across, frame, tolerance=0.0) > 0.0
    assert seen_through(points + 0.0015 * across, frame) == 0.0
    assert seen_through(points + 0.03 * across, frame) > 0.1
    world.close()


@pytest.mark.parametrize("name", ["mug", "blob"])
def test_an_object_pushed_beyond_icps_reach_is_found_from_around_its_last_pose(name, tmp_path):
    """5 cm and 30° from the last pose: ICP from there alone settles off the object, and
    the frame sees through it; started again from that pose moved onto the view and turned
    about the vertical, it finds the object."""
    world = world_with(name, tmp_path)
    canonical = segment(world.capture()).points
    centre = world.ground_truth_mesh().centroid
    truth = move(world, (0.05, 0.0), 30.0)
    frame = world.capture()
    seen = segment(frame).points
    alone = track(canonical, seen, start=np.eye(4))
    assert pose_error(alone.transform, truth, centre)[0] > 0.02
    result = track(canonical, seen, start=np.eye(4), frame=frame)
    assert result.ok, result.reason
    assert result.method == "icp from a pushed start"
    position_error, angle_error = pose_error(result.transform, truth, centre)
    assert position_error < 0.002
    assert angle_error < 3.0
    placed = [canonical @ t.transform[:3, :3].T + t.transform[:3, 3] for t in (alone, result)]
    assert seen_through(placed[0], frame) > 3 * seen_through(placed[1], frame)
    world.close()


def test_with_the_closed_hand_in_view_the_object_is_tracked_from_its_last_pose(tmp_path):
    """The hand closing on the bottle pushes and tilts it: seen past the hand's points, ICP
    from the pose before the grasp finds the pose after it, but for a turn about the bottle's
    own axis, which no view of a round bottle shows."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(BOTTLE)))
        canonical = segment(robot.capture(CaptureRequest())).points
        before = robot.world.ground_truth_pose().matrix()
        height = float(canonical[:, 2].max())
        robot.execute_grasp(top_grasp(height, depth=float(np.clip(0.17 - height, 0.10, 0.16))))
        truth = robot.world.ground_truth_pose().matrix() @ np.linalg.inv(before)
        hand = robot.free_space(Empty()).cloud.points
        seen = segment(robot.capture(CaptureRequest()), exclude=hand, exclude_radius=0.01)
        assert cKDTree(hand).query(seen.points)[0].min() >= 0.01
        result = track(canonical, seen.points, start=np.eye(4))
        assert result.ok, result.reason
        centre = robot.world.ground_truth_mesh().centroid
        position_error, _ = pose_error(result.transform, truth, centre)
        assert position_error < 0.002, position_error
        error = Rotation.from_matrix(result.transform[:3, :3] @ truth[:3, :3].T).as_rotvec()
        axis = truth[:3, :3] @ [0.0, 0.0, 1.0]  # the bottle's axis, upright before the grasp
        tilt_error = np.degrees(np.linalg.norm(error - (error @ axis) * axis))
        assert tilt_error < 1.0, tilt_error
        placed = canonical @ result.transform[:3, :3].T + result.transform[:3, 3]
        assert np.mean(surface_distance(robot.world, placed) < 0.002) >= 0.95
        moved = canonical @ truth[:3, :3].T + truth[:3, 3] - canonical
        assert np.linalg.norm(moved, axis=1).max() > 0.002, "the grasp moved the bottle"
        frame = robot.capture(CaptureRequest())
        assert seen_through(placed, frame) < 0.03, "the hand hides, it does not see through"
        assert seen_through(np.add(placed, (0.0, 0.03, 0.0)), frame) > 0.1, "3 cm off: seen through"
    finally:
        robot.close()


def test_with_the_arm_in_view_the_object_is_segmented_where_it_was_not_the_arm():
    """The Barrett's claw closed on the green cup (a grasp of the bench's), carried by the
    iiwa: the arm's links are the cluster nearest the workspace centre. Where the cup's first
    view lies at its last pose, the cup is found."""
    robot = SimulatedRobot()
    try:
        scene = SceneRequest(
            object=str(HOUSEHOLD / "green_cup.ply"), yaw=0.4216, gripper="barrett", arm="kuka_iiwa"
        )
        robot.scene(scene)
        canonical = segment(robot.capture(CaptureRequest())).points
        claw = Pose(
            position=(0.0076, -0.0007, 0.2075), orientation=(0.3824, 0.9234, -0.0092, -0.0311)
        )
        robot.execute_grasp(GraspRequest(pose=claw, pre_grasp_distance=0.1, preshape="claw"))
        hand = robot.free_space(Empty()).cloud.points
        frame = robot.capture(CaptureRequest())
        on_cup = {}
        for rule, expected in (("centre", None), ("expected", canonical)):
            seen = segment(frame, exclude=hand, exclude_radius=0.01, expected=expected).points
            on_cup[rule] = np.mean(surface_distance(robot.world, seen) < 0.003)
        assert on_cup["centre"] < 0.05, "the arm, not the cup, is nearest the workspace centre"
        assert on_cup["expected"] > 0.95, on_cup
    finally:
        robot.close()


def test_external_mask_replaces_table_removal(tmp_path):
    world = world_with("box", tmp_path)
    frame = world.capture()
    reference = segment(frame)
    masked = segment(frame.model_copy(update={"mask": reference.mask}))
    assert masked.plane is None
    assert np.mean(surface_distance(world, masked.points) < 0.003) >= 0.99
    world.close()


def test_bad_frames_get_typed_errors_that_say_why(tmp_path):
    world = world_with("box", tmp_path)
    frame = world.capture()
    for depth, words in ((0.0, "no valid measurement"), (np.nan, "no valid measurement")):
        with pytest.raises(InvalidRequest, match=words):
            segment(frame.model_copy(update={"depth": np.full_like(frame.depth, depth)}))
    with pytest.raises(ValidationError, match="mask is 2×2 pixels but the intrinsics say 640×480"):
        RGBDFrame.model_validate({**frame.model_dump(), "mask": np.ones((2, 2), bool)})
    few = np.zeros(frame.depth.shape, bool)
    few[tuple(np.argwhere(segment(frame).mask)[:10].T)] = True
    with pytest.raises(InvalidRequest, match="fewer than the minimum of 50"):
        segment(frame.model_copy(update={"mask": few}))
    column = np.zeros(frame.depth.shape, bool)
    rows, cols = np.nonzero(segment(frame).mask)
    side = int(np.percentile(cols, 25))  # one vertical line on one side face
    lower = rows[(cols == side) & (rows > np.median(rows))]
    column[lower, side] = True
    with pytest.raises(InvalidRequest, match="collinear"):
        segment(frame.model_copy(update={"mask": column}))
    world.load_object(tmp_path / "box.obj", position=(2.0, 2.0))  # off the camera's view
    world.point_camera((0.0, 0.0))
    with pytest.raises(InvalidRequest, match="no object left after table removal"):
        segment(world.capture())
    world.close()


def test_perception_service_segments_refuses_bad_frames_and_goes_on(hub, endpoint, spawn, tmp_path):
    spawn("worker", "perception", "--connect", endpoint, "--data-dir", str(tmp_path))
    assert hub.reachable(keys.PERCEPTION_SEGMENT, 30.0)
    world = world_with("mug", tmp_path)
    frame = world.capture()
    empty = frame.model_copy(update={"depth": np.zeros_like(frame.depth)})
    with pytest.raises(InvalidRequest, match="no valid measurement") as error:
        hub.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=empty), 30.0)
    assert error.value.fields == ["depth"]
    result = hub.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame), 30.0)
    assert len(result.cloud.points) == 3000
    assert np.mean(surface_distance(world, result.cloud.points) < 0.003) >= 0.99
    assert set(result.timing.model_dump()) == {"total_s", "segment_s"}
    truth = move(world, (0.03, 0.04), 30.0)
    request = TrackRequest(canonical=result.cloud, frame=world.capture())
    tracked = hub.call(keys.PERCEPTION_TRACK, request, 30.0)
    assert tracked.ok, tracked.reason
    centre = world.ground_truth_mesh().centroid
    position_error, angle_error = pose_error(tracked.pose.matrix(), truth, centre)
    assert position_error < 0.005 and angle_error < 3.0
    world.close()


def test_transform_to_canonical_inverts_the_tracked_pose(hub, endpoint, spawn, tmp_path):
    spawn("worker", "perception", "--connect", endpoint, "--data-dir", str(tmp_path))
    wait_until(lambda: hub.reachable(keys.PERCEPTION_TRANSFORM, 1.0), 30, "perception")
    pose = Pose(position=(0.1, 0.0, 0.0), orientation=(0.0, 0.0, 0.7071068, 0.7071068))
    now = PointCloud(points=[[0.1, 1.0, 0.0]], normals=[[0.0, 1.0, 0.0]])
    reply = hub.call(keys.PERCEPTION_TRANSFORM, TransformRequest(clouds=[now], pose=pose))
    [canonical] = reply.clouds
    assert canonical.frame == "canonical"
    np.testing.assert_allclose(canonical.points, [[1.0, 0.0, 0.0]], atol=1e-6)
    np.testing.assert_allclose(canonical.normals, [[1.0, 0.0, 0.0]], atol=1e-6)
