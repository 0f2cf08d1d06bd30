"""Every Zenoh key of the system, with its messages and who may use it: the one table.

As a ROS `.srv` names a service's request and reply, an `Operation` names a queryable's key,
its request, its reply, the role that answers and the roles that may ask. A `Topic` does the
same for published samples. Everything else is derived from `OPERATIONS` and `TOPICS`:
serving (`Service.operations`), typed calls (`Node.call(op, request) -> reply`), the
router's ACL (`shapegrasp.cluster.security`), the README's key-space table (`key_space_table`) and
the JSON Schema export. To trace a message, look it up here::

    reply = node.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame))  # SegmentResult
    node.serve(keys.ROBOT_CAPTURE, robot.capture, robot_id="sim")

Keys hold `{fields}` (`shapegrasp/robot/{robot_id}/capture`): a call fills them in, and the
ACL and wildcard queries put `*` in their place.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Generic, TypeVar

from shapegrasp.schemas import (
    CaptureRequest,
    ChunkResult,
    CompletionRequest,
    CompletionResult,
    Empty,
    FreeSpace,
    GraspCheck,
    GraspOutcome,
    GraspRequest,
    GroundTruth,
    GroundTruthRequest,
    JobOpen,
    Lease,
    LeaseRequest,
    LiftOutcome,
    LiftRequest,
    Message,
    PlaceOutcome,
    PlaceRequest,
    PlanJob,
    PreparedJob,
    RGBDFrame,
    RunAccepted,
    RunEvent,
    RunRef,
    RunStatus,
    RunSubmission,
    SceneReady,
    SceneRequest,
    SegmentRequest,
    SegmentResult,
    ServiceInfo,
    ShapeUpdate,
    TactileReading,
    TrackRequest,
    TrackResult,
    TransformRequest,
    TransformResult,
    ViewerState,
)

PREFIX = "shapegrasp"

ROLES = (
    "orchestrator",
    "api",
    "planner",
    "completion",
    "perception",
    "robot_bridge",
    "viewer",
    "operator",
)
"""Every identity on the network. `operator` is a person's tools (`shapegrasp plan
--connect`, subscribers of shape updates), never the robot."""

EVERY_ROLE = ROLES
REQUESTERS = ("orchestrator", "operator")
"""The roles that ask for plans, and so hold plan jobs that planner workers pull from."""

Req = TypeVar("Req", bound=Message)
Rep = TypeVar("Rep", bound=Message)
M = TypeVar("M", bound=Message)

_FIELD = re.compile(r"\{(\w+)\}")


@dataclass(frozen=True)
class _Key:
    key: str
    summary: str

    @property
    def fields(self) -> tuple[str, ...]:
        return tuple(_FIELD.findall(self.key))

    @property
    def pattern(self) -> str:
        """The key with `*` for every field: what the ACL allows, what a wildcard query asks."""
        return _FIELD.sub("*", self.key)

    def at(self, **fields: str) -> str:
        """The concrete key; a field not given becomes `*`."""
        missing = set(fields) - set(self.fields)
        if missing:
            raise ValueError(f"{self.key} has no field {sorted(missing)}")
        return _FIELD.sub(lambda match: fields.get(match.group(1), "*"), self.key)


@dataclass(frozen=True)
class Operation(_Key, Generic[Req, Rep]):
    """A queryable: `request` in, `reply` (or an `ErrorReply`) out."""

    request: type[Req]
    reply: type[Rep]
    servers: tuple[str, ...]
    """the roles that answer it (`("*",)`: every process, each for itself)"""
    callers: tuple[str, ...]
    timeout_s: float


@dataclass(frozen=True)
class Topic(_Key, Generic[M]):
    """Published samples of one message type."""

    message: type[M]
    publisher: str
    subscribers: tuple[str, ...]


def _op(
    key: str,
    request: type[Req],
    reply: type[Rep],
    servers: str | tuple[str, ...],
    callers: tuple[str, ...],
    summary: str,
    timeout_s: float = 60.0,
) -> Operation[Req, Rep]:
    servers = (servers,) if isinstance(servers, str) else servers
    return Operation(f"{PREFIX}/{key}", summary, request, reply, servers, callers, timeout_s)


def _robot(name: str, request: type[Req], reply: type[Rep], summary: str) -> Operation[Req, Rep]:
    return _op(
        f"robot/{{robot_id}}/{name}", request, reply, "robot_bridge", ("orchestrator",), summary
    )


INFO = _op(
    "info/{service}/{instance_id}",
    Empty,
    ServiceInfo,
    "*",
    EVERY_ROLE,
    "what a process is: host, pid, version, the keys it serves",
    2.0,
)
"""Served by every process under its own name (`servers` "*": each role for itself)."""

ORCHESTRATOR_SUBMIT = _op(
    "orchestrator/submit",
    RunSubmission,
    RunAccepted,
    "orchestrator",
    ("api",),
    "hand a stored run to an orchestrator",
    10.0,
)
ORCHESTRATOR_CANCEL = _op(
    "orchestrator/cancel",
    RunRef,
    RunStatus,
    "orchestrator",
    ("api",),
    "stop a run at its next stage boundary",
    10.0,
)

PERCEPTION_SEGMENT = _op(
    "perception/segment",
    SegmentRequest,
    SegmentResult,
    "perception",
    ("orchestrator",),
    "the object's cloud and the table plane in a frame",
)
PERCEPTION_TRACK = _op(
    "perception/track",
    TrackRequest,
    TrackResult,
    "perception",
    ("orchestrator",),
    "T with p_now = T · p_canonical, judged",
)
PERCEPTION_TRANSFORM = _op(
    "perception/transform",
    TransformRequest,
    TransformResult,
    "perception",
    ("orchestrator",),
    "clouds moved by a pose or its inverse",
)

COMPLETION_COMPLETE = _op(
    "completion/complete",
    CompletionRequest,
    CompletionResult,
    "completion",
    ("orchestrator", "operator"),
    "a watertight mesh from the evidence",
    300.0,
)

PLANNER_PREPARE = _op(
    "planner/prepare",
    PlanJob,
    PreparedJob,
    "planner",
    REQUESTERS,
    "a job's candidates, generated and rejected; the requester then holds the job",
    120.0,
)
PLANNER_JOB_OPEN = _op(
    "planner/jobs/{job_id}/open",
    Empty,
    JobOpen,
    REQUESTERS,
    ("planner",),
    "a job's requester says it has chunks to lease",
    1.0,
)
PLANNER_JOB_SPEC = _op(
    "planner/jobs/{job_id}/job",
    Empty,
    PlanJob,
    REQUESTERS,
    ("planner",),
    "the job itself, fetched once per worker",
    30.0,
)
PLANNER_JOB_LEASE = _op(
    "planner/jobs/{job_id}/lease",
    LeaseRequest,
    Lease,
    REQUESTERS,
    ("planner",),
    "a chunk of candidates for one worker",
    10.0,
)
PLANNER_JOB_RESULT = _op(
    "planner/jobs/{job_id}/result",
    ChunkResult,
    Empty,
    REQUESTERS,
    ("planner",),
    "a simulated chunk, back to the requester",
    30.0,
)

ROBOT_SCENE = _robot("scene", SceneRequest, SceneReady, "set up a simulated scene")
ROBOT_GROUND_TRUTH = _robot(
    "ground_truth", GroundTruthRequest, GroundTruth, "simulation only: a true mesh, every pose"
)
ROBOT_CAPTURE = _robot("capture", CaptureRequest, RGBDFrame, "an RGB-D frame, table or wrist")
ROBOT_CHECK_GRASP = _robot("check_grasp", GraspRequest, GraspCheck, "can the robot do it")
ROBOT_EXECUTE_GRASP = _robot("execute_grasp", GraspRequest, GraspOutcome, "approach and close")
ROBOT_LIFT = _robot("lift", LiftRequest, LiftOutcome, "lift and say whether it holds")
ROBOT_RELEASE = _robot("release", Empty, Empty, "open the hand and back away")
ROBOT_PLACE = _robot(
    "place",
    PlaceRequest,
    PlaceOutcome,
    "set the held object down (here or at a drop zone), let go; say if it was still held",
)
ROBOT_TACTILE = _robot("tactile", Empty, TactileReading, "the contacts of the closed hand")
ROBOT_FREE_SPACE = _robot("free_space", Empty, FreeSpace, "the space the hand swept")

VIEWER_STATE = _op(
    "viewer/state",
    Empty,
    ViewerState,
    "viewer",
    ("api", "operator"),
    "the live 3D view's URL and scene graph",
    1.0,
)

RUN_EVENTS = Topic(
    f"{PREFIX}/runs/{{run_id}}/events",
    "progress of a run",
    RunEvent,
    "orchestrator",
    ("viewer", "operator"),
)
RUN_SHAPE = Topic(
    f"{PREFIX}/runs/{{run_id}}/shape",
    "the shape after every completion",
    ShapeUpdate,
    "orchestrator",
    ("viewer", "operator"),
)

OPERATIONS: tuple[Operation, ...] = (
    INFO,
    ORCHESTRATOR_SUBMIT,
    ORCHESTRATOR_CANCEL,
    PERCEPTION_SEGMENT,
    PERCEPTION_TRACK,
    PERCEPTION_TRANSFORM,
    COMPLETION_COMPLETE,
    PLANNER_PREPARE,
    PLANNER_JOB_OPEN,
    PLANNER_JOB_SPEC,
    PLANNER_JOB_LEASE,
    PLANNER_JOB_RESULT,
    ROBOT_SCENE,
    ROBOT_GROUND_TRUTH,
    ROBOT_CAPTURE,
    ROBOT_CHECK_GRASP,
    ROBOT_EXECUTE_GRASP,
    ROBOT_LIFT,
    ROBOT_RELEASE,
    ROBOT_PLACE,
    ROBOT_TACTILE,
    ROBOT_FREE_SPACE,
    VIEWER_STATE,
)
RUN_OBJECT_SHAPE = Topic(
    f"{PREFIX}/runs/{{run_id}}/objects/{{object_id}}/shape",
    "one object's shape after every completion (a run with several objects)",
    ShapeUpdate,
    "orchestrator",
    ("viewer", "operator"),
)

TOPICS: tuple[Topic, ...] = (RUN_EVENTS, RUN_SHAPE, RUN_OBJECT_SHAPE)

ALIVE = f"{PREFIX}/alive/{{service}}/{{instance_id}}"
"""Liveliness tokens: one per process while it lives (not a queryable, not a topic)."""


def alive(service: str, instance_id: str) -> str:
    return ALIVE.format(service=service, instance_id=instance_id)


RUN_SERVICES: tuple[str, ...] = tuple(
    sorted(
        {"orchestrator"}
        | {
            server
            for op in OPERATIONS
            if "orchestrator" in op.callers
            for server in op.servers
            if server != "*"
        }
    )
)
"""The services a run cannot go without: the orchestrator and every service it asks."""


def listed(entry: Operation | Topic) -> bool:
    """Whether `entry` is one of the table's (the same object, not a look-alike)."""
    return any(entry is listed_entry for listed_entry in (*OPERATIONS, *TOPICS))


def key_space_table() -> str:
    """The key-space table of README.md and docs/design.md, in Markdown (`app.contract`)."""
    lines = ["| key | request → reply | answered by | asked by |", "|---|---|---|---|"]
    for op in OPERATIONS:
        server = "every process" if op.servers == ("*",) else ", ".join(op.servers)
        callers = "every process" if op.callers == EVERY_ROLE else ", ".join(op.callers)
        lines.append(
            f"| `{op.key}` | `{op.request.__name__}` → `{op.reply.__name__}`: "
            f"{op.summary} | {server} | {callers} |"
        )
    lines += ["", "| key | published message | published by | subscribed by |", "|---|---|---|---|"]
    for topic in TOPICS:
        lines.append(
            f"| `{topic.key}` | `{topic.message.__name__}`: {topic.summary} | "
            f"{topic.publisher} | {', '.join(topic.subscribers)}, any app |"
        )
    lines.append(
        f"| `{ALIVE}` | liveliness token while the process lives | every process | every process |"
    )
    return "\n".join(lines) + "\n"
