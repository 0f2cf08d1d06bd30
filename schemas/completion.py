"""Shape completion requests and results (every point in one frame, the table at z = 0)."""

from __future__ import annotations

from typing import Annotated, Self

import numpy as np
from pydantic import Field, model_validator

from .arrays import ArraySpec
from .base import Message, Timing, Vector3
from .camera import CameraView
from .geometry import PointCloud, TriangleMesh
from .sensing import FreeSpace, TactileReading

Latent = Annotated[np.ndarray, ArraySpec(("float32",), (None,), max_elements=4096)]


class CompletionRequest(Message):
    """Observed points (with normals) plus optional tactile and free-space constraints."""

    cloud: PointCloud
    camera: CameraView | None = Field(
        None,
        description="the camera that saw `cloud`: the space it saw empty (outside the cloud's "
        "silhouette, or in front of it) bounds the shape",
    )
    viewpoint: Vector3 | None = Field(
        None,
        description="where the sensor that saw `cloud` stood, in its frame, when no `camera` "
        "is given (a bare cloud): a camera there bounds the shape by the space before the "
        "seen surface and beside its silhouette",
    )
    neighbours: PointCloud | None = Field(
        None,
        description="what the same camera saw of the other objects on the table, in the "
        "cloud's frame: the camera's free space stops at their surfaces too (what they hide is "
        "unknown, not empty), and the shape keeps out of them",
    )
    views: list[PointCloud] = Field(
        default_factory=list,
        max_length=16,
        description="other views of the object in the cloud's frame (the wrist camera's), "
        "never merged into `cloud`: surface points the shape passes through, in its hull, and "
        "the space each view's camera saw empty bounds the shape too (a view without normals "
        "or a camera: its points only)",
    )
    view_cameras: list[CameraView | None] = Field(
        default_factory=list,
        max_length=16,
        description="the camera that took each of `views`, in order, in the cloud's frame "
        "(missing or None: a camera at the viewpoint the view's normals face)",
    )
    tactile: TactileReading | None = None
    free_space: list[FreeSpace] = Field(default_factory=list, max_length=64)
    latent_init: Latent | None = Field(None, description="warm start from a previous iteration")
    offset_init: tuple[float, float] | None = Field(
        None, description="the shape's horizontal position from a previous iteration, m"
    )
    method: str = Field("igr", pattern="^(igr|convex_hull|mirror)$")
    seed: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _a_camera_per_view_at_most(self) -> Self:
        if len(self.view_cameras) > len(self.views):
            raise ValueError(
                f"{len(self.view_cameras)} view_cameras for {len(self.views)} views: at most "
                "one camera per view"
            )
        return self


class CompletionResult(Message):
    mesh: TriangleMesh
    cloud: PointCloud
    latent: Latent | None = None
    offset: tuple[float, float] | None = None
    method: str
    watertight: bool
    warnings: list[str] = Field(default_factory=list)
    timing: Timing
