"""Camera frames: colour, depth in metres, intrinsics and the camera's pose in the world."""

from __future__ import annotations

import math
from typing import Annotated, Self

import numpy as np
from pydantic import Discriminator, Field, PositiveFloat, Tag, model_validator

from .arrays import ArraySpec
from .base import Message, Vector3
from .geometry import Pose

MAX_PIXELS = 4096 * 4096

ColorImage = Annotated[np.ndarray, ArraySpec(("uint8",), (None, None, 3), 3 * MAX_PIXELS)]
DepthImage = Annotated[
    np.ndarray, ArraySpec(("float32", "float64"), (None, None), MAX_PIXELS, allow_nan=True)
]
"""Depth along the optical axis in metres; NaN or 0 where there is no measurement."""
MaskImage = Annotated[np.ndarray, ArraySpec(("bool", "uint8"), (None, None), MAX_PIXELS)]


class CameraIntrinsics(Message):
    """Pinhole intrinsics in pixels (OpenCV convention: x right, y down, z forward)."""

    width: int = Field(gt=0, le=4096)
    height: int = Field(gt=0, le=4096)
    fx: PositiveFloat
    fy: PositiveFloat
    cx: float
    cy: float

    @classmethod
    def from_field_of_view(
        cls, width: int, height: int, vertical_fov_deg: float
    ) -> CameraIntrinsics:
        """Square pixels, the principal point at the image centre."""
        fy = 0.5 * height / math.tan(math.radians(vertical_fov_deg) / 2)
        return cls(
            width=width, height=height, fx=fy, fy=fy, cx=(width - 1) / 2, cy=(height - 1) / 2
        )


class CameraView(Message):
    """Where a camera was and how it projects: what turns its cloud into free space.

    `pose` maps the OpenCV optical frame (x right, y down, z forward) into the frame of the
    cloud it saw (z up, table top at z = 0).
    """

    intrinsics: CameraIntrinsics
    pose: Pose


class RGBDFrame(Message):
    """One RGB-D capture. `camera_pose` maps the optical frame into the world frame."""

    color: ColorImage | None = None
    depth: DepthImage
    intrinsics: CameraIntrinsics
    camera_pose: Pose
    stamp: float = Field(0.0, description="capture time, seconds since the epoch")
    mask: MaskImage | None = Field(
        None, description="optional object mask from an external segmenter"
    )

    @model_validator(mode="after")
    def _images_match_intrinsics(self) -> Self:
        size = (self.intrinsics.height, self.intrinsics.width)
        for name in ("depth", "color", "mask"):
            image = getattr(self, name)
            if image is not None and image.shape[:2] != size:
                raise ValueError(
                    f"{name} is {image.shape[1]}×{image.shape[0]} pixels but the intrinsics say "
                    f"{size[1]}×{size[0]}"
                )
        return self

    def view(self) -> CameraView:
        return CameraView(intrinsics=self.intrinsics, pose=self.camera_pose)


Matrix = list[list[float]]
ImageSize = Field(gt=0, le=4096, description="pixels")


class LookAtCamera(Message):
    """A camera at `eye` looking at `target`, up = +z (square pixels, the principal point at
    the image centre, as the simulated table camera)."""

    eye: Vector3
    target: Vector3
    fov_deg: float = Field(gt=0.0, lt=180.0, description="vertical field of view, degrees")
    width: int = ImageSize
    height: int = ImageSize


class MatrixCamera(Message):
    """Intrinsics K and the optical frame's pose (camera to the cloud's frame) as matrices."""

    K: Matrix = Field(description="3×3: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    pose: Matrix = Field(
        description="4×4 rigid transform of the OpenCV optical frame into the cloud's frame"
    )
    width: int = ImageSize
    height: int = ImageSize


def _placement_form(value: object) -> str | None:
    """The form a placement is in; None (a validation error) for what is neither."""
    if isinstance(value, MatrixCamera | LookAtCamera):
        return "matrices" if isinstance(value, MatrixCamera) else "look_at"
    if not isinstance(value, dict):
        return None
    return "matrices" if "K" in value or "pose" in value else "look_at"


CameraPlacement = Annotated[
    Annotated[LookAtCamera, Tag("look_at")] | Annotated[MatrixCamera, Tag("matrices")],
    Discriminator(_placement_form),
]
"""a camera file's content (`shapegrasp.geometry.camera_file`): where a camera stands and how
it projects; K or pose make it the matrix form"""
