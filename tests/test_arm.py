"""The KUKA iiwa under the hand: what it refuses, and that it carries grasps it accepts."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import ArmName, GraspRequest, LiftRequest, Pose, SceneRequest
from shapegrasp.schemas.geometry import backed_off
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.services.robot_bridge.picture import top_grasp

DOWN = tuple(Rotation.from_euler("x", 180, degrees=True).as_quat())


def box_scene(tmp_path, gripper: str = "robotiq_2f85") -> SceneRequest:
    path = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.06, 0.10)).export(path)
    return SceneRequest(object=str(path), gripper=gripper, arm=ArmName.kuka_iiwa)


def test_a_grasp_beyond_the_arms_reach_is_refused_with_its_reason(tmp_path):
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        far_corner = GraspRequest(pose=Pose(position=(-0.33, 0.33, 0.25), orientation=DOWN))
        check = robot.check_grasp(far_corner)
        assert not check.feasible
        assert check.reason.startswith("the arm cannot reach the pre-grasp pose"), check.reason
        robot.scene(box_scene(tmp_path).model_copy(update={"arm": ArmName.none}))
        assert robot.check_grasp(far_corner).feasible  # the free hand would go there
    finally:
        robot.close()


def test_the_span_check_passes_every_pose_the_arm_takes_and_refuses_one_past_it(tmp_path):
    """The wrist-to-shoulder span check skips IK only where IK could not succeed: every flange
    pose of a joint configuration within the limits passes it, and the same pose moved 5 cm
    past the span along the shoulder-to-wrist line does not."""
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        arm = robot.arm
        rng = np.random.default_rng(3)
        for _ in range(200):
            arm.place(rng.uniform(arm.lower, arm.upper))
            flange = arm.flange_pose()
            assert arm.beyond_reach(flange) <= 1e-6
        arm.place(np.zeros(7))  # straight up: the wrist as far from the shoulder as it goes
        flange = arm.flange_pose()
        at_span = arm.beyond_reach(flange)
        assert -0.005 < at_span <= 0.0  # within what IK's tolerance still counts as reached
        flange[2, 3] += 0.05
        assert arm.beyond_reach(flange) == pytest.approx(at_span + 0.05, abs=1e-4)
    finally:
        robot.close()


def world_state(robot: SimulatedRobot) -> np.ndarray:
    """Every body's base pose and velocity and every joint's position and velocity."""
    client, state = robot.world.client, []
    for body in range(client.getNumBodies()):
        state += [*np.concatenate(client.getBasePositionAndOrientation(body))]
        state += [*np.concatenate(client.getBaseVelocity(body))]
        for joint in client.getJointStates(body, range(client.getNumJoints(body))) or []:
            state += joint[:2]
    return np.array(state)


def test_checking_grasps_leaves_the_world_as_it_was_hand_and_arm_included(tmp_path):
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        robot.world.settle(0.2)
        before = world_state(robot)
        height = float(robot.world.object_mesh.extents[2])
        into_the_box = top_grasp(height, depth=0.0)  # the hand, open, in the box
        beyond = GraspRequest(pose=Pose(position=(-0.33, 0.33, 0.25), orientation=DOWN))
        checks = [robot.check_grasp(g) for g in (top_grasp(height), into_the_box, beyond)]
        assert [c.feasible for c in checks] == [True, False, False], checks
        assert np.allclose(world_state(robot), before, rtol=0.0, atol=1e-9)
    finally:
        robot.close()


def test_a_top_grasp_on_a_box_is_reached_by_the_arm_and_holds(tmp_path):
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        grasp = top_grasp(float(robot.world.object_mesh.extents[2]))
        assert robot.check_grasp(grasp).feasible
        robot.execute_grasp(grasp)
        assert robot.lift(LiftRequest()).held
        root = robot.gripper.palm_pose() @ robot.gripper.root_in_palm
        carried = np.linalg.norm(robot.arm.flange_pose()[:3, 3] - root[:3, 3])
        assert carried < 0.01  # the flange is at the hand: the arm carried it up
    finally:
        robot.close()


def side_grasp(height: float, from_plus_y: bool = False) -> GraspRequest:
    """From −y towards +y across the box (or the other way), fingers closing along x."""
    turn = Rotation.from_euler("x", -90, degrees=True) * Rotation.from_euler("z", 90, degrees=True)
    if from_plus_y:
        turn = Rotation.from_euler("z", 180, degrees=True) * turn
    y = 0.11 if from_plus_y else -0.11
    return GraspRequest(pose=Pose(position=(0.0, y, height), orientation=tuple(turn.as_quat())))


def test_the_arm_never_passes_through_the_table(tmp_path):
    """A side grasp whose wrist would be on the table is refused, naming it; the arm carries
    the grasps it accepts without ever reaching into the table."""
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        low = robot.check_grasp(side_grasp(0.07))
        assert not low.feasible and "would touch table" in low.reason, low.reason
        for grasp in (top_grasp(0.10), side_grasp(0.09)):
            robot.scene(box_scene(tmp_path))
            assert robot.check_grasp(grasp).feasible
            robot.execute_grasp(grasp)
            assert robot.lift(LiftRequest()).held
            assert robot.arm.lowest_clearance >= 0.0, robot.arm.lowest_clearance
    finally:
        robot.close()


def test_a_grasp_whose_first_ik_solution_is_on_the_table_is_reached_another_way_and_so_executed(
    tmp_path,
):
    """From +y at 8 cm, the first IK start puts the arm's wrist on the table; another start
    reaches the grasp clear of it. The check accepts it, and the grasp is carried out in the
    configuration the check found, never through the table."""
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path))
        grasp = side_grasp(0.08, from_plus_y=True)
        pre_grasp = backed_off(grasp.pose.matrix(), grasp.pre_grasp_distance)
        robot.arm.solve(pre_grasp @ robot.gripper.root_in_palm, robot.arm.seeds[0])
        assert robot.arm.touching({"table": robot.world.table})
        check = robot.check_grasp(grasp)
        assert check.feasible, check.reason
        robot.execute_grasp(grasp)
        assert robot.lift(LiftRequest()).held
        assert robot.arm.lowest_clearance >= 0.0, robot.arm.lowest_clearance
    finally:
        robot.close()


def test_a_barrett_pressed_to_the_table_is_carried_down_by_the_arm_and_checked_there(tmp_path):
    """A claw grasp from above with its fingertips 3 mm over the table: the check reaches
    down to where the arm will press the closing hand, the arm carries it there, and a
    pressed pose it cannot take is refused by name."""
    robot = SimulatedRobot()
    try:
        robot.scene(box_scene(tmp_path, "barrett"))
        hand = robot.gripper
        palm = np.eye(4)
        palm[:3, :3] = Rotation.from_quat(DOWN).as_matrix()
        palm[:3, 3] = (0.0, 0.12, 0.3)  # over the table beside the box
        hand.use_preshape("claw")
        with hand.trial():
            hand.teleport(palm)
            palm[2, 3] -= hand.sensing.lowest() - 0.003
        depth = hand.press_depth(palm)
        assert depth > 0.03
        grasp = GraspRequest(pose=Pose.from_matrix(palm), preshape="claw")
        check = robot.check_grasp(grasp)
        assert check.feasible, check.reason
        outcome = robot.execute_grasp(grasp)
        assert abs(palm[2, 3] - outcome.palm.position[2] - depth) < 0.005
        root = hand.palm_pose() @ hand.root_in_palm
        assert np.linalg.norm(robot.arm.flange_pose()[:3, 3] - root[:3, 3]) < 0.01
        assert robot.arm.lowest_clearance >= 0.0, robot.arm.lowest_clearance
        bodies = {"table": robot.world.table}
        under_the_table = backed_off(palm, -0.4) @ hand.root_in_palm
        reason = robot.arm.refusal(
            backed_off(palm, 0.1) @ hand.root_in_palm,
            palm @ hand.root_in_palm,
            bodies,
            under_the_table,
        )
        assert reason is not None and "pressed grasp" in reason, reason
    finally:
        robot.close()
