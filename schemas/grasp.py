"""Grippers and grasp candidates."""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, Field

from .base import Message
from .geometry import Pose
from .gripper import OPEN

BUILTIN_GRIPPERS = ("robotiq_2f85", "barrett")
SPEC_SUFFIXES = (".json",)


def _gripper_name(value: str) -> str:
    if value in BUILTIN_GRIPPERS or value.endswith(SPEC_SUFFIXES):
        return value
    raise ValueError(
        f"unknown gripper {value!r}: use one of {list(BUILTIN_GRIPPERS)} or the path of a "
        f"gripper spec file ({', '.join(SPEC_SUFFIXES)})"
    )


GripperRef = Annotated[str, Field(min_length=1, max_length=4096), AfterValidator(_gripper_name)]
"""A built-in gripper name or the path of a gripper spec file (URDF + joints + tactile links)."""


class QualityTerms(Message):
    """The terms of q = 1/(|Δh_r| + ||Δl|| + |Δh|) + F + S + T (lengths in metres)."""

    dh_r: float = Field(description="relative gripper/object height change on lift")
    dl: float = Field(ge=0.0, description="object displacement during rotation")
    dh: float = Field(description="object height change during rotation")
    f: float = Field(ge=0.0, le=1.0, description="1 if the object moved less than the threshold")
    s: float = Field(ge=0.0, le=1.0, description="1 if still in contact after rotation")
    t: float = Field(0.0, ge=0.0, le=1.0, description="side-grasp preference, 1 − |cos|")


class GraspCandidate(Message):
    """A palm pose in the world frame; approach axis = the palm's +z."""

    pose: Pose
    approach_distance: float = Field(ge=0.0, le=1.0, description="palm-to-surface distance d, m")
    preshape: str = Field(
        OPEN, min_length=1, max_length=64, description="the fingers' pre-shape (GripperSpec)"
    )
    quality: float = Field(0.0, ge=0.0)
    terms: QualityTerms | None = None
    rejected: str | None = Field(None, max_length=256, description="why it scored 0, if it did")
    worker: str | None = Field(None, max_length=256, description="planner worker that simulated it")
