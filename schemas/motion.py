"""How a grasp moves the hand: one spec that the planner's trials and the robot both follow.

A grasp starts `pre_grasp_distance` back along its approach axis, moves in at
`approach_speed`, closes, and lifts `lift_height` straight up at `lift_speed`. A planned grasp
is only as good as its trial is faithful to the robot, so both read these numbers from here.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GraspMotion:
    pre_grasp_distance: float = 0.10
    """m back along −approach where the hand starts and where the wrist camera looks from"""
    approach_speed: float = 0.25
    """m/s, the palm moving in from pre-grasp and retreating"""
    lift_height: float = 0.10
    """m straight up: held after this lift is a grasp success"""
    lift_speed: float = 0.20
    """m/s"""
    carry_rise: float = 0.15
    """m a held object is lifted further before it is carried sideways, over its neighbours"""
    carry_speed: float = 0.20
    """m/s, the most a held object is carried at (up, and over to a drop zone)"""
    carry_ramp: float = 0.10
    """m over which a carry speeds up from rest and slows down to it, so the object does not
    swing out of the hand"""


MOTION = GraspMotion()
