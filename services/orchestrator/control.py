"""A run's life around the algorithm: its states, its checks, its stored status, its robot.

`RunControl` holds one stored run: at every stage it checks for a cancel, a shutdown and the
time limit, it stores each finished iteration and checkpoint, and on any way out it opens and
retracts a hand that may be closed. `loop.execute` drives it to a terminal state.
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import AbstractContextManager

from shapegrasp.platform.errors import NotFound, ShapeGraspError, Timeout
from shapegrasp.schemas import (
    MOTION,
    CompletionRecord,
    EventKind,
    IterationRecord,
    Obstacle,
    RGBDFrame,
    RunCheckpoint,
    SegmentResult,
    Stage,
)
from shapegrasp.services.orchestrator.artifacts import Artifacts
from shapegrasp.services.orchestrator.clients import Services
from shapegrasp.services.orchestrator.evaluation import Evaluator
from shapegrasp.services.orchestrator.journal import Journal
from shapegrasp.services.orchestrator.scene import Table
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
        self.aloft = False
        """whether the hand holds the object lifted (then a way out sets it down first)"""
        self.table = Table(self.request.drop_zone) if self.request.several else None
        """with several objects: every object on the table, by id"""
        self.object_id = 1
        """the object the run grasps now"""
        self.camera_turned = False
        """whether the table camera was turned away from where it first looked"""

    def stage(self, stage: Stage, iteration: int) -> AbstractContextManager[None]:
        """Enter `stage` (journaled and timed), after checking that the run may go on."""
        self.check()
        return self.journal.stage(stage, iteration)

    def check(self) -> None:
        if self.stopping.is_set():
            raise Interrupted
        if self.store.cancel_requested(self.run_id):
            raise Cancelled
        limit, each = self.request.time_limit, self.request.time_limit_s
        if time.time() - (self.status.started_at or time.time()) > limit:
            share = f" ({each:g} s for each object)" if limit != each else ""
            raise Timeout(f"the run's time limit of {limit:g} s{share} is spent")

    def look(
        self, frame: RGBDFrame, target: int | None = None, whole: bool = True
    ) -> SegmentResult:
        """Every object in `frame`, matched to the table's ids (`Table.look`; `target`, the
        object the run grasps, keeps its id should it have moved; a view that is not `whole`
        forgets and adds none)."""
        found = self.services.segment(frame, all_objects=True)
        self.table.look(found, frame.view(), target, whole)
        return found

    def segment(self, frame: RGBDFrame) -> SegmentResult:
        """The object in `frame`: with several, every object seen (`look`, a view during the
        object's turn, perhaps of part of the table), and the one the run grasps now; raises
        NotFound when it is no longer on the table."""
        if self.table is None:
            return self.services.segment(frame)
        return self.targeted(self.look(frame, self.object_id, whole=False))

    def targeted(self, found: SegmentResult) -> SegmentResult:
        """`found` with the object the run grasps now as its object (`SegmentResult.cloud`)."""
        target = self.table.objects.get(self.object_id)
        if target is None:
            seen = ", ".join(str(i) for i in self.table.objects) or "none"
            raise NotFound(f"object {self.object_id} is not on the table (objects seen: {seen})")
        seen = target.seen
        update = {
            "cloud": seen.cloud,
            "object_pixels": seen.object_pixels,
            "reaches_image_border": seen.reaches_image_border,
        }
        return found.model_copy(update=update)

    def obstacles(self) -> list[Obstacle]:
        """The other objects' completed shapes (world frame), for the planner to keep clear."""
        return [] if self.table is None else self.table.obstacles(self.object_id)

    def info(self, message: str, **fields: object) -> None:
        self.journal.event(EventKind.info, message, **fields)

    def began(self, initial: CompletionRecord, gathered: RunCheckpoint) -> None:
        """O_0 is done: store it, and the checkpoint a resumed run starts from."""
        self.save(initial=initial)
        self.store.save_checkpoint(gathered)

    def finished(self, record: IterationRecord, gathered: RunCheckpoint) -> None:
        """Iteration `record.iteration` is done: store it with its stage times, and the
        checkpoint."""
        record.timing = self.journal.lap()
        earlier = [it for it in self.status.iterations if it.iteration < record.iteration]
        self.save(iterations=[*earlier, record])
        self.store.save_checkpoint(gathered)

    def recover(self, gathered: RunCheckpoint) -> RunCheckpoint:
        """Continue after iteration `gathered.iteration`, with the hand open and retracted."""
        kept = [it for it in self.status.iterations if it.iteration <= gathered.iteration]
        self.save(iterations=kept)
        self.info(f"resuming after iteration {gathered.iteration}")
        self.grasping = True
        self.aloft = bool(kept and kept[-1].grasp_success)  # held after its lift
        self.leave_robot_open()
        return gathered

    def leave_robot_open(self) -> None:
        """Open and retract the hand if a grasp may be in progress; an object held aloft is
        set down first, where it was lifted from."""
        if self.grasping:
            try:
                if self.aloft:
                    self.services.place(MOTION.lift_height)
                else:
                    self.services.release()
            except ShapeGraspError as error:
                log.info("release", extra={"run_id": self.run_id, "error": error.message})
            self.grasping = self.aloft = False

    def save(self, **changes: object) -> None:
        self.status = self.store.save(self.status.model_copy(update=changes))
