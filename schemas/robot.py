"""Robot bridge operations: the camera, grasp feasibility and execution, what a grasp sensed.

A real-robot backend answers the same messages on the same keys; `SceneRequest` and
`GroundTruth` exist only in simulation.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import PurePosixPath
from typing import Annotated, Self

from pydantic import AfterValidator, Field, model_validator

from .base import Message, Timing, Vector3
from .camera import CameraPlacement
from .geometry import Pose, TriangleMesh
from .grasp import GripperRef
from .gripper import OPEN
from .motion import MOTION
from .perception import WorkspaceBox


class DepthModel(StrEnum):
    """How the simulated cameras measure depth."""

    perfect = "perfect"
    active_stereo = "active_stereo"


class ArmName(StrEnum):
    kuka_iiwa = "kuka_iiwa"
    """pybullet_data's KUKA LBR iiwa, on the table across from the camera"""
    none = "none"
    """the hand flies free: feasible means the workspace box and the hand's own collisions"""


OBJECT_SUFFIXES = (".obj", ".stl", ".ply", ".urdf")
"""what an object file may be: a mesh, or the URDF of one link"""


def _object_file(path: str) -> str:
    if "\x00" in path:
        raise ValueError("an object path cannot hold a NUL character")
    if PurePosixPath(path).suffix.lower() not in OBJECT_SUFFIXES:
        raise ValueError(f"object must be one of {', '.join(OBJECT_SUFFIXES)}, got {path!r}")
    return path


ObjectFile = Annotated[
    str,
    Field(
        min_length=1,
        max_length=4096,
        description="path of a mesh (OBJ/STL/PLY) or URDF file on the host that reads it",
        json_schema_extra={
            "pattern": "^[^\\x00]*[^/\\x00]\\.("
            + "|".join("".join(f"[{c}{c.upper()}]" for c in s[1:]) for s in OBJECT_SUFFIXES)
            + ")$"
        },
    ),
    AfterValidator(_object_file),
]
"""An object file's path, its suffix one of `OBJECT_SUFFIXES` (whether the file exists is
for the host that reads it to say)."""


PLACEMENT_REGION = ((-0.18, -0.18), (0.18, 0.18))
"""x, y on the table, m, inside which objects without a position are placed"""
PLACEMENT_GAP = 0.03
"""m between the footprints of objects placed by the seeded rule"""
MAX_OBJECTS = 8
"""objects on the table of one scene"""


class PlacedObject(Message):
    """One more object on the table: where it stands, or None for the seeded rule (inside
    `PLACEMENT_REGION`, `PLACEMENT_GAP` clear of every other object)."""

    object: ObjectFile
    position: tuple[float, float] | None = Field(None, description="x, y on the table, m")
    yaw: float | None = Field(
        None, ge=-6.2832, le=6.2832, description="rad about z (None: drawn by the seed)"
    )


class SceneRequest(Message):
    """Put objects upright on the table of the simulated world (replacing what was there):
    `object` at `position`, then each of `others`."""

    object: ObjectFile
    position: tuple[float, float] = (0.0, 0.0)
    yaw: float = Field(0.0, ge=-6.2832, le=6.2832)
    others: list[PlacedObject] = Field(
        default_factory=list,
        max_length=MAX_OBJECTS - 1,
        description="more objects on the table, with the same scale, mass and friction",
    )
    scale: float = Field(1.0, gt=0.0, le=100.0)
    mass: float = Field(0.2, gt=0.0, le=50.0, description="kg")
    friction: float = Field(1.0, gt=0.0, le=10.0)
    gripper: GripperRef = "robotiq_2f85"
    arm: ArmName = Field(
        ArmName.none,
        description="the arm that carries the hand: its IK, collisions and straight path "
        "decide which grasps are feasible, and it executes them",
    )
    workspace: WorkspaceBox = Field(
        default_factory=WorkspaceBox, description="where the palm may go (safety limit)"
    )
    depth: DepthModel = Field(
        DepthModel.perfect,
        description="the cameras' depth: perfect, or active_stereo (RealSense D435-like: noise "
        "along the ray of 1.7 mm at 0.6 m growing with depth², no return beyond 75° incidence, "
        "dropouts at depth edges and at random)",
    )
    seed: int = Field(0, ge=0, description="depth noise and sampling")
    camera_aim: tuple[float, float] | None = Field(
        None,
        description="x, y on the table that the table camera looks at first, m (None: the "
        "object's position; elsewhere, the object may lie partly outside the view)",
    )
    camera: CameraPlacement | None = Field(
        None,
        description="the table camera's placement and projection (None: 0.6 m from the "
        "object, 0.3 m up, looking at it; `camera_aim` then says where it looks)",
    )
    failing_lifts: int = Field(
        0, ge=0, le=20, description="test hook: each of the first N lifts loses the grip"
    )
    toppling_grasps: int = Field(
        0,
        ge=0,
        le=20,
        description="test hook: each of the first N grasps' approach knocks the object over",
    )
    dropping_carries: int = Field(
        0,
        ge=0,
        le=20,
        description="test hook: each of the first N carries to a drop zone "
        "loses the grip as it begins",
    )


class SceneReady(Message):
    object: str
    extents: tuple[float, float, float] = Field(description="bounding box of the object, m")
    gripper: str
    positions: list[tuple[float, float]] = Field(
        default_factory=list,
        max_length=MAX_OBJECTS,
        description="x, y of every object on the table, `object` first, m",
    )


class CameraName(StrEnum):
    table = "table"
    wrist = "wrist"


class CaptureRequest(Message):
    """A frame of the table camera, or of the wrist camera with the palm at `palm`."""

    camera: CameraName = CameraName.table
    palm: Pose | None = Field(None, description="palm pose for the wrist camera")
    look_at: Vector3 | None = Field(
        None,
        description="the table camera first turns (pan and tilt about its optical centre) to "
        "look at this point, world, m, and stays so aimed until the next scene; a robot whose "
        "table camera cannot turn refuses it (invalid_request)",
    )

    @model_validator(mode="after")
    def _wrist_needs_pose(self) -> Self:
        if self.camera is CameraName.wrist and self.palm is None:
            raise ValueError("the wrist camera needs `palm`, the palm pose to capture from")
        if self.camera is CameraName.wrist and self.look_at is not None:
            raise ValueError("`look_at` turns the table camera; the wrist camera looks from `palm`")
        return self


class GraspRequest(Message):
    """A palm pose in the world (approach along the palm's +z) and how far out to start."""

    pose: Pose
    pre_grasp_distance: float = Field(
        MOTION.pre_grasp_distance, ge=0.0, le=0.5, description="m back along −approach"
    )
    preshape: str = Field(
        OPEN, min_length=1, max_length=64, description="the fingers' pre-shape (GripperSpec)"
    )


class GraspCheck(Message):
    feasible: bool
    reason: str | None = Field(None, max_length=512, description="why not, when not")


class GraspOutcome(Message):
    """What the hand felt after closing at the grasp pose."""

    contact: bool = Field(description="any part of the hand touches the object")
    contact_links: list[str] = Field(default_factory=list, max_length=256)
    finger_positions: list[float] = Field(max_length=64, description="joint positions when closed")
    palm: Pose = Field(description="palm pose reached")
    timing: Timing


class LiftRequest(Message):
    height: float = Field(MOTION.lift_height, gt=0.0, le=0.5, description="m, straight up")


class PlaceRequest(Message):
    """Set the held object down: lowered `height` straight down where it was lifted, or first
    carried at its height over `at` (x, y on the table, m: a drop zone)."""

    height: float = Field(MOTION.lift_height, gt=0.0, le=0.5, description="m, straight down")
    at: tuple[float, float] | None = None


class PlaceOutcome(Message):
    held: bool = Field(
        description="the object was still in the hand when it let go (False: it was dropped "
        "on the way, and lies wherever it fell)"
    )


class LiftOutcome(Message):
    held: bool = Field(description="the object is still in the hand, off the table")
    timing: Timing


class GroundTruthRequest(Message):
    near: Vector3 | None = Field(
        None,
        description="the object whose true surface lies nearest this point (None: the "
        "target, the one last grasped or `object`), world, m",
    )


class GroundTruth(Message):
    """Simulation only, for evaluation: an object's mesh and pose in the world now, and where
    every object stands."""

    mesh: TriangleMesh
    pose: Pose
    index: int = Field(0, ge=0, description="which object: 0 for `object`, k for `others[k-1]`")
    poses: list[Pose] = Field(
        default_factory=list, max_length=MAX_OBJECTS, description="every object's, in order"
    )
