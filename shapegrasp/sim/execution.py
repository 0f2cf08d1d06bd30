"""How a grasp is executed and judged: the same in the robot bridge and in the planner's trials.

The hand moves in from its pre-grasp pose and lifts as `schemas.motion` says, closes,
and holds still for `HOLD_TIME`; it then holds the object if it still touches it and the
object's lowest point is more than `OFF_TABLE` above the table.
"""

from __future__ import annotations

from collections.abc import Callable

from shapegrasp.schemas import MOTION
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.world import SimWorld

HOLD_TIME = 0.25
"""s the hand holds still after the lift before `held` is judged."""
OFF_TABLE = 0.005
"""The object counts as lifted when its lowest point is this far above the table, m."""


def lift_and_hold(hand: SimGripper, height: float, until: Callable[[], bool] | None = None) -> bool:
    """Raise the palm `height` metres straight up, then hold still for HOLD_TIME; False,
    and no hold, when `until` (checked every step of the lift) stopped it early."""
    target = hand.palm_pose()
    target[2, 3] += height
    if not hand.move(target, MOTION.lift_speed, until=until):
        return False
    hand.step(int(HOLD_TIME / hand.time_step))
    return True


def held(hand: SimGripper, world: SimWorld) -> bool:
    """Whether the hand touches the world's object and holds it clear of the table."""
    lowest = world.ground_truth_mesh().bounds[0, 2]
    return hand.sensing.touches(world.object) and bool(lowest > OFF_TABLE)
