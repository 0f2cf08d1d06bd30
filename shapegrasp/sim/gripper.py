"""A free-floating gripper in a PyBullet world: place, move, close (its sensing is
`hand_sensing.HandSensing`, at `SimGripper.sensing`).

The hand is a URDF held by a fixed constraint whose target is moved with a force limit, as an
arm's wrist would move it; fingers are position-controlled with force limits and the URDF's
`<mimic>` joints follow their leaders at every step. Poses given and returned are palm poses
(`GripperSpec.palm_offset`, `approach_axis` → palm +z) as 4×4 world transforms.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from xml.etree import ElementTree

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation, Slerp

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas.geometry import backed_off
from shapegrasp.sim.body import BASE, inertial_offset, link_frames, matrix
from shapegrasp.sim.gripper_spec import ResolvedGripper
from shapegrasp.sim.hand_sensing import HandSensing

PARK = np.array([0.0, 0.0, 5.0])
"""Where an idle gripper waits, far above the table (one metre apart per body)."""
WRIST_FORCE = 200.0
"""Force limit of the constraint that carries the hand, N."""
STALL_TRAVEL = 0.003
"""Fingers that moved less than this (rad or m) over the last STALL_STEPS steps have stopped
closing (their speed alone jitters against a contact)."""
STALL_STEPS = 12
PAD_TORSION = 0.005
"""Spinning friction of every link of the hand, m: a pad touches over a patch, which resists
turning about its normal (about 2/3 μ a for a patch of radius a = 7.5 mm), where PyBullet's
point contacts resist none, and a held object would swing slowly round its grasp axis."""
LINKAGE_FORCE = 100.0
"""Force limit with which mimic joints follow their leaders: a stiff linkage, N or N·m."""
REST_BEFORE_CLOSING = 0.1
"""s the hand holds still at the grasp pose before its fingers move, as a robot's arm stops
before its hand closes: without it, how far out the hand started its approach would change
whether a grasp holds, and the planner's trial (which starts near the object) and the robot's
execution (from pre-grasp) of the same grasp could disagree."""
PRESS_BAND = 0.01
"""Closing fingers that come this close to the table (z = 0) are held at that height, m
(`GripperSpec.press_to_table_while_closing`)."""
PRESS_HEIGHT = 0.001
"""A pressing hand holds its lowest point no lower than this over the table, m."""
PRESS_FROM_ABOVE = 0.5
"""Only a hand approaching at least this steeply downward (cosine with −z) presses down."""
PRESS_EVERY = 4
"""A pressing hand's height is corrected every this many simulation steps (60 Hz at the
world's 240 Hz)."""
PRESS_MARGIN = 0.002
"""`SimGripper.press_depth` counts a hand as pressing once its fingers come this much nearer
than `PRESS_BAND` too, m: its closures sample the motion less finely than `close` steps it,
so a dip that `close` finds just inside the band is not missed."""
MAX_PRESS = 0.06
"""The arm lowers a pressing hand at most this far along its approach, m."""


@dataclass(frozen=True)
class Mimic:
    joint: int
    leader: int
    multiplier: float
    offset: float


def _mimics(urdf: str, joints: dict[str, int]) -> list[Mimic]:
    found = []
    for joint in ElementTree.parse(urdf).getroot().iter("joint"):
        if (tag := joint.find("mimic")) is not None:
            found.append(
                Mimic(
                    joints[joint.get("name")],
                    joints[tag.get("joint")],
                    float(tag.get("multiplier", 1.0)),
                    float(tag.get("offset", 0.0)),
                )
            )
    return found


def _palm_in_root(approach: tuple[float, float, float], offset) -> np.ndarray:
    """The palm frame in the URDF root frame: origin at `offset`, +z along `approach`."""
    rotation, _ = Rotation.align_vectors([approach], [[0.0, 0.0, 1.0]])
    return matrix(offset, rotation.as_quat())


class SimGripper:
    """One gripper model in one world."""

    def __init__(self, client: BulletClient, gripper: ResolvedGripper, time_step: float) -> None:
        self.client, self.spec, self.time_step = client, gripper.spec, time_step
        self.body = client.loadURDF(str(gripper.urdf), basePosition=PARK.tolist())
        self.parking = PARK + np.array([float(self.body), 0.0, 0.0])
        client.resetBasePositionAndOrientation(self.body, self.parking.tolist(), [0, 0, 0, 1])
        count = client.getNumJoints(self.body)
        infos = [client.getJointInfo(self.body, j) for j in range(count)]
        self.joints = {info[1].decode(): info[0] for info in infos}
        links = {info[12].decode(): info[0] for info in infos}
        links[client.getBodyInfo(self.body)[0].decode()] = BASE
        self.fingers = [self.joints[f.name] for f in self.spec.fingers]
        self.mimics = [  # an actuated joint is driven by its own motor, not its leader
            m for m in _mimics(str(gripper.urdf), self.joints) if m.joint not in self.fingers
        ]
        self.fixed = {self.joints[name]: value for name, value in self.spec.fixed_joints.items()}
        self.root_in_palm = np.linalg.inv(
            _palm_in_root(self.spec.approach_axis, self.spec.palm_offset)
        )
        self.com_in_root = inertial_offset(client, self.body, BASE)
        for joint in range(count):  # no default velocity motors: only the controls below act
            client.setJointMotorControl2(self.body, joint, pybullet.VELOCITY_CONTROL, force=0)
        for link in [BASE, *range(count)]:
            client.changeDynamics(self.body, link, spinningFriction=PAD_TORSION)
        self.wrist = client.createConstraint(
            self.body,
            BASE,
            -1,
            -1,
            pybullet.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            self.parking.tolist(),
        )
        self.sensing = HandSensing(client, self.body, links, self.fingers, self.spec)
        """what the hand feels and where it is: contacts, tactile pads, free space, hulls"""
        self.opening = np.array(self.spec.opened())
        """the fingers' positions when open: the pre-shape of the grasp at hand"""
        self._targets = self.opening.copy()
        self.carrier: Callable[[np.ndarray], object] | None = None
        """called with the hand's root pose (4×4, world) wherever the hand is placed or
        stepped along a motion: an arm that carries the hand follows it there"""
        self.park()

    # -- placing -------------------------------------------------------------------------

    def palm_pose(self) -> np.ndarray:
        return link_frames(self.client, self.body, [BASE])[BASE] @ np.linalg.inv(self.root_in_palm)

    def _com_target(self, palm: np.ndarray) -> np.ndarray:
        return palm @ self.root_in_palm @ self.com_in_root

    def use_preshape(self, preshape: str) -> None:
        """Open the fingers to `preshape` (`GripperSpec.preshapes`, or `open`) from now on."""
        try:
            self.opening = np.array(self.spec.opened(preshape))
        except KeyError as error:
            raise InvalidRequest(error.args[0]) from None

    def teleport(self, palm: np.ndarray, closure: float = 0.0) -> None:
        """Put the hand at `palm` at rest, fingers at `closure` (0 open, 1 closed)."""
        com = self._com_target(palm)
        orientation = Rotation.from_matrix(com[:3, :3]).as_quat()
        self.client.resetBasePositionAndOrientation(self.body, com[:3, 3], orientation)
        self.client.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        closed = np.array([f.closed for f in self.spec.fingers])
        self._targets = self.opening + closure * (closed - self.opening)
        positions = dict(zip(self.fingers, self._targets, strict=True)) | self.fixed
        for mimic in self.mimics:
            positions[mimic.joint] = mimic.multiplier * positions[mimic.leader] + mimic.offset
        for joint, position in positions.items():
            self.client.resetJointState(self.body, joint, position, 0.0)
        self._hold(com)
        self._control()
        if self.carrier is not None:
            self.carrier(palm @ self.root_in_palm)

    @contextlib.contextmanager
    def trial(self) -> Iterator[None]:
        """Try poses inside the block by placing the hand (`teleport`, never a step): on exit
        the hand is where and as it was (its base, joints, velocities and controls), and so
        is the world, which placing the hand leaves alone. A carrier does not follow the poses
        tried. (PyBullet's `saveState` would copy the whole world: about 10 ms in every grasp
        check, against a fifth of a millisecond for the hand's own state.)"""
        client, body = self.client, self.body
        base, velocity = client.getBasePositionAndOrientation(body), client.getBaseVelocity(body)
        joints = list(range(client.getNumJoints(body)))
        states = client.getJointStates(body, joints)
        targets = self._targets.copy()
        carrier, self.carrier = self.carrier, None
        try:
            yield
        finally:
            client.resetBasePositionAndOrientation(body, *base)
            client.resetBaseVelocity(body, *velocity)
            for joint, (position, speed, *_) in zip(joints, states, strict=True):
                client.resetJointState(body, joint, position, speed)
            self._targets, self.carrier = targets, carrier
            self._hold(link_frames(self.client, self.body, [BASE])[BASE] @ self.com_in_root)
            self._control()

    def park(self) -> None:
        """Move the hand out of the world's way, open."""
        self.teleport(matrix(self.parking, [0, 0, 0, 1]))

    def _hold(self, com: np.ndarray) -> None:
        orientation = Rotation.from_matrix(com[:3, :3]).as_quat()
        self.client.changeConstraint(
            self.wrist, com[:3, 3].tolist(), orientation.tolist(), maxForce=WRIST_FORCE
        )

    # -- moving ----------------------------------------------------------------------------

    def _control(self) -> None:
        spec = self.spec.fingers
        for finger, target in zip(spec, self._targets, strict=True):
            self.client.setJointMotorControl2(
                self.body,
                self.joints[finger.name],
                pybullet.POSITION_CONTROL,
                targetPosition=float(target),
                force=finger.max_force,
                maxVelocity=finger.max_velocity,
            )
        for joint, position in self.fixed.items():
            self.client.setJointMotorControl2(
                self.body,
                joint,
                pybullet.POSITION_CONTROL,
                targetPosition=position,
                force=LINKAGE_FORCE,
            )
        self._follow()

    def _follow(self) -> None:
        if not self.mimics:
            return
        leaders = sorted({m.leader for m in self.mimics})
        states = self.client.getJointStates(self.body, leaders)
        now = {leader: state[0] for leader, state in zip(leaders, states, strict=True)}
        self.client.setJointMotorControlArray(
            self.body,
            [m.joint for m in self.mimics],
            pybullet.POSITION_CONTROL,
            targetPositions=[m.multiplier * now[m.leader] + m.offset for m in self.mimics],
            forces=[LINKAGE_FORCE] * len(self.mimics),
            positionGains=[1.0] * len(self.mimics),
        )

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            self._follow()
            self.client.stepSimulation()

    def move(
        self,
        palm: np.ndarray,
        speed: float = 0.25,
        until: Callable[[], bool] | None = None,
        turn_speed: float = np.pi,
    ) -> bool:
        """Carry the palm to `palm` at `speed` m/s and `turn_speed` rad/s; False if stopped.

        The palm moves in a straight line and turns about its own origin. `until`, checked
        every step, stops the motion when it returns True.
        """
        palm_start = self.palm_pose()
        turn = Rotation.from_matrix(palm_start[:3, :3]).inv() * Rotation.from_matrix(palm[:3, :3])
        duration = max(
            np.linalg.norm(palm[:3, 3] - palm_start[:3, 3]) / speed, turn.magnitude() / turn_speed
        )
        steps = max(1, int(duration / self.time_step))
        fractions = np.linspace(0, 1, steps + 1)[1:]
        # Every step's wrist target at once: the palm path mapped to the constraint's frame.
        slerp = Slerp([0, 1], Rotation.from_matrix([palm_start[:3, :3], palm[:3, :3]]))
        targets = np.tile(np.eye(4), (steps, 1, 1))
        targets[:, :3, :3] = slerp(fractions).as_matrix()
        targets[:, :3, 3] = palm_start[:3, 3] + fractions[:, None] * (
            palm[:3, 3] - palm_start[:3, 3]
        )
        coms = self._com_target(targets)
        orientations = Rotation.from_matrix(coms[:, :3, :3]).as_quat()
        for target, com, orientation in zip(targets, coms, orientations, strict=True):
            self._drive(target, com, orientation)
            self.step()
            if until is not None and until():
                return False
        return True

    def _drive(
        self,
        palm: np.ndarray,
        com: np.ndarray | None = None,
        orientation: np.ndarray | None = None,
    ) -> None:
        """Set the wrist's target to `palm` (its centre-of-mass pose `com`, quaternion
        `orientation`, when known), the carrier following."""
        com = self._com_target(palm) if com is None else com
        if orientation is None:
            orientation = Rotation.from_matrix(com[:3, :3]).as_quat()
        self.client.changeConstraint(
            self.wrist, com[:3, 3].tolist(), orientation.tolist(), maxForce=WRIST_FORCE
        )
        if self.carrier is not None:
            self.carrier(palm @ self.root_in_palm)

    def _presses(self, palm: np.ndarray) -> bool:
        """Whether the arm presses the hand at `palm` to the table while it closes."""
        return self.spec.press_to_table_while_closing and -palm[2, 2] >= PRESS_FROM_ABOVE

    def _closures_within_close_time(self) -> np.ndarray:
        """The closures (0 the pre-shape, 1 closed) the fingers pass through within
        `close_time` at their `max_velocity`, as finely as `close` corrects a press."""
        spans = np.abs(np.array([f.closed for f in self.spec.fingers]) - self.opening)
        speeds = np.array([f.max_velocity for f in self.spec.fingers])
        durations = np.maximum(spans / speeds, 1e-9)
        reach = float(min(1.0, (self.spec.close_time / durations).max()))
        step = PRESS_EVERY * self.time_step / durations.max()
        return np.append(np.arange(0.0, reach, step), reach)

    def press_depth(self, palm: np.ndarray) -> float:
        """How far along its approach the arm lowers the hand at `palm` while it closes on
        nothing (`close`), m, erring deeper: what the robot's path must reach beyond the
        grasp pose."""
        if not self._presses(palm):
            return 0.0
        with self.trial():
            heights = []
            for closure in self._closures_within_close_time():
                self.teleport(palm, closure)
                heights.append(self.sensing.lowest())
        near = np.flatnonzero(np.array(heights) < PRESS_BAND + PRESS_MARGIN)
        if not len(near):
            return 0.0
        floor = max(min(heights[near[0]], PRESS_BAND), PRESS_HEIGHT)
        return float(np.clip((max(heights[near[0] :]) - floor) / -palm[2, 2], 0.0, MAX_PRESS))

    def close(self) -> None:
        """Let the hand come to rest where it is (`REST_BEFORE_CLOSING`), then drive the
        fingers closed until they stall on something or `close_time` passes; a hand that
        presses to the table (`GripperSpec.press_to_table_while_closing`) is lowered along its
        approach meanwhile, as far as its fingers rise once near the table."""
        self.step(int(REST_BEFORE_CLOSING / self.time_step))
        self._targets = np.array([f.closed for f in self.spec.fingers])
        self._control()
        start = self.palm_pose()
        approach = start[:3, 2]
        pressing = self._presses(start)
        floor, advance = np.inf, 0.0
        positions = [self.sensing.finger_positions()]
        for index in range(int(self.spec.close_time / self.time_step)):
            if pressing and index % PRESS_EVERY == 0:
                lowest = self.sensing.lowest()
                if floor == np.inf and lowest < PRESS_BAND:
                    floor = max(lowest, PRESS_HEIGHT)
                if lowest > floor:
                    done = float((self.palm_pose()[:3, 3] - start[:3, 3]) @ approach)
                    advance = min(MAX_PRESS, max(advance, done + (lowest - floor) / -approach[2]))
                    self._drive(backed_off(start, -advance))
            self.step()
            positions.append(self.sensing.finger_positions())
            if len(positions) > STALL_STEPS:
                travel = np.subtract(positions[-1], positions[-1 - STALL_STEPS])
                if np.abs(travel).max() < STALL_TRAVEL:
                    return

    def open(self, seconds: float = 0.3) -> None:
        self._targets = self.opening.copy()
        self._control()
        self.step(int(seconds / self.time_step))
