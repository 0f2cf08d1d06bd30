"""Gripper description files: a URDF plus what the URDF cannot say (fingers, sensors, approach).

A spec is a JSON file beside its URDF; `shapegrasp.sim.gripper_spec` loads the built-in ones
(Robotiq 2F-85 with Contactile PapillArray pads, Barrett Hand BH8-280) the same way. All
vectors are in the frame of the named link (the URDF root unless said otherwise), in metres.
"""

from __future__ import annotations

import math
from typing import Self

from pydantic import Field, field_validator, model_validator

from .base import Message, Vector3


def _unit(value: Vector3) -> Vector3:
    norm = math.sqrt(sum(c * c for c in value))
    if norm < 1e-9:
        raise ValueError("a direction must not be the zero vector")
    return tuple(c / norm for c in value)


class FingerJoint(Message):
    """An actuated joint: position-controlled from `open` to `closed` under `max_force`.

    Joints that follow it are read from the URDF's `<mimic>` tags.
    """

    name: str = Field(min_length=1, max_length=128)
    open: float = Field(description="joint position with the hand open (rad or m)")
    closed: float = Field(description="joint position the fingers are driven towards")
    max_force: float = Field(gt=0.0, le=10_000.0, description="N or N·m")
    max_velocity: float = Field(2.0, gt=0.0, le=100.0, description="rad/s or m/s")


class TactilePad(Message):
    """A grid of sensing elements on the surface of one link.

    Element centres are found by casting rays from `centre + grid offset + normal·standoff`
    back along −normal onto the link, so the grid sits on the real surface. `rows` run along
    `along`, columns along normal × along. The last `tip_rows` rows (farthest along `along`)
    have the smaller `tip_patch`.
    """

    link: str = Field(min_length=1, max_length=128)
    centre: Vector3
    normal: Vector3 = Field(description="outward normal of the sensing surface")
    along: Vector3 = Field(description="direction of the rows, perpendicular to normal")
    rows: int = Field(ge=1, le=64)
    cols: int = Field(ge=1, le=64)
    pitch: tuple[float, float] = Field(description="row and column spacing, m")
    patch: tuple[float, float] = Field(description="size of one element's patch, m")
    tip_rows: int = Field(0, ge=0)
    tip_patch: tuple[float, float] | None = None
    threshold: float = Field(0.1, ge=0.0, description="force above which an element is active, N")
    force_links: list[str] = Field(
        default_factory=list,
        max_length=16,
        description="other links whose contact force presses this pad (e.g. the sensor's holder)",
    )

    _unit_normal = field_validator("normal")(_unit)
    _unit_along = field_validator("along")(_unit)

    @model_validator(mode="after")
    def _consistent(self) -> Self:
        if abs(sum(a * b for a, b in zip(self.normal, self.along, strict=True))) > 1e-3:
            raise ValueError("`along` must be perpendicular to `normal`")
        if self.tip_rows > self.rows:
            raise ValueError(f"tip_rows {self.tip_rows} exceeds rows {self.rows}")
        if self.tip_rows and self.tip_patch is None:
            raise ValueError("tip_rows needs tip_patch")
        return self


OPEN = "open"
"""The pre-shape every gripper has: each finger at its `open` position."""


class Preshape(Message):
    """Finger positions a grasp starts from other than `open`, and the approach distances
    that suit them: a Barrett Hand curled into a claw reaches 7 cm further along the approach
    and pinches a flat object at the table, which its fingers spread flat cannot."""

    name: str = Field(min_length=1, max_length=64, pattern=r"^[a-z][a-z0-9_]*$")
    open: list[float] = Field(
        min_length=1, max_length=32, description="each finger's position, in `fingers` order"
    )
    approach_distances: list[float] = Field(
        min_length=1,
        max_length=16,
        description="palm-to-surface distances the planner tries with this pre-shape, m",
    )


class GripperSpec(Message):
    """Everything the simulator and the planner need to know about one gripper."""

    name: str = Field(min_length=1, max_length=128)
    urdf: str = Field(min_length=1, max_length=4096, description="path relative to the spec")
    approach_axis: Vector3 = Field((0.0, 0.0, 1.0), description="palm's approach direction")
    palm_offset: Vector3 = Field(
        (0.0, 0.0, 0.0), description="palm frame origin in the URDF root frame"
    )
    fingers: list[FingerJoint] = Field(min_length=1, max_length=32)
    fixed_joints: dict[str, float] = Field(
        default_factory=dict, description="other joints held at a position (e.g. Barrett spread)"
    )
    tactile: list[TactilePad] = Field(default_factory=list, max_length=64)
    preshapes: list[Preshape] = Field(
        default_factory=list,
        max_length=8,
        description="pre-shapes the planner tries beside `open` (the fingers' open positions)",
    )
    close_time: float = Field(0.6, gt=0.0, le=10.0, description="longest closing motion, s")
    clear_table_while_closing: bool = Field(
        False,
        description="the planner keeps the hand's lowest point off the table over the fingers' "
        "whole closing motion, not only open: fingers that swing down as they close jam on the "
        "table (the Barrett's reach 7 cm further half-closed than open), where a parallel "
        "gripper's pads slide along it (the 2F-85's reach 1.5 cm further closed)",
    )
    press_to_table_while_closing: bool = Field(
        False,
        description="once the closing fingers of a hand approaching from above (within 60° "
        "of straight down) come within 1 cm of the table, the arm lowers the hand along its "
        "approach as far as they rise, at most 6 cm, holding them at that height (a "
        "force-compliant close, as Kazemi et al. 2012 grasp small objects with a Barrett "
        "Hand): fingers that curl up off the table as they close pinch a low object at its "
        "foot instead of closing over it",
    )
    free_space_points: int = Field(2000, ge=0, le=100_000)

    _unit_approach = field_validator("approach_axis")(_unit)

    @model_validator(mode="after")
    def _preshapes_fit(self) -> Self:
        names = [p.name for p in self.preshapes]
        if OPEN in names or len(set(names)) < len(names):
            raise ValueError(f"pre-shape names must be unique and not {OPEN!r}: {names}")
        for preshape in self.preshapes:
            if len(preshape.open) != len(self.fingers):
                raise ValueError(
                    f"pre-shape {preshape.name!r} gives {len(preshape.open)} finger positions "
                    f"for {len(self.fingers)} fingers"
                )
        return self

    def opened(self, preshape: str = OPEN) -> list[float]:
        """Each finger's position in `preshape`; KeyError naming the ones there are."""
        if preshape == OPEN:
            return [finger.open for finger in self.fingers]
        for known in self.preshapes:
            if known.name == preshape:
                return known.open
        raise KeyError(
            f"gripper {self.name!r} has no pre-shape {preshape!r}: it has "
            f"{[OPEN, *(p.name for p in self.preshapes)]}"
        )
