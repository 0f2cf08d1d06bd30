"""Every message that crosses a process boundary, as pydantic models.

This package is the single source of truth for the wire format, as ROS `.msg` files are for
ROS; `shapegrasp schemas export DIR` writes the same as JSON Schema for other languages.
"""

from .base import Empty, Message, Timing
from .camera import (
    CameraIntrinsics,
    CameraPlacement,
    CameraView,
    LookAtCamera,
    MatrixCamera,
    RGBDFrame,
)
from .completion import CompletionRequest, CompletionResult
from .errors import ErrorCode, ErrorReply
from .events import EventKind, RunEvent, Stage
from .geometry import PointCloud, Pose, TriangleMesh
from .grasp import BUILTIN_GRIPPERS, GraspCandidate, QualityTerms
from .gripper import OPEN, FingerJoint, GripperSpec, Preshape, TactilePad
from .membership import Health, ServiceInfo, Worker, Workers
from .motion import MOTION, GraspMotion
from .perception import (
    SegmentedObject,
    SegmentRequest,
    SegmentResult,
    TrackRequest,
    TrackResult,
    TransformRequest,
    TransformResult,
    WorkspaceBox,
)
from .planner import (
    NEIGHBOUR_SHIFT,
    ChunkResult,
    JobOpen,
    Lease,
    LeaseRequest,
    Obstacle,
    PlanChunk,
    PlanJob,
    PlannerParams,
    PlanResult,
    PreparedJob,
)
from .robot import (
    ArmName,
    CameraName,
    CaptureRequest,
    GraspCheck,
    GraspOutcome,
    GraspRequest,
    GroundTruth,
    GroundTruthRequest,
    LiftOutcome,
    LiftRequest,
    PlacedObject,
    PlaceOutcome,
    PlaceRequest,
    SceneReady,
    SceneRequest,
)
from .runs import (
    DEFAULT_SOURCES,
    CompletionRecord,
    EvidenceLimits,
    IterationRecord,
    LeftOut,
    ObjectRecord,
    RunAccepted,
    RunCheckpoint,
    RunRef,
    RunRequest,
    RunState,
    RunStatus,
    RunSubmission,
    ShapeMetrics,
    ShapeUpdate,
    Source,
)
from .sensing import FreeSpace, FreeSpaceSource, TactilePatch, TactileReading
from .viewer import ViewerState

MESSAGES: tuple[type[Message], ...] = tuple(
    sorted(
        (
            v
            for v in dict(globals()).values()
            if isinstance(v, type) and issubclass(v, Message) and v is not Message
        ),
        key=lambda model: model.__name__,
    )
)
"""Every message model, for the JSON Schema export."""

__all__ = [
    "BUILTIN_GRIPPERS",
    "DEFAULT_SOURCES",
    "MESSAGES",
    "MOTION",
    "NEIGHBOUR_SHIFT",
    "OPEN",
    "ArmName",
    "CameraIntrinsics",
    "CameraName",
    "CameraPlacement",
    "CameraView",
    "CaptureRequest",
    "ChunkResult",
    "CompletionRecord",
    "CompletionRequest",
    "CompletionResult",
    "Empty",
    "ErrorCode",
    "ErrorReply",
    "EventKind",
    "EvidenceLimits",
    "FingerJoint",
    "FreeSpace",
    "FreeSpaceSource",
    "GraspCandidate",
    "GraspCheck",
    "GraspMotion",
    "GraspOutcome",
    "GraspRequest",
    "GripperSpec",
    "GroundTruth",
    "GroundTruthRequest",
    "Health",
    "IterationRecord",
    "JobOpen",
    "Lease",
    "LeaseRequest",
    "LeftOut",
    "LiftOutcome",
    "LiftRequest",
    "LookAtCamera",
    "MatrixCamera",
    "Message",
    "ObjectRecord",
    "Obstacle",
    "PlaceOutcome",
    "PlaceRequest",
    "PlacedObject",
    "PlanChunk",
    "PlanJob",
    "PlanResult",
    "PlannerParams",
    "PointCloud",
    "Pose",
    "PreparedJob",
    "Preshape",
    "QualityTerms",
    "RGBDFrame",
    "RunAccepted",
    "RunCheckpoint",
    "RunEvent",
    "RunRef",
    "RunRequest",
    "RunState",
    "RunStatus",
    "RunSubmission",
    "SceneReady",
    "SceneRequest",
    "SegmentRequest",
    "SegmentResult",
    "SegmentedObject",
    "ServiceInfo",
    "ShapeMetrics",
    "ShapeUpdate",
    "Source",
    "Stage",
    "TactilePad",
    "TactilePatch",
    "TactileReading",
    "Timing",
    "TrackRequest",
    "TrackResult",
    "TransformRequest",
    "TransformResult",
    "TriangleMesh",
    "ViewerState",
    "Worker",
    "Workers",
    "WorkspaceBox",
]
