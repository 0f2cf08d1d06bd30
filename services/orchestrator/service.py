"""Wiring of the orchestrator: takes stored runs from the control plane, queues and cancels them.

Keys served:
- `shapegrasp/orchestrator/submit` (RunSubmission → RunAccepted)
- `shapegrasp/orchestrator/cancel` (RunRef → RunStatus)

Every event it records is also published on `shapegrasp/runs/{run_id}/events`.
"""

from __future__ import annotations

import threading
from collections import deque

from shapegrasp import keys
from shapegrasp.errors import Conflict
from shapegrasp.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import (
    EventKind,
    Message,
    RunAccepted,
    RunRef,
    RunState,
    RunStatus,
    RunSubmission,
)
from shapegrasp.services.orchestrator.store import RunStore


class OrchestratorService(Service):
    name = "orchestrator"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.store = RunStore(context.data_dir)
        self.queue: deque[str] = deque()
        self._lock = threading.Lock()

    def operations(self) -> dict[str, tuple[type[Message], Handler]]:
        return {
            keys.ORCHESTRATOR_SUBMIT: (RunSubmission, self.submit),
            keys.ORCHESTRATOR_CANCEL: (RunRef, self.cancel),
        }

    def start(self) -> None:
        super().start()
        for status in self.store.list(RunState.queued):
            self._take(status.run_id)

    def record(self, run_id: str, kind: EventKind, message: str, **fields: object) -> None:
        event = self.store.append_event(run_id, kind, message, **fields)
        self.context.node.publish(keys.run_events(run_id), event)

    def _take(self, run_id: str) -> int:
        """Queue a stored run if no other orchestrator holds it; returns its queue position."""
        with self._lock:
            if run_id in self.queue:
                return self.queue.index(run_id)
            if not self.store.claim(run_id, self.context.instance_id):
                raise Conflict(f"run {run_id} is held by another orchestrator")
            self.queue.append(run_id)
            position = len(self.queue) - 1
        self.record(
            run_id,
            EventKind.accepted,
            f"accepted by {self.context.instance_id} at queue position {position}",
        )
        return position

    def submit(self, submission: RunSubmission) -> RunAccepted:
        status = self.store.get(submission.run_id)
        if status.state != RunState.queued:
            raise Conflict(f"run {status.run_id} is {status.state.value}, not queued")
        position = self._take(status.run_id)
        return RunAccepted(
            run_id=status.run_id, orchestrator=self.context.instance_id, queue_position=position
        )

    def cancel(self, ref: RunRef) -> RunStatus:
        self.store.request_cancel(ref.run_id)
        status = self.store.get(ref.run_id)
        with self._lock:
            waiting = ref.run_id in self.queue
            if waiting:
                self.queue.remove(ref.run_id)
        if waiting or status.state == RunState.queued:
            status = self.store.save(status.model_copy(update={"state": RunState.cancelled}))
            self.record(
                ref.run_id, EventKind.state, "cancelled before it started", state=RunState.cancelled
            )
        return status
