"""A run's life around the algorithm: its states, its checks, its stored status, its robot.

`RunControl.execute` moves a stored run to a terminal state: running (or resumed from its
checkpoint), then succeeded, failed (with the stage and the reason), cancelled, or left
running for another orchestrator when this one stops. At every stage it checks for a cancel,
a shutdown and the time limit; on any way out it opens and retracts a hand that may be
closed. What happens in between is `RunLoop`'s.
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import AbstractContextManager

from shapegrasp.errors import ShapeGraspError, Timeout
from shapegrasp.schemas import (
    CompletionRecord,
    EventKind,
    IterationRecord,
    RunCheckpoint,
    RunState,
    RunStatus,
    Stage,
    Timing,
)
from shapegrasp.services.orchestrator.artifacts import Artifacts
from shapegrasp.services.orchestrator.clients import Services
from shapegrasp.services.orchestrator.evaluation import Evaluator
from shapegrasp.services.orchestrator.journal import Journal
from shapegrasp.services.orchestrator.loop import RunLoop
from shapegrasp.services.orchestrator.store import RunStore

log = logging.getLogger(__name__)


class Cancelled(Exception):
    """The run was asked to stop."""


class Interrupted(Exception):
    """The orchestrator is stopping: the run stays running, to be resumed."""


class RunControl:
    """One stored run, driven to a terminal state."""

    def __init__(
        self,
        services: Services,
        store: RunStore,
        journal: Journal,
        stopping: threading.Event | None = None,
    ) -> None:
        self.store, self.journal, self.run_id = store, journal, journal.run_id
        self.stopping = stopping or threading.Event()
        self.status = store.get(self.run_id)
        self.request = self.status.request
        self.services = services.waiting(self.request.service_wait_s, self.info, self.check)
        self.artifacts = Artifacts(store.artifacts_dir(self.run_id))
        self.evaluator = Evaluator(self.services, self.request)
        self.grasping = False
        """whether the hand may be closed on the object (then a way out opens it)"""

    def execute(self, resume: bool = False) -> RunStatus:
        started, success = time.perf_counter(), False
        self._save(state=RunState.running, started_at=self.status.started_at or time.time())
        how = "resumed" if resume else "running"
        self.journal.event(EventKind.state, how, state=RunState.running)
        loop = RunLoop(self)
        try:
            self.services.require(self.request.ready_wait_s)
            gathered = self.store.checkpoint(self.run_id) if resume else None
            gathered = loop.begin() if gathered is None else self._recover(gathered)
            for r in range(gathered.iteration + 1, self.request.max_iters + 1):
                gathered, success = loop.iteration(r, gathered, track=r > 1 or resume)
                if success:
                    break
            state, error = RunState.succeeded, None
        except Cancelled:
            self._leave_robot_open()
            state, error = RunState.cancelled, None
        except Interrupted:
            self._leave_robot_open()
            self.info(
                f"interrupted before {self.journal.current}: the orchestrator is stopping; "
                "the run resumes from its last finished iteration"
            )
            return self.status
        except ShapeGraspError as failure:
            self._leave_robot_open()
            state, error = RunState.failed, f"{self.journal.current}: {failure.message}"
        except Exception as failure:  # a bug must end the run with its reason, not hang it
            log.exception("run failed", extra={"run_id": self.run_id})
            state, error = RunState.failed, f"{self.journal.current}: {failure!r}"
        total = (self.status.timing.total_s if resume else 0.0) + time.perf_counter() - started
        self._save(state=state, success=success, error=error, timing=Timing(total_s=total))
        message = error or ("held after the lift" if success else f"state {state.value}")
        self.journal.event(EventKind.error if error else EventKind.state, message, state=state)
        return self.status

    def stage(self, stage: Stage, iteration: int) -> AbstractContextManager[None]:
        """Enter `stage` (journaled and timed), after checking that the run may go on."""
        self.check()
        return self.journal.stage(stage, iteration)

    def check(self) -> None:
        if self.stopping.is_set():
            raise Interrupted
        if self.store.cancel_requested(self.run_id):
            raise Cancelled
        if time.time() - (self.status.started_at or time.time()) > self.request.time_limit_s:
            raise Timeout(f"the run's time limit of {self.request.time_limit_s:g} s is spent")

    def info(self, message: str, **fields: object) -> None:
        self.journal.event(EventKind.info, message, **fields)

    def began(self, initial: CompletionRecord, gathered: RunCheckpoint) -> None:
        """O_0 is done: store it, and the checkpoint a resumed run starts from."""
        self._save(initial=initial)
        self.store.save_checkpoint(gathered)

    def finished(self, record: IterationRecord, gathered: RunCheckpoint) -> None:
        """Iteration `record.iteration` is done: store it with its stage times, and the
        checkpoint."""
        record.timing = self.journal.lap()
        earlier = [it for it in self.status.iterations if it.iteration < record.iteration]
        self._save(iterations=[*earlier, record])
        self.store.save_checkpoint(gathered)

    def _recover(self, gathered: RunCheckpoint) -> RunCheckpoint:
        """Continue after iteration `gathered.iteration`, with the hand open and retracted."""
        kept = [it for it in self.status.iterations if it.iteration <= gathered.iteration]
        self._save(iterations=kept)
        self.info(f"resuming after iteration {gathered.iteration}")
        self.grasping = True
        self._leave_robot_open()
        return gathered

    def _leave_robot_open(self) -> None:
        """Open and retract the hand if a grasp may be in progress."""
        if self.grasping:
            try:
                self.services.release()
            except ShapeGraspError as error:
                log.info("release", extra={"run_id": self.run_id, "error": error.message})
            self.grasping = False

    def _save(self, **changes: object) -> None:
        self.status = self.store.save(self.status.model_copy(update=changes))
