"""A 7-DoF arm under the hand: pybullet_data's KUKA LBR iiwa, standing on the table across
from the camera, as in a real table cell.

It answers what a real robot's motion planner answers about a grasp (`Arm.refusal`): an IK
solution within the joint limits at the pre-grasp pose and at the grasp pose, neither with
the arm touching the table or the object, and a straight Cartesian path between the two with
an IK solution all along it and no joint jumping; for a hand that presses to the table as it
closes, the pose it is pressed to as well, on the same line. The hand stays its own body
(`SimGripper`, carried by its wrist constraint); the arm carries it by following it: each
time the hand is placed or stepped along a motion, the arm's joints are set to the IK
solution for the hand's root at the flange, from where they were (`Arm.carry`), so the
arm's links are in the world as the hand moves.

    arm = Arm(world.client, world.table)
    reason = arm.refusal(pre_grasp_root, grasp_root, {"table": world.table})
"""

from __future__ import annotations

import contextlib
import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pybullet
import pybullet_data
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation, Slerp

from shapegrasp.sim.body import matrix

URDF = f"{pybullet_data.getDataPath()}/kuka_iiwa/model.urdf"
BASE = (0.55, 0.0, 0.0)
OUT_OF_SIGHT = (0.0, 0.0, -20.0)
"""where the arm's base stands while the wrist camera takes a frame (`Arm.out_of_sight`)"""
"""the arm's base on the table, m: across the table from the camera (which looks along +x)"""
BASE_YAW = np.pi
"""the base faces the object at the table's centre"""
READY = (0.0, -0.6, 0.0, -1.2, 0.0, 1.2, 0.0)
"""the joints, rad, of the pose the arm waits in: leaning back, every link beyond x = 0.42 m,
outside the workspace box and behind the object in the camera's view"""
HOLDING_TORQUE = 300.0
"""N·m with which each joint holds its position (the URDF's effort limit)"""
REACH_POSITION = 0.002
"""the flange reaches a pose when FK of the IK solution is this close to it, m"""
REACH_ANGLE = np.radians(1.0)
PATH_STEPS = 10
"""a straight path is checked at this many poses after its start"""
MAX_JOINT_STEP = 0.3
"""rad: a joint that moves more than this between path poses has jumped (another IK branch)"""
IK_ROUNDS = 12
"""refinements of PyBullet's damped least squares from the last solution"""
IK_SEEDS = (
    (0.0, 0.5, 0.0, -1.6, 0.0, 1.0, 0.0),
    (0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0),
    (0.0, 0.3, 0.0, -2.0, 0.0, -0.6, 0.0),
    (1.2, 0.8, 0.0, -1.4, 0.0, 0.8, 0.0),
    (-1.2, 0.8, 0.0, -1.4, 0.0, 0.8, 0.0),
)
"""where IK starts first, in turn (damped least squares finds the solution near its start)"""
EXTRA_SEEDS = 12
"""more starts, drawn within the joint limits (fixed): a 7-DoF arm reaches most poses in many
ways, and the first way found may put the elbow or the wrist on the table"""
STALLED = 1e-5
"""m: a refinement that brings the flange closer, but by less than this, than the one before
has converged (to a pose it cannot reach from this start); IK from this start stops there"""
SHOULDER, ELBOW, WRIST = 1, 3, 5
"""links whose origins are the iiwa's shoulder, elbow and wrist points: the shoulder stays put,
the wrist lies on the flange's axis, and no pose puts it farther from the shoulder than the
upper arm and the forearm together"""


@dataclass(frozen=True)
class Reach:
    joints: np.ndarray
    position_error: float
    angle_error: float

    @property
    def reached(self) -> bool:
        return self.position_error <= REACH_POSITION and self.angle_error <= REACH_ANGLE


class Arm:
    """The iiwa in one world: IK, collision and path checks, and following the hand."""

    def __init__(self, client: BulletClient, table: int) -> None:
        self.client, self.table = client, table
        orientation = Rotation.from_euler("z", BASE_YAW).as_quat().tolist()
        self.body = client.loadURDF(URDF, BASE, orientation, useFixedBase=True)
        self.joints = list(range(client.getNumJoints(self.body)))
        infos = [client.getJointInfo(self.body, j) for j in self.joints]
        self.lower = np.array([info[8] for info in infos])
        self.upper = np.array([info[9] for info in infos])
        self.flange = self.joints[-1]
        self.link_names = {info[0]: info[12].decode() for info in infos}
        drawn = np.random.default_rng(0).uniform(self.lower, self.upper, (EXTRA_SEEDS, 7))
        self.seeds = [np.array(seed) for seed in IK_SEEDS] + list(drawn)
        self.shoulder, self.wrist_offset, self.span = self._measure_links()
        self.approach: np.ndarray | None = None
        """the joints at pre-grasp of the last path `refusal` accepted: where execution starts"""
        self.lowest_clearance = np.inf
        """the smallest distance of any moving link to the table while carrying, m"""
        self.ready()

    def _measure_links(self) -> tuple[np.ndarray, float, float]:
        """The shoulder point (world), the wrist point's offset along the flange's z axis, and
        the longest the shoulder-to-wrist distance can be (m), read off the URDF by FK."""

        def origin(link: int) -> np.ndarray:
            state = self.client.getLinkState(self.body, link, computeForwardKinematics=True)
            return np.array(state[4])

        shoulder, elbow, wrist = origin(SHOULDER), origin(ELBOW), origin(WRIST)
        flange = self.flange_pose()
        offset = float((wrist - flange[:3, 3]) @ flange[:3, 2])
        span = float(np.linalg.norm(elbow - shoulder) + np.linalg.norm(wrist - elbow))
        return shoulder, offset, span

    def beyond_reach(self, flange: np.ndarray) -> float:
        """How far (m) the wrist point of the flange pose `flange` lies beyond the farthest a
        reached pose's can (the span, and what `Reach.reached` tolerates); no more than 0
        where the pose may be reachable."""
        wrist = flange[:3, 3] + self.wrist_offset * flange[:3, 2]
        tolerance = REACH_POSITION + abs(self.wrist_offset) * REACH_ANGLE
        return float(np.linalg.norm(wrist - self.shoulder) - self.span - tolerance)

    def span_refusal(self, poses: dict[str, np.ndarray]) -> str | None:
        """Why no joints reach one of the named flange poses (4×4, world), by geometry alone:
        its wrist would stand beyond the arm's span from the shoulder; None when each is
        within it."""
        for name, pose in poses.items():
            if (beyond := self.beyond_reach(pose)) > 0.0:
                return (
                    f"the arm cannot reach the {name} pose: its wrist would stand "
                    f"{beyond * 1e3:.0f} mm beyond the arm's {self.span:.2f} m from the shoulder"
                )
        return None

    def mount(self, hand: int) -> None:
        """Carry `hand` (a body): the two never collide, as a hand bolted to the flange."""
        for arm_link in [-1, *self.joints]:
            for hand_link in range(-1, self.client.getNumJoints(hand)):
                self.client.setCollisionFilterPair(self.body, hand, arm_link, hand_link, 0)

    def pass_through(self, body: int) -> None:
        """Let the arm's links and `body` never collide in the simulation. The arm is placed
        joint by joint, not driven by forces, so its contacts push nothing as a real arm
        would; near a body, they only share the solver with the hand's fingers and slow
        them. What the arm would touch is found by its checks (`refusal`) instead."""
        for arm_link in [-1, *self.joints]:
            for link in range(-1, self.client.getNumJoints(body)):
                self.client.setCollisionFilterPair(self.body, body, arm_link, link, 0)

    @contextlib.contextmanager
    def out_of_sight(self) -> Iterator[None]:
        """The arm stands far below the table inside the block, for a frame of the camera on
        its wrist: that camera sees the table from where the arm holds it, not the arm where
        the simulated one waits."""
        position, orientation = self.client.getBasePositionAndOrientation(self.body)
        self.client.resetBasePositionAndOrientation(self.body, OUT_OF_SIGHT, orientation)
        try:
            yield
        finally:
            self.client.resetBasePositionAndOrientation(self.body, position, orientation)

    def ready(self) -> None:
        """Back to the waiting pose."""
        self.place(np.array(READY))

    def place(self, joints: np.ndarray) -> None:
        """Put the joints at `joints` and hold them there against gravity and contacts."""
        for joint, value in zip(self.joints, joints, strict=True):
            self.client.resetJointState(self.body, joint, float(value), 0.0)
        self.client.setJointMotorControlArray(
            self.body,
            self.joints,
            pybullet.POSITION_CONTROL,
            targetPositions=[float(v) for v in joints],
            forces=[HOLDING_TORQUE] * len(self.joints),
        )

    def configuration(self) -> np.ndarray:
        return np.array([s[0] for s in self.client.getJointStates(self.body, self.joints)])

    def flange_pose(self) -> np.ndarray:
        state = self.client.getLinkState(self.body, self.flange, computeForwardKinematics=True)
        return matrix(state[4], state[5])

    # -- kinematics --------------------------------------------------------------------------

    def solve(self, flange: np.ndarray, start: np.ndarray) -> Reach:
        """IK for the flange at `flange` (4×4, world) from the joints `start`, within the
        limits; the arm is left at the solution."""
        position, orientation = flange[:3, 3].tolist(), Rotation.from_matrix(flange[:3, :3])
        quaternion = orientation.as_quat().tolist()
        joints, previous = start, np.inf
        self.place(joints)
        for _ in range(IK_ROUNDS):
            solved = self.client.calculateInverseKinematics(
                self.body,
                self.flange,
                position,
                quaternion,
                lowerLimits=self.lower.tolist(),
                upperLimits=self.upper.tolist(),
                jointRanges=(self.upper - self.lower).tolist(),
                restPoses=joints.tolist(),
                maxNumIterations=100,
                residualThreshold=1e-6,
            )
            joints = np.clip(solved, self.lower, self.upper)
            self.place(joints)
            reach = self._error(joints, flange)
            stalled = 0.0 <= previous - reach.position_error < STALLED
            if reach.reached or (stalled and reach.position_error > REACH_POSITION):
                break
            previous = reach.position_error
        return reach

    def reach(self, flange: np.ndarray, avoid: dict[str, int] | None = None) -> Reach:
        """An IK solution for `flange` over the seeds: the first that reaches and touches none
        of the bodies in `avoid`, else the first that reaches, else the closest. The arm is
        left at it. A pose beyond the arm's span is not tried: the arm stays where it is."""
        if self.beyond_reach(flange) > 0.0:
            return Reach(self.configuration(), np.inf, np.inf)
        best: Reach | None = None
        touching: Reach | None = None
        for seed in self.seeds:
            found = self.solve(flange, seed)
            if found.reached and not (avoid and self.touching(avoid)):
                return found
            if found.reached:
                touching = touching or found
            elif best is None or found.position_error < best.position_error:
                best = found
        found = touching or best
        self.place(found.joints)
        return found

    def _error(self, joints: np.ndarray, flange: np.ndarray) -> Reach:
        at = self.flange_pose()
        cosine = (np.trace(at[:3, :3] @ flange[:3, :3].T) - 1.0) / 2.0
        turn = np.arccos(np.clip(cosine, -1.0, 1.0))
        return Reach(joints, float(np.linalg.norm(at[:3, 3] - flange[:3, 3])), float(turn))

    # -- checks ------------------------------------------------------------------------------

    def touching(self, bodies: dict[str, int]) -> list[str]:
        """What the arm, as it stands, touches: 'NAME (LINK)' for each body; the base's
        own footing on the table does not count."""
        found = []
        for name, body in bodies.items():
            for contact in self.client.getClosestPoints(self.body, body, 0.0):
                link = contact[3]
                if link < 0 and body == self.table:
                    continue
                found.append(f"{name} ({self.link_names.get(link, 'base')})")
        return sorted(set(found))

    def refusal(
        self,
        pre_grasp: np.ndarray,
        grasp: np.ndarray,
        bodies: dict[str, int],
        pressed: np.ndarray | None = None,
    ) -> str | None:
        """Why the arm cannot carry the hand's root from `pre_grasp` to `grasp` (4×4 flange
        poses, world) in a straight line, and on along it to `pressed` (where a hand that
        presses to the table while it closes ends, `SimGripper.press_depth`), or None. The
        arm ends where it was."""
        was, self.approach = self.configuration(), None
        try:
            return self._refusal(pre_grasp, grasp, bodies, pressed)
        finally:
            self.place(was)

    def _refusal(
        self,
        pre_grasp: np.ndarray,
        grasp: np.ndarray,
        bodies: dict[str, int],
        pressed: np.ndarray | None,
    ) -> str | None:
        poses = [("pre-grasp", pre_grasp), ("grasp", grasp)]
        if pressed is not None:
            poses.append(("pressed grasp", pressed))
        start = None
        for name, pose in poses:
            if refused := self.span_refusal({name: pose}):
                return refused
            found = self.reach(pose, bodies)
            if not found.reached:
                return (
                    f"the arm cannot reach the {name} pose: IK ends "
                    f"{found.position_error * 1e3:.0f} mm and "
                    f"{np.degrees(found.angle_error):.0f}° from it within the joint limits"
                )
            if touched := self.touching(bodies):
                return f"the arm at the {name} pose would touch {', '.join(touched)}"
            start = found.joints if start is None else start
        joints = start
        for (from_name, begin), (to_name, end) in itertools.pairwise(poses):
            for step in range(1, PATH_STEPS + 1):
                share = step / PATH_STEPS
                found = self.solve(_between(begin, end, share), joints)
                path = f"no straight path from {from_name} to {to_name}"
                if not found.reached:
                    return f"{path}: IK fails at {share:.0%} of it"
                if (jump := float(np.abs(found.joints - joints).max())) > MAX_JOINT_STEP:
                    return f"{path}: a joint jumps {jump:.2f} rad at {share:.0%} of it"
                if touched := self.touching(bodies):
                    return f"the arm on the path to the {to_name} would touch {', '.join(touched)}"
                joints = found.joints
        self.approach = start
        return None

    # -- carrying the hand -------------------------------------------------------------------

    def carry(self, flange: np.ndarray) -> bool:
        """Set the joints for the flange at `flange`: from where they are (a step along a
        motion), else from the seeds (the hand placed anew); False, and the arm back in its
        waiting pose, where it cannot reach (the hand parked far away)."""
        found = self.solve(flange, self.configuration())
        if not found.reached:
            found = self.reach(flange, {"table": self.table})
        if not found.reached:
            self.ready()
            return False
        near = self.client.getClosestPoints(self.body, self.table, 0.05)
        moving = [c[8] for c in near if c[3] >= 0]
        self.lowest_clearance = min(self.lowest_clearance, *moving, np.inf)
        return True


def _between(start: np.ndarray, end: np.ndarray, share: float) -> np.ndarray:
    """The pose `share` of the way along the straight line from `start` to `end` (the
    orientation turned as far, by slerp)."""
    turn = Slerp([0.0, 1.0], Rotation.from_matrix([start[:3, :3], end[:3, :3]]))
    out = np.eye(4)
    out[:3, :3] = turn(share).as_matrix()
    out[:3, 3] = start[:3, 3] + share * (end[:3, 3] - start[:3, 3])
    return out
