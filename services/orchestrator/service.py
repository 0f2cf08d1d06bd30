"""Wiring of the orchestrator: takes stored runs from the control plane and runs them.

It answers `keys.ORCHESTRATOR_SUBMIT` and `ORCHESTRATOR_CANCEL`. Runs execute one at a time,
in order (one robot). Every event is stored and published on `keys.RUN_EVENTS`, every
completed shape on `keys.RUN_SHAPE`.
Runs left queued or running by an orchestrator whose liveliness token is gone (it died) are
taken over and resumed from their last finished iteration. On SIGTERM the run under way stops
at its next stage boundary and stays resumable.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import deque
from typing import cast

from pydantic import BaseModel, ConfigDict, Field

from shapegrasp.platform import keys
from shapegrasp.platform.errors import Conflict, InvalidRequest
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.platform.settings import ServiceSettings
from shapegrasp.ros2.publisher import NODE_NAME, RosPublisher
from shapegrasp.ros2.recording import McapRecording
from shapegrasp.schemas import (
    EventKind,
    RunAccepted,
    RunRef,
    RunState,
    RunStatus,
    RunSubmission,
)
from shapegrasp.services.orchestrator.artifacts import Artifacts
from shapegrasp.services.orchestrator.clients import Services
from shapegrasp.services.orchestrator.control import RunControl
from shapegrasp.services.orchestrator.journal import Journal
from shapegrasp.services.orchestrator.loop import execute
from shapegrasp.services.orchestrator.store import RunStore

log = logging.getLogger(__name__)


class RosSettings(BaseModel):
    """ROS 2 output: rmw_zenoh topics on the orchestrator's Zenoh session, an MCAP per run."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    publish: bool = Field(True, description="publish every run's ROS 2 topics")
    record: bool = Field(True, description="write every run's messages to run.mcap")
    domain_id: int | None = Field(
        None, ge=0, le=232, description="ROS_DOMAIN_ID (default: the variable's value, else 0)"
    )
    node_name: str = Field(NODE_NAME, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")

    def domain(self) -> int:
        if self.domain_id is not None:
            return self.domain_id
        value = os.environ.get("ROS_DOMAIN_ID", "").strip() or "0"  # unset or empty: 0, as ROS
        if not value.isdigit() or int(value) > 232:
            raise InvalidRequest(f"ROS_DOMAIN_ID={value!r} is not a domain id (0 to 232)")
        return int(value)


class OrchestratorSettings(ServiceSettings):
    adopt_every_s: float = Field(
        2.0, gt=0.0, description="how often to look for runs whose orchestrator died, s"
    )
    first_adoption_s: float = Field(
        1.5,
        ge=0.0,
        description="the wait after start (the others' liveliness arrives) before the first look",
    )
    ros: RosSettings = Field(default_factory=RosSettings, description="ROS 2 topics and MCAP")


class OrchestratorService(Service):
    name = "orchestrator"
    settings_model = OrchestratorSettings

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.store = RunStore(context.data_dir)
        self.ros_settings = cast(OrchestratorSettings, context.settings).ros
        self.ros = (
            RosPublisher(
                context.node.session, self.ros_settings.domain(), self.ros_settings.node_name
            )
            if self.ros_settings.publish
            else None
        )
        self.services = Services(context.node, context.robot_id)
        self.queue: deque[tuple[str, bool]] = deque()
        """(run id, resume) in order"""
        self.current: str | None = None
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._work, name="run-loop", daemon=True)

    def operations(self) -> dict[keys.Operation, Handler]:
        return {keys.ORCHESTRATOR_SUBMIT: self.submit, keys.ORCHESTRATOR_CANCEL: self.cancel}

    def start(self) -> None:
        super().start()
        self._worker.start()

    def stop(self) -> None:
        self._stopping.set()
        self._worker.join(timeout=120)
        if self.ros is not None:
            self.ros.close()

    def journal(self, run_id: str, recording: McapRecording | None = None) -> Journal:
        return Journal(self.store, self.context.node, run_id, self.ros, recording)

    def recording(self, run_id: str) -> McapRecording | None:
        """A new MCAP file for this process's part of the run (`Artifacts.new_recording`);
        None when recording is off or the file cannot be made (the run goes on without)."""
        if not self.ros_settings.record:
            return None
        try:
            return McapRecording(Artifacts(self.store.artifacts_dir(run_id)).new_recording())
        except OSError:
            log.exception("no recording", extra={"run_id": run_id})
            return None

    def submit(self, submission: RunSubmission) -> RunAccepted:
        me = self.context.instance_id
        status = self.store.get(submission.run_id)
        with self._lock:
            held = self.current == status.run_id or any(r == status.run_id for r, _ in self.queue)
        if not held:
            if status.state != RunState.queued:
                raise Conflict(f"run {status.run_id} is {status.state.value}, not queued")
            if not self.store.claim(status.run_id, me):
                raise Conflict(f"run {status.run_id} is held by another orchestrator")
            self._enqueue(status.run_id, resume=False, why=f"accepted by {me}")
        return RunAccepted(
            run_id=status.run_id, orchestrator=me, queue_position=self._position(status.run_id)
        )

    def cancel(self, ref: RunRef) -> RunStatus:
        self.store.request_cancel(ref.run_id)
        status = self.store.get(ref.run_id)
        with self._lock:
            waiting = [item for item in self.queue if item[0] == ref.run_id]
            for item in waiting:
                self.queue.remove(item)
        if waiting or status.state == RunState.queued:
            status = self.store.save(status.model_copy(update={"state": RunState.cancelled}))
            self.journal(ref.run_id).event(
                EventKind.state, "cancelled before it started", state=RunState.cancelled
            )
        return status

    # -- the run loop ----------------------------------------------------------------------

    def _enqueue(self, run_id: str, resume: bool, why: str) -> None:
        with self._lock:
            self.queue.append((run_id, resume))
            position = len(self.queue) - 1 + (self.current is not None)
        self.journal(run_id).event(EventKind.accepted, f"{why}, at queue position {position}")

    def _position(self, run_id: str) -> int:
        with self._lock:
            if self.current == run_id:
                return 0
            ahead = [r for r, _ in self.queue]
            return ahead.index(run_id) + (self.current is not None) if run_id in ahead else 0

    def _work(self) -> None:
        settings = cast(OrchestratorSettings, self.context.settings)
        next_adoption = time.monotonic() + settings.first_adoption_s
        while not self._stopping.is_set():
            if time.monotonic() >= next_adoption:
                self._adopt_orphans()
                next_adoption = time.monotonic() + settings.adopt_every_s
            with self._lock:
                item = self.queue.popleft() if self.queue else None
                self.current = item[0] if item else None
            if item is None:
                self._stopping.wait(0.1)
                continue
            run_id, resume = item
            recording = None
            try:
                recording = self.recording(run_id)
                journal = self.journal(run_id, recording)
                execute(RunControl(self.services, self.store, journal, self._stopping), resume)
            except Exception:  # the store itself failed: keep serving the other runs
                log.exception("run loop", extra={"run_id": run_id})
            finally:
                if recording is not None:
                    recording.close()
                with self._lock:
                    self.current = None

    def _adopt_orphans(self) -> None:
        """Take over the queued and running runs of orchestrators that are gone."""
        me = self.context.instance_id
        alive = {i for _, i in self.context.node.members(self.name, timeout=1.0)} | {me}
        for run_id, owner in self.store.orphans(alive):
            if not self.store.take_over(run_id, me, owner):
                continue
            state = self.store.get(run_id).state
            why = f"taken over from {owner}, which is gone" if owner else f"taken by {me}"
            self._enqueue(run_id, resume=state == RunState.running, why=why)
