"""Physics of Algorithm 1 for one candidate, and the quality q that scores it.

One world per worker: the table, the object (the mesh to plan on, at rest), its neighbours
(other objects on the table, each its convex hull) and the hand are built once; every
candidate starts from the same saved state. A trial fails at once when it moves a neighbour
farther than `NEIGHBOUR_SHIFT`. A candidate: start at pre-grasp
out along the normal, move in to the palm pose, close, lift and hold, all as the robot bridge
executes a grasp (`schemas.motion` and `shapegrasp.sim.execution`: its distances, speeds and
test of a held object), then turn +90° and −90° about the approach axis; a trial ends as
soon as the hand loses the object on the lift. With Δh_r the change of the object's height
relative to the hand's on the lift, Δl the object's displacement in the hand's frame during
the turns and Δh its height change in the hand's frame during the turns:

    q = 1 / (|Δh_r| + ||Δl|| + |Δh|) + F + S + T

F = 1 if the object moved less than `still_threshold` while the hand closed, S = 1 if the hand
still touches it after the turns, T = 1 − |cos| between the approach axis and straight down
(when side grasps are preferred). Candidates that fail early score 0 with a reason.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import MOTION, NEIGHBOUR_SHIFT, OPEN, QualityTerms
from shapegrasp.schemas.geometry import backed_off
from shapegrasp.sim.collision import mesh_digest
from shapegrasp.sim.execution import held, lift_and_hold
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.gripper_spec import ResolvedGripper, resolve_gripper
from shapegrasp.sim.world import SimWorld

from .candidates import OpenHand

TURN = np.pi / 2
TURN_SPEED = 2 * np.pi
"""rad/s of the turns."""
STILL_THRESHOLD = 0.01
"""F: the object moved less than this while the hand closed, m."""
OUT_OF_REACH = (0.0, 0.0, -10.0)
"""Below the table, far from everything: where the object goes to drop its contact caches."""
FREE_CLEARANCE = 0.01
"""The simulated approach starts where the open hand comes this close to anything, m."""
FREE_ADVANCES = 8
NEIGHBOUR_HOLD = 2.0
"""a neighbour gives way to a push of more than this many times its weight"""
SUM_FLOOR = 1e-3
"""The denominator of q is at least this (q ≤ 1000 + 3), m."""


@dataclass(frozen=True)
class Scored:
    quality: float
    terms: QualityTerms | None
    rejected: str | None


def quality(terms: QualityTerms) -> float:
    """q from its terms (lengths in metres)."""
    motion = abs(terms.dh_r) + terms.dl + abs(terms.dh)
    return 1.0 / max(motion, SUM_FLOOR) + terms.f + terms.s + terms.t


class PlannerWorld:
    """A world to score candidates in, restored to the same state before each one."""

    def __init__(
        self,
        mesh_file: Path,
        gripper: ResolvedGripper,
        mass: float,
        friction: float,
        neighbours: dict[str, trimesh.Trimesh] | None = None,
    ) -> None:
        self.world = SimWorld()
        self.world.load_object(mesh_file, mass=mass, friction=friction)
        self.world.settle(0.3)
        self.object_frame = self.world.ground_truth_pose().matrix() @ self.world.placement
        """the mesh's own frame in this world"""
        self.neighbours: dict[str, int] = {}
        """each neighbour's body, by name (`_neighbour`)"""
        for name, mesh in (neighbours or {}).items():
            self.neighbours[name] = self._neighbour(mesh, mass, friction)
        if self.neighbours:
            self.world.settle(0.2)
        self.hand = SimGripper(self.world.client, gripper, self.world.TIME_STEP)
        self.rest = self.world.client.saveState()
        self.neighbours_at_rest = self._neighbour_positions()

    def close(self) -> None:
        self.world.close()

    def _neighbour(self, mesh: trimesh.Trimesh, mass: float, friction: float) -> int:
        """A neighbour's body: `mesh` (the job's frame) placed in this world as its convex
        hull, colliding with nothing but the table and the hand, held where it stands by a
        constraint as strong as its friction on the table (`NEIGHBOUR_HOLD` times its weight):
        a hull that would roll on its own stays, and a hand that pushes it moves it."""
        client, world = self.world.client, self.world
        vertices = trimesh.transform_points(mesh.convex_hull.vertices, self.object_frame)
        centre = vertices.mean(axis=0)
        shape = client.createCollisionShape(
            pybullet.GEOM_MESH, vertices=(vertices - centre).tolist()
        )
        body = client.createMultiBody(mass, shape, basePosition=centre.tolist())
        client.changeDynamics(body, -1, lateralFriction=friction)
        for other in [world.object, *self.neighbours.values()]:
            client.setCollisionFilterPair(body, other, -1, -1, 0)
        hold = client.createConstraint(
            body, -1, -1, -1, pybullet.JOINT_FIXED, [0, 0, 0], [0, 0, 0], centre.tolist()
        )
        client.changeConstraint(hold, maxForce=NEIGHBOUR_HOLD * mass * 9.81)
        return body

    def _neighbour_positions(self) -> dict[str, np.ndarray]:
        client = self.world.client
        return {
            name: np.array(client.getBasePositionAndOrientation(body)[0])
            for name, body in self.neighbours.items()
        }

    def _disturbed(self) -> str | None:
        """Why the trial fails for a neighbour it moved farther than `NEIGHBOUR_SHIFT`."""
        now = self._neighbour_positions()
        for name, rest in self.neighbours_at_rest.items():
            if np.linalg.norm(now[name] - rest) > NEIGHBOUR_SHIFT:
                return f"moves the neighbour {name} more than {NEIGHBOUR_SHIFT * 100:.0f} cm"
        return None

    def _restore(self) -> None:
        """Back to the saved state, with no contact caches left over from the last candidate.

        `restoreState` keeps PyBullet's cached contact pairs, and a compound object (a mug's
        V-HACD parts) solves them in an order that depends on what ran before; one collision
        pass with the object out of reach drops them, so every candidate replays alike.
        """
        client = self.world.client
        client.restoreState(self.rest)
        client.resetBasePositionAndOrientation(self.world.object, OUT_OF_REACH, [0, 0, 0, 1])
        client.performCollisionDetection()
        client.restoreState(self.rest)

    def _free_approach(self, palm: np.ndarray) -> float:
        """Put the hand, from the start pose, where the simulated approach to `palm` starts,
        and return how far back along the approach that is. The hand moves in without
        stepping, by conservative advancement, for as long as it keeps `FREE_CLEARANCE` from
        the object and the table: a move through free space changes nothing in the world, so
        the trial is the one that starts at the start pose, for fewer steps."""
        hand, backoff = self.hand, MOTION.pre_grasp_distance
        bodies = [self.world.object, self.world.table, *self.neighbours.values()]
        for _ in range(FREE_ADVANCES):
            gap = min(hand.sensing.clearance(b, MOTION.pre_grasp_distance) for b in bodies)
            advance = min(gap - FREE_CLEARANCE, backoff)
            if advance <= 0.0:
                break
            backoff -= advance
            hand.teleport(backed_off(palm, backoff))
        return backoff

    def _object(self) -> np.ndarray:
        return self.world.ground_truth_pose().matrix()

    def score(
        self, palm: np.ndarray, side_preference: bool, turns: bool = True, preshape: str = OPEN
    ) -> Scored:
        """Simulate one candidate palm pose (in the mesh's frame), the fingers opened to
        `preshape`, and score it; without `turns`, only whether it holds after the lift
        (Δl = Δh = 0, S = 1)."""
        hand, target = self.hand, self.world.object
        hand.use_preshape(preshape)
        self._restore()
        palm = self.object_frame @ palm
        hand.teleport(backed_off(palm, MOTION.pre_grasp_distance))
        if hand.sensing.collides(target) or hand.sensing.collides(self.world.table):
            return Scored(0.0, None, "hand collides at the start pose")
        for name, body in self.neighbours.items():
            if hand.sensing.collides(body):
                return Scored(0.0, None, f"hand hits the neighbour {name} at the start pose")
        self._free_approach(palm)
        hand.move(palm, MOTION.approach_speed)
        before_close = self._object()
        hand.close()
        if (disturbed := self._disturbed()) is not None:
            return Scored(0.0, None, disturbed)
        if not hand.sensing.touches(target):
            return Scored(0.0, None, "no contact after closing")
        after_close = self._object()
        moved = np.linalg.norm(after_close[:3, 3] - before_close[:3, 3])
        hand_before = hand.palm_pose()
        lifted = lift_and_hold(
            hand, MOTION.lift_height, until=lambda: not hand.sensing.touches(target)
        )
        hand_after, object_after = hand.palm_pose(), self._object()
        dh_r = (object_after[2, 3] - after_close[2, 3]) - (hand_after[2, 3] - hand_before[2, 3])
        if not lifted or not held(hand, self.world):
            return Scored(0.0, None, "dropped on the lift")
        if (disturbed := self._disturbed()) is not None:
            return Scored(0.0, None, disturbed)
        in_hand = np.linalg.inv(hand_after) @ object_after
        if turns:
            for angle in (TURN, -TURN):
                turned = hand.palm_pose() @ _about_z(angle)
                hand.move(turned, turn_speed=TURN_SPEED)
            hand.step(24)
        after_turns = np.linalg.inv(hand.palm_pose()) @ self._object()
        shift = after_turns[:3, 3] - in_hand[:3, 3]
        up = hand.palm_pose()[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        terms = QualityTerms(
            dh_r=float(dh_r),
            dl=float(np.linalg.norm(shift)),
            dh=float(shift @ up),
            f=float(moved < STILL_THRESHOLD),
            s=float(hand.sensing.touches(target)),
            t=float(1.0 - abs(palm[:3, 2] @ [0.0, 0.0, -1.0])) if side_preference else 0.0,
        )
        return Scored(quality(terms), terms, None)


CLOSING_POSES = 10
"""closures at which the hull of a hand that must clear the table while closing is taken"""


@functools.cache
def open_hand(gripper: str, preshape: str = OPEN, count: int = 600) -> OpenHand:
    """The open hand, the fingers in `preshape`, once per gripper, pre-shape and process, since
    it does not depend on the object (read-only). For a gripper that must clear the table
    while it closes (`GripperSpec.clear_table_while_closing`), the hull is that of the hand
    at every closure from `preshape` to closed."""
    world = SimWorld()
    try:
        hand = SimGripper(world.client, resolve_gripper(gripper), world.TIME_STEP)
        hand.use_preshape(preshape)
        hand.teleport(np.eye(4))
        surface, hulls = hand.sensing.free_space(count), [hand.sensing.hull_vertices()]
        if hand.spec.clear_table_while_closing:
            for closure in np.linspace(0.0, 1.0, CLOSING_POSES + 1)[1:]:
                hand.teleport(np.eye(4), closure)
                hulls.append(hand.sensing.hull_vertices())
        found = OpenHand(surface, np.concatenate(hulls))
    finally:
        world.close()
    for points in (found.surface, found.hull):
        points.setflags(write=False)
    return found


def _about_z(angle: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = Rotation.from_euler("z", angle).as_matrix()
    return out


def mesh_file(mesh: trimesh.Trimesh, folder: Path) -> Path:
    """The mesh written once per content, for the world to load."""
    path = folder / f"{mesh_digest(mesh)}.obj"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        mesh.export(path)
    return path
