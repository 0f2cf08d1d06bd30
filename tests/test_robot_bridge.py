"""The robot bridge: the simulated robot grasps like the paper's hands, and its service."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import trimesh
from PIL import Image
from pydantic import ValidationError
from scipy.spatial.transform import Rotation

from shapegrasp.platform import keys
from shapegrasp.platform.errors import Conflict, Infeasible, InvalidRequest
from shapegrasp.schemas import (
    CaptureRequest,
    Empty,
    GraspCheck,
    GraspRequest,
    GroundTruthRequest,
    LiftRequest,
    PlacedObject,
    PlaceRequest,
    Pose,
    SceneRequest,
)
from shapegrasp.services.completion.household import HOUSEHOLD
from shapegrasp.services.perception.deproject import deproject
from shapegrasp.services.perception.segment import segment, segment_all
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.collision import cache_dir, convex_parts
from shapegrasp.sim.gripper_spec import GRIPPERS, resolve_gripper

DATA = Path(pybullet_data.getDataPath())
DOWN = tuple(Rotation.from_euler("x", 180, degrees=True).as_quat())
"""Palm +z pointing down: a top grasp."""


def box(tmp_path: Path, extents: tuple[float, float, float]) -> str:
    path = tmp_path / f"box-{'x'.join(str(e) for e in extents)}.obj"
    trimesh.creation.box(extents).export(path)
    return str(path)


def top_grasp(height: float, depth: float = 0.12, yaw: float = 0.0) -> GraspRequest:
    """A top-down grasp with the palm `depth` above an object `height` tall at the origin."""
    turn = Rotation.from_euler("z", yaw) * Rotation.from_quat(DOWN)
    return GraspRequest(
        pose=Pose(position=(0, 0, height + depth), orientation=tuple(turn.as_quat()))
    )


@pytest.fixture
def robot():
    robot = SimulatedRobot()
    yield robot
    robot.close()


def test_depth_of_the_table_camera_matches_the_distance_to_the_object(robot):
    mug = str(DATA / "objects" / "mug.obj")
    robot.scene(SceneRequest(object=mug, yaw=0.4))
    frame = robot.capture(CaptureRequest())
    eye = np.array(frame.camera_pose.position)
    axis = frame.camera_pose.matrix()[:3, 2]
    [hit], _, _ = robot.world.ground_truth_mesh().ray.intersects_location(
        [eye], [axis], multiple_hits=False
    )
    centre = frame.depth[frame.intrinsics.height // 2, frame.intrinsics.width // 2]
    assert centre == pytest.approx(np.linalg.norm(hit - eye), abs=0.002)
    assert 0.5 < centre < 0.6  # the camera stands 0.60 m from the mug's axis


def test_the_table_camera_turns_where_it_stands_to_see_an_object_it_cut_off(robot, tmp_path):
    long_box = box(tmp_path, (0.06, 0.16, 0.05))
    robot.scene(SceneRequest(object=long_box, position=(0.0, 0.26), camera_aim=(0.0, -0.10)))
    cut = robot.capture(CaptureRequest())
    found = segment(cut)
    assert found.reaches_border  # the camera looks 36 cm beside it: cut off
    centre = tuple(found.points.mean(axis=0))
    turned = robot.capture(CaptureRequest(look_at=centre))
    assert turned.camera_pose.position == pytest.approx(cut.camera_pose.position)
    assert robot.capture(CaptureRequest()).camera_pose == turned.camera_pose  # stays aimed
    whole = segment(turned)
    assert not whole.reaches_border
    span = np.ptp(whole.points[:, 1])
    assert span > np.ptp(found.points[:, 1]) + 0.02 and span == pytest.approx(0.16, abs=0.01)
    with pytest.raises(ValidationError, match="turns the table camera"):
        CaptureRequest(camera="wrist", palm=Pose(), look_at=centre)
    robot.scene(SceneRequest(object=long_box, position=(0.0, 0.26)))  # a scene aims anew
    assert not segment(robot.capture(CaptureRequest())).reaches_border


@pytest.mark.parametrize("gripper", ["robotiq_2f85", "barrett"])
def test_a_good_top_grasp_on_a_box_holds_after_lift_and_senses_it(robot, tmp_path, gripper):
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.06, 0.10)), gripper=gripper))
    grasp = top_grasp(0.10, depth=0.12 if gripper == "robotiq_2f85" else 0.10)
    assert robot.check_grasp(grasp) == GraspCheck(feasible=True)
    outcome = robot.execute_grasp(grasp)
    assert outcome.contact
    truth = robot.world.ground_truth_mesh()  # sensing is recorded at the closed grasp

    tactile = robot.tactile(Empty())
    pads = {patch.sensor.split("/")[0] for patch in tactile.patches}
    if gripper == "robotiq_2f85":
        assert pads == {"left_contactile", "right_contactile"}
        assert all(len(p.patch.points) == 25 for p in tactile.patches)
    else:
        assert len(pads) >= 2  # at least two of the three fingers feel it
    points = np.concatenate([p.patch.points for p in tactile.patches])
    assert np.median(np.abs(trimesh.proximity.signed_distance(truth, points))) < 0.001  # on it

    free = robot.free_space(Empty()).cloud.points
    assert len(free) == 2000
    inside = trimesh.proximity.signed_distance(truth, free) > 0.003
    assert inside.mean() < 0.02  # the hand's body is outside the object

    assert robot.lift(LiftRequest(height=0.10)).held
    assert robot.world.ground_truth_pose().position[2] > 0.08
    robot.release(Empty())
    assert robot.world.ground_truth_mesh().bounds[0, 2] < 0.005  # dropped back on the table


def test_a_lifted_box_is_placed_back_upright_where_it_stood_and_let_go(robot, tmp_path):
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.06, 0.10)), gripper="robotiq_2f85"))
    before = robot.world.ground_truth_pose().matrix()
    robot.execute_grasp(top_grasp(0.10))
    assert robot.lift(LiftRequest(height=0.10)).held
    lifted = robot.world.ground_truth_pose().matrix()
    assert robot.place(PlaceRequest(height=0.10)).held
    after = robot.world.ground_truth_pose().matrix()
    assert np.linalg.norm(after[:2, 3] - lifted[:2, 3]) < 0.005  # straight down
    assert abs(after[2, 3] - before[2, 3]) < 0.002  # on the table again
    assert after[:3, 2] @ before[:3, 2] > np.cos(np.radians(5))  # still upright
    assert not robot.gripper.sensing.touches(robot.world.object)  # the hand let go
    with pytest.raises(Conflict):
        robot.place(PlaceRequest(height=0.10))  # nothing is held now


def test_the_wrist_camera_above_the_table_sees_the_box_at_its_centre(robot, tmp_path):
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.06, 0.10)), arm="kuka_iiwa"))
    above = Pose(position=(0.0, 0.0, 0.6), orientation=DOWN)
    frame = robot.capture(CaptureRequest(camera="wrist", palm=above))
    [seen] = segment_all(frame)
    assert np.linalg.norm(seen.points.mean(axis=0)[:2]) < 0.02  # the box, at the centre
    assert robot.world.client.getBasePositionAndOrientation(robot.arm.body)[0][2] > -1.0


@pytest.mark.parametrize("drops", [0, 1])
def test_a_carry_to_the_bin_says_whether_the_box_was_still_held(robot, tmp_path, drops):
    path = box(tmp_path, (0.05, 0.06, 0.10))
    robot.scene(SceneRequest(object=path, dropping_carries=drops))
    robot.execute_grasp(top_grasp(0.10))
    assert robot.lift(LiftRequest(height=0.10)).held
    assert robot.place(PlaceRequest(height=0.10, at=(0.15, -0.55))).held is (drops == 0)
    if drops:  # lost as the carry began: back on the table
        assert robot.world.ground_truth_mesh().bounds[0, 2] < 0.005
    else:  # let go of beside the table: in the bin
        assert robot.world.ground_truth_pose().position[2] < -0.5


def test_a_side_grasp_across_a_can_holds_it_and_both_pads_feel_its_curve(robot, tmp_path):
    path = tmp_path / "can.obj"
    can = trimesh.creation.cylinder(radius=0.029, height=0.12, sections=64)
    can.apply_translation([0, 0, 0.06])
    can.export(path)
    robot.scene(SceneRequest(object=str(path)))
    # z along +x, y (the closing axis) horizontal, d = 0.11 m: the sensor holders take the
    # contact force while the pillars lie within 4 mm of the curved surface
    across = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)
    pose = Pose(
        position=(-0.139, 0, 0.06), orientation=tuple(Rotation.from_matrix(across).as_quat())
    )
    outcome = robot.execute_grasp(GraspRequest(pose=pose))
    assert outcome.contact
    sensors = {patch.sensor.split("/")[0] for patch in robot.tactile(Empty()).patches}
    assert sensors == {"left_contactile", "right_contactile"}
    assert robot.lift(LiftRequest()).held


def test_pillars_that_touch_only_the_collision_hull_do_not_report_contact(robot):
    """A grasp of the bench's: the 2F-85 on the potato-chip can (household test split). Where
    the can curves away under a pad, PyBullet's convex hull of it still touches the pillars at
    the pad's edge, 5–6 mm off the can the camera sees; a real pillar there feels nothing."""
    robot.scene(
        SceneRequest(
            object=str(HOUSEHOLD / "potato_chip_2.ply"), yaw=2.7987, arm="kuka_iiwa", seed=1
        )
    )
    pose = Pose(
        position=(-0.04996, -0.13946, 0.1115), orientation=(-0.39895, 0.58381, 0.39895, 0.58381)
    )
    assert robot.execute_grasp(GraspRequest(pose=pose, pre_grasp_distance=0.1)).contact
    patches = robot.tactile(Empty()).patches
    assert {patch.sensor.split("/")[0] for patch in patches} == {
        "left_contactile",
        "right_contactile",
    }
    contacts = np.array([patch.patch.points.mean(axis=0) for patch in patches])
    on_can = trimesh.proximity.signed_distance(robot.world.ground_truth_mesh(), contacts)
    assert np.abs(on_can).max() < 0.001


def test_closing_on_a_box_wider_than_the_hand_opens_is_not_held(robot, tmp_path):
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.12, 0.08))))
    grasp = top_grasp(0.08)  # fingers close along y, across 12 cm; the 2F-85 opens 8.5 cm
    assert robot.check_grasp(grasp).feasible
    robot.execute_grasp(grasp)
    assert not robot.lift(LiftRequest()).held
    assert robot.world.ground_truth_mesh().bounds[0, 2] < 0.005


def test_a_grasp_is_checked_for_the_object_between_its_fingers_not_the_one_nearest_its_palm(
    robot, tmp_path
):
    """A low box between the open pads of a top grasp (the 2F-85's pads lie 15 cm ahead of
    its palm), a tall box beside the palm: the grasp is for the low box, which the pads may
    touch, and the tall box is a neighbour the hand must clear."""
    low, tall = tmp_path / "low_box.obj", tmp_path / "tall_box.obj"
    trimesh.creation.box((0.04, 0.084, 0.02)).export(low)  # pads 8.3 cm apart: touched
    trimesh.creation.box((0.04, 0.04, 0.25)).export(tall)
    grasp = top_grasp(0.02, depth=0.15)
    for beside, clear in [(0.07, True), (0.05, False)]:
        others = [PlacedObject(object=str(tall), position=(beside, 0.0), yaw=0.0)]
        robot.scene(SceneRequest(object=str(low), others=others))
        check = robot.check_grasp(grasp)
        assert check.feasible is clear, check.reason
        if not clear:
            assert "would hit the object tall_box" in check.reason


def test_with_the_arm_a_flat_object_beside_a_tall_can_is_held_from_above(robot):
    """A grasp of the scene bench's: the arm passes 1.3 cm from the can as the fingers close
    on the correction-fluid pen lying beside it. Were the arm's links in contact with the can
    in the physics, they would share its solver island with the fingers and stall them."""
    robot.scene(
        SceneRequest(
            object=str(HOUSEHOLD / "correction_fluid.ply"),
            position=(-0.161, 0.126),
            yaw=0.833,
            arm="kuka_iiwa",
            others=[
                PlacedObject(
                    object=str(HOUSEHOLD / "potato_chip_2.ply"), position=(-0.045, 0.176), yaw=0.24
                )
            ],
        )
    )
    pose = Pose(position=(-0.1843, 0.1318, 0.169), orientation=(-0.002, 0.9971, -0.0285, 0.0705))
    outcome = robot.execute_grasp(GraspRequest(pose=pose))
    assert outcome.contact
    assert outcome.finger_positions[0] > 0.4  # closed on the pen, not stalled on the table
    assert robot.lift(LiftRequest(height=0.10)).held


def test_grasps_under_the_table_outside_the_workspace_or_blocked_are_refused(robot, tmp_path):
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.06, 0.10))))
    from_below = GraspRequest(pose=Pose(position=(0, 0, 0.05)))  # palm +z up, under the object
    far = top_grasp(0.10).model_copy(update={"pose": Pose(position=(2.0, 0, 0.3))})
    # palm +z up above the box: backing off 0.15 m for pre-grasp puts the hand into the box
    through = GraspRequest(pose=Pose(position=(0, 0, 0.22)), pre_grasp_distance=0.15)
    before = robot.world.ground_truth_pose()
    for grasp, words in (
        (from_below, "table"),
        (far, "outside the workspace"),
        (through, "pre-grasp would hit the object"),
    ):
        check = robot.check_grasp(grasp)
        assert not check.feasible and words in check.reason
        with pytest.raises(Infeasible, match=words):
            robot.execute_grasp(grasp)
    assert robot.world.ground_truth_pose() == before  # refusing moved nothing
    assert robot.execute_grasp(top_grasp(0.10)).contact  # and the robot still works


def test_a_cone_stood_on_its_tip_has_toppled_and_lies_still_when_the_scene_is_ready(
    robot, tmp_path
):
    cone = tmp_path / "cone_on_its_tip.obj"
    trimesh.creation.cone(0.03, 0.12).apply_transform(
        trimesh.transformations.rotation_matrix(np.pi, (1, 0, 0))
    ).export(cone)
    robot.scene(SceneRequest(object=str(cone)))
    ready = robot.ground_truth(GroundTruthRequest()).poses[0]
    assert abs(Rotation.from_quat(ready.orientation).as_matrix()[2, 2]) < 0.5  # on its side
    robot.world.settle(1.0)
    later = robot.ground_truth(GroundTruthRequest()).poses[0]
    assert np.linalg.norm(np.subtract(later.position, ready.position)) < 1e-3


def test_the_simulated_world_is_deterministic_under_a_seed(tmp_path):
    results = []
    for _ in range(2):
        robot = SimulatedRobot()
        robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.12, 0.08)), seed=3))
        robot.execute_grasp(top_grasp(0.08, yaw=0.3))
        robot.lift(LiftRequest())
        results.append(robot.world.ground_truth_pose())
        robot.close()
    assert results[0] == results[1]


def test_bad_scenes_and_poses_get_typed_errors(robot, tmp_path):
    with pytest.raises(ValidationError, match="unknown gripper"):
        SceneRequest(object="x.obj", gripper="gripper9000")
    with pytest.raises(ValidationError, match="quaternion norm"):
        Pose(orientation=(0, 0, 0, 2))
    with pytest.raises(ValidationError):
        Pose(position=(float("nan"), 0, 0))
    with pytest.raises(InvalidRequest, match="unknown gripper"):
        robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.05, 0.05)), gripper="none.json"))
    fins = tmp_path / "fins.obj"  # three triangles on one edge
    fins.write_text("v 0 0 0\nv 0 0 .1\nv .1 0 0\nv 0 .1 0\nv -.1 0 0\nf 1 2 3\nf 1 2 4\nf 1 2 5\n")
    with pytest.raises(InvalidRequest, match="non-manifold"):
        robot.scene(SceneRequest(object=str(fins)))
    with pytest.raises(Conflict, match="no scene yet"):
        robot.execute_grasp(top_grasp(0.05))
    robot.scene(SceneRequest(object=box(tmp_path, (0.05, 0.05, 0.05))))
    with pytest.raises(Conflict, match="no grasp in progress"):
        robot.lift(LiftRequest())
    fist = top_grasp(0.05).model_copy(update={"preshape": "fist"})
    with pytest.raises(InvalidRequest, match=r"no pre-shape 'fist': it has \['open'\]"):
        robot.check_grasp(fist)
    assert robot.capture(CaptureRequest()).depth.shape == (480, 640)
    assert robot.check_grasp(top_grasp(0.05)).feasible  # the next good request works


def test_a_gripper_spec_whose_preshape_does_not_fit_its_fingers_is_refused(tmp_path):
    spec = json.loads((GRIPPERS / "barrett" / "gripper.json").read_text())
    spec["urdf"] = str(GRIPPERS / "barrett" / spec["urdf"])
    for preshapes, words in (
        ([{"name": "claw", "open": [1.2, 1.2], "approach_distances": [0.16]}], "2 finger"),
        ([{"name": "open", "open": [1.2] * 3, "approach_distances": [0.16]}], "not 'open'"),
    ):
        path = tmp_path / "hand.json"
        path.write_text(json.dumps(spec | {"preshapes": preshapes}))
        with pytest.raises(InvalidRequest, match=words):
            resolve_gripper(str(path))


def test_the_service_runs_a_grasp_over_zenoh(hub, endpoint, spawn, tmp_path):
    spawn("worker", "robot_bridge", "--connect", endpoint, "--data-dir", str(tmp_path))

    def call(op, request, timeout=10.0):
        return hub.call(op, request, timeout, robot_id="sim")

    assert hub.reachable(keys.ROBOT_SCENE, 30.0, robot_id="sim")
    with pytest.raises(Conflict, match="no scene yet"):
        call(keys.ROBOT_CAPTURE, CaptureRequest(), 10.0)
    (tmp_path / "broken.obj").write_text("this is not a mesh\n")
    for name, words in (
        ("none.obj", "does not exist"),
        ("broken.obj", "holds no triangles"),
        ("notes.txt", "object must be one of .obj, .stl, .ply, .urdf"),
    ):
        with pytest.raises(InvalidRequest, match=words):  # sent unchecked, refused by the bridge
            call(keys.ROBOT_SCENE, SceneRequest.model_construct(object=str(tmp_path / name)), 10)
    scene = SceneRequest(object=box(tmp_path, (0.05, 0.06, 0.10)))
    assert call(keys.ROBOT_SCENE, scene, 30).extents == pytest.approx((0.05, 0.06, 0.1))
    frame = call(keys.ROBOT_CAPTURE, CaptureRequest(), 10.0)
    on_box = deproject(frame.depth, frame.intrinsics, frame.camera_pose)[..., 2] > 0.005
    assert 0.55 < float(np.median(frame.depth[on_box])) < 0.61

    grasp = top_grasp(0.10)
    assert call(keys.ROBOT_CHECK_GRASP, grasp, 10).feasible
    assert call(keys.ROBOT_EXECUTE_GRASP, grasp, 30).contact
    assert call(keys.ROBOT_LIFT, LiftRequest(), 30).held
    assert len(call(keys.ROBOT_TACTILE, Empty(), 10).patches) == 18
    assert len(call(keys.ROBOT_FREE_SPACE, Empty(), 10).cloud.points) == 2000
    call(keys.ROBOT_RELEASE, Empty(), 30)
    truth = call(keys.ROBOT_GROUND_TRUTH, GroundTruthRequest(), 10)
    assert truth.mesh.vertices[:, 2].min() == pytest.approx(0.0, abs=0.005)
    wrist = CaptureRequest(camera="wrist", palm=grasp.pose)
    assert call(keys.ROBOT_CAPTURE, wrist, 10).depth.shape == (480, 640)


def test_objects_collide_as_their_shape_not_their_hull_and_decompose_once(robot, tmp_path):
    mug = DATA / "objects" / "mug.obj"
    robot.scene(SceneRequest(object=str(mug)))
    parts = list((cache_dir() / "vhacd").glob("*.obj"))
    assert len(parts) >= 1
    stamp = {p: p.stat().st_mtime_ns for p in parts}
    centre = robot.world.ground_truth_mesh().bounds.mean(axis=0)
    hit = robot.world.client.rayTest([*centre[:2], 0.3], [*centre[:2], -0.1])[0]
    assert hit[0] == robot.world.object and hit[3][2] < 0.03  # into the cup, onto its bottom
    robot.scene(SceneRequest(object=str(mug), yaw=1.0))
    assert {p: p.stat().st_mtime_ns for p in parts} == stamp  # the cached parts were reused


def test_a_turned_copy_of_a_mesh_collides_as_the_same_parts_turned():
    # the planner's copy of an object is the mesh as it lies turned on the table; V-HACD
    # along the world's axes gave it other parts, millimetres off, than the robot's object
    mug = trimesh.load(DATA / "objects" / "mug.obj", force="mesh")
    turn = np.eye(4)
    turn[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    turn[:3, 3] = [0.05, -0.1, 0.02]
    parts = trimesh.load(convex_parts(mug), force="mesh")
    turned_parts = trimesh.load(convex_parts(mug.copy().apply_transform(turn)), force="mesh")
    assert len(parts.vertices) == len(turned_parts.vertices) > 100
    far, _ = trimesh.proximity.ProximityQuery(turned_parts).vertex(
        trimesh.transform_points(parts.vertices, turn)
    )
    assert far.max() < 1e-5  # m: the same parts, but for the file's 0.1 µm digits


def test_render_writes_a_picture_of_the_hand_at_the_grasp(tmp_path):
    out = tmp_path / "grasp.png"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "render",
            "--object",
            box(tmp_path, (0.05, 0.06, 0.1)),
            "--gripper",
            "barrett",
            "--lift",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "(held)" in done.stdout
    picture = np.asarray(Image.open(out))
    assert picture.shape == (600, 800, 3) and picture.std() > 20
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "render",
            "--object",
            str(tmp_path / "no.obj"),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "does not exist" in bad.stderr
