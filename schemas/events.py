"""Progress events of a run, published on `keys.RUN_EVENTS`, and the stages they name."""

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


class Stage(StrEnum):
    """The stages of a run (Algorithm 2), in the order an attempt goes through them: the
    names of its `stage_*` events and of its iterations' `timing` entries (`plan_s`, ...)."""

    start = "start"
    scene = "scene"
    capture = "capture"
    segment = "segment"
    track = "track"
    plan = "plan"
    check = "check"
    verify = "verify"
    wrist = "wrist"
    grasp = "grasp"
    sense = "sense"
    retrack = "retrack"
    lift = "lift"
    place = "place"
    release = "release"
    complete = "complete"
    metrics = "metrics"
    variants = "variants"

    @property
    def timing_key(self) -> str:
        return f"{self.value}_s"


class RunEvent(Message):
    run_id: str
    seq: int = Field(ge=1, description="1, 2, ... per run, in order")
    time: float = Field(description="seconds since the epoch")
    kind: EventKind
    message: str = Field("", max_length=4096)
    stage: Stage | None = None
    iteration: int | None = Field(None, ge=0)
    state: RunState | None = None
    duration_s: float | None = Field(None, ge=0.0)
