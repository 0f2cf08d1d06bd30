"""Progress events of a run, published on `shapegrasp/runs/{run_id}/events`."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from .base import Message
from .runs import RunState


class EventKind(StrEnum):
    created = "created"
    accepted = "accepted"
    state = "state"
    stage_started = "stage_started"
    stage_ended = "stage_ended"
    grasp_outcome = "grasp_outcome"
    evidence_left_out = "evidence_left_out"
    shape = "shape"
    error = "error"
    info = "info"


class RunEvent(Message):
    run_id: str
    seq: int = Field(ge=1, description="1, 2, ... per run, in order")
    time: float = Field(description="seconds since the epoch")
    kind: EventKind
    message: str = Field("", max_length=4096)
    stage: str | None = Field(None, max_length=64)
    iteration: int | None = Field(None, ge=0)
    state: RunState | None = None
    duration_s: float | None = Field(None, ge=0.0)
