"""Shape completion requests and results."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from .arrays import ArraySpec
from .base import Message, Timing
from .geometry import PointCloud, TriangleMesh
from .sensing import FreeSpace, TactileReading

Latent = Annotated[np.ndarray, ArraySpec(("float32",), (None,), max_elements=4096)]


class CompletionRequest(Message):
    """Observed points (with normals) plus optional tactile and free-space constraints."""

    cloud: PointCloud
    tactile: TactileReading | None = None
    free_space: list[FreeSpace] = Field(default_factory=list, max_length=64)
    latent_init: Latent | None = Field(None, description="warm start from a previous iteration")
    method: str = Field("igr", pattern="^(igr|convex_hull|mirror)$")


class CompletionResult(Message):
    mesh: TriangleMesh
    cloud: PointCloud
    latent: Latent | None = None
    method: str
    watertight: bool
    warnings: list[str] = Field(default_factory=list)
    timing: Timing
