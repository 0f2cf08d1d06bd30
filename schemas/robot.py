"""Robot bridge requests: set up the simulated scene, capture camera frames."""

from __future__ import annotations

from pydantic import Field

from .base import Message


class SceneRequest(Message):
    """Put one object upright on the table of the simulated world (replaces any other)."""

    object: str = Field(min_length=1, max_length=4096, description="mesh file (OBJ/STL/PLY)")
    position: tuple[float, float] = (0.0, 0.0)
    yaw: float = Field(0.0, ge=-6.2832, le=6.2832)
    scale: float = Field(1.0, gt=0.0, le=100.0)
    mass: float = Field(0.2, gt=0.0, le=50.0, description="kg")
    friction: float = Field(1.0, gt=0.0, le=10.0)


class SceneReady(Message):
    object: str
    extents: tuple[float, float, float] = Field(description="bounding box of the object, m")


class CaptureRequest(Message):
    camera: str = Field("table", pattern="^table$", description="which camera")
