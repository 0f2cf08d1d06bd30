"""The base of every message: strict about unknown fields, JSON on the wire."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .arrays import ArraySpec

MAX_POINTS = 2_000_000

Points = Annotated[
    np.ndarray, ArraySpec(("float32", "float64"), (None, 3), max_elements=3 * MAX_POINTS)
]
"""N×3 positions or unit vectors in metres, finite."""

Faces = Annotated[np.ndarray, ArraySpec(("int32", "int64"), (None, 3), max_elements=3 * MAX_POINTS)]
"""F×3 vertex indices of triangles."""

Vector3 = Annotated[tuple[float, float, float], Field(description="x, y, z")]


class Message(BaseModel):
    """Every message crossing a process boundary derives from this."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=False)


class Timing(Message):
    """Wall times in seconds: `total_s` of the operation itself, per-stage entries beside it."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)
    __pydantic_extra__: dict[str, Annotated[float, Field(ge=0.0)]]

    total_s: float = Field(ge=0.0)


class Empty(Message):
    """A request or reply with nothing to say."""
