"""Perception requests and results: segmentation, pose tracking, frame transforms."""

from __future__ import annotations

from typing import Self

from pydantic import Field, model_validator

from .base import Message, Timing, Vector3
from .camera import RGBDFrame
from .geometry import PointCloud, Pose


class WorkspaceBox(Message):
    """Axis-aligned box in the world frame (metres) where the object may be."""

    minimum: Vector3 = (-0.35, -0.35, -0.05)
    maximum: Vector3 = (0.35, 0.35, 0.50)

    @model_validator(mode="after")
    def _ordered(self) -> Self:
        if any(lo >= hi for lo, hi in zip(self.minimum, self.maximum, strict=True)):
            raise ValueError(
                f"workspace minimum {self.minimum} is not below maximum {self.maximum}"
            )
        return self


class SegmentRequest(Message):
    frame: RGBDFrame
    workspace: WorkspaceBox = Field(default_factory=WorkspaceBox)
    target_points: int = Field(3000, ge=50, le=200_000, description="per object")
    all_objects: bool = Field(
        False, description="segment every object on the table (`SegmentResult.objects`)"
    )


class SegmentedObject(Message):
    """One object found on the table."""

    cloud: PointCloud = Field(description="its points with normals towards the camera, world")
    object_pixels: int = Field(ge=0)
    reaches_image_border: bool = False


class SegmentResult(Message):
    cloud: PointCloud = Field(
        description="object points with normals towards the camera, world (with "
        "`all_objects`, of the first object; none when nothing stands on the table)"
    )
    table_plane: tuple[float, float, float, float] | None = Field(
        None, description="a, b, c, d of a·x + b·y + c·z + d = 0, normal up; None with a mask"
    )
    object_pixels: int = Field(ge=0)
    reaches_image_border: bool = Field(
        False, description="the object's pixels reach the image's edge: part of it may lie outside"
    )
    objects: list[SegmentedObject] = Field(
        default_factory=list,
        max_length=64,
        description="with `all_objects`: every object, nearest the workspace's centre first "
        "(the first is `cloud`'s)",
    )
    timing: Timing


class TrackRequest(Message):
    canonical: PointCloud = Field(description="the object cloud of the first capture, world")
    frame: RGBDFrame
    workspace: WorkspaceBox = Field(default_factory=WorkspaceBox)
    initial: Pose | None = Field(
        None,
        description="start from this pose (the last one known), not from the centroids; the "
        "object is segmented where `canonical` so placed lies (the arm above a closed hand is "
        "in view as well)",
    )
    exclude: PointCloud | None = Field(
        None,
        description="points of other bodies in view, world (the closed hand): what the camera "
        "sees within `exclude_radius_m` of them is not the object",
    )
    exclude_radius_m: float = Field(0.01, gt=0.0, le=0.1)
    max_seen_through: float = Field(
        0.04,
        ge=0.0,
        le=1.0,
        description="with `initial`: when the pose ICP finds from there fits poorly or `frame` "
        "sees through more than this share of the object so placed (pixel by pixel, without "
        "`TrackResult.seen_through`'s 2 mm tolerance: a sensitive trigger), ICP starts again "
        "from `initial` moved onto the view and turned about the vertical, and the fit seen "
        "through least counts (a closing hand pushed the object beyond ICP's reach)",
    )
    shape: bool = Field(
        False,
        description="`canonical` samples a completed shape's whole surface, not a view: the "
        "frame's object cloud is registered onto it, and fitness is the share of that cloud "
        "the shape explains (a shape covers more than any one view sees)",
    )


class TrackResult(Message):
    """T_r: p_now = T_r · p_canonical, judged by fitness and RMSE; `ok` is false when poor."""

    pose: Pose
    fitness: float = Field(ge=0.0, le=1.0)
    rmse_m: float = Field(ge=0.0)
    seen_through: float = Field(
        ge=0.0,
        le=1.0,
        description="share of the canonical points, moved by `pose`, behind which the frame's "
        "depth is more than 1 cm farther (where the object cannot be) at every pixel within "
        "2 mm: ~0 for the right pose however much of the object is hidden",
    )
    method: str
    ok: bool
    reason: str = ""
    cloud: PointCloud = Field(description="the object cloud segmented from this frame, world")
    timing: Timing


class TransformRequest(Message):
    """Apply `pose` (or its inverse, T^-1: world → canonical) to every cloud."""

    clouds: list[PointCloud] = Field(max_length=256)
    pose: Pose
    inverse: bool = True
    frame: str = Field("canonical", max_length=128, description="frame name of the results")


class TransformResult(Message):
    clouds: list[PointCloud]
