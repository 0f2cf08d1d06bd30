"""What a grasp reveals: tactile contact patches and the free space the gripper occupied."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from .base import Message
from .geometry import PointCloud


class TactilePatch(Message):
    """The contact patch of one active sensing element (pillar, taxel): points with pad normals."""

    sensor: str = Field(max_length=128, description="link or element that sensed the contact")
    force: float = Field(ge=0.0, description="normal force in newtons")
    patch: PointCloud


class TactileReading(Message):
    """All active patches of one grasp, in the frame of their clouds."""

    patches: list[TactilePatch] = Field(default_factory=list, max_length=10_000)


class FreeSpaceSource(StrEnum):
    gripper = "gripper"
    camera = "camera"


class FreeSpace(Message):
    """Points known to lie outside the object (inside the gripper body, or seen empty)."""

    source: FreeSpaceSource
    cloud: PointCloud
