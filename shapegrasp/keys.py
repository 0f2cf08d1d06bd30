"""The Zenoh key space of the design, in one place (prefix `shapegrasp/`)."""

from __future__ import annotations

PREFIX = "shapegrasp"

ORCHESTRATOR_SUBMIT = f"{PREFIX}/orchestrator/submit"
ORCHESTRATOR_CANCEL = f"{PREFIX}/orchestrator/cancel"
ALL_INFO = f"{PREFIX}/info/**"


def alive(service: str, instance_id: str) -> str:
    return f"{PREFIX}/alive/{service}/{instance_id}"


def info(service: str, instance_id: str) -> str:
    return f"{PREFIX}/info/{service}/{instance_id}"


def run_events(run_id: str) -> str:
    return f"{PREFIX}/runs/{run_id}/events"


def run_shape(run_id: str) -> str:
    return f"{PREFIX}/runs/{run_id}/shape"


COMPLETION_COMPLETE = f"{PREFIX}/completion/complete"

PLANNER_PLAN = f"{PREFIX}/planner/plan"
PLANNER_OPEN_JOBS = f"{PREFIX}/planner/jobs/*/open"


def planner_job(job_id: str, operation: str) -> str:
    """`shapegrasp/planner/jobs/{job_id}/{operation}`: open, job, lease, result."""
    return f"{PREFIX}/planner/jobs/{job_id}/{operation}"


PERCEPTION_SEGMENT = f"{PREFIX}/perception/segment"
PERCEPTION_TRACK = f"{PREFIX}/perception/track"
PERCEPTION_TRANSFORM = f"{PREFIX}/perception/transform"


def robot(robot_id: str, operation: str) -> str:
    """`shapegrasp/robot/{robot_id}/{operation}`: the operations of one robot."""
    return f"{PREFIX}/robot/{robot_id}/{operation}"


ALL_RUN_SHAPES = f"{PREFIX}/runs/*/shape"
ALL_RUN_EVENTS = f"{PREFIX}/runs/*/events"
VIEWER_STATE = f"{PREFIX}/viewer/state"
