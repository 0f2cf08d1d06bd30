"""What a run tells the world: its events (stored, then published), its shapes, its stages.

Beside the project's own topics, a run can speak ROS 2: every event and shape goes out as ROS 2
messages on rmw_zenoh's keys (`RosPublisher`) and into the run's MCAP file (`McapRecording`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager

from shapegrasp.platform import keys
from shapegrasp.platform.transport import Node
from shapegrasp.ros2.messages import RosMessage, cdr, event_message, shape_messages
from shapegrasp.ros2.names import RosTopic
from shapegrasp.ros2.publisher import RosPublisher
from shapegrasp.ros2.recording import McapRecording
from shapegrasp.schemas import EventKind, ShapeUpdate, Stage, Timing
from shapegrasp.services.orchestrator.store import RunStore

log = logging.getLogger(__name__)


class Journal:
    """The events and shape updates of one run, and the time of each stage it goes through.

        Every event is appended to the store first (the REST plane's event stream reads it back)
        and then published on `keys.RUN_EVENTS`; shapes go out on `keys.RUN_SHAPE` (and each
    object's on `keys.RUN_OBJECT_SHAPE`, with several). With `ros`
        and `recording`, both also go out as ROS 2 messages and into the MCAP file.
    """

    def __init__(
        self,
        store: RunStore,
        node: Node,
        run_id: str,
        ros: RosPublisher | None = None,
        recording: McapRecording | None = None,
    ) -> None:
        self.store = store
        self.node = node
        self.run_id = run_id
        self.ros = ros
        self.recording = recording
        self.current = Stage.start
        self._timing: dict[str, float] = {}

    def event(self, kind: EventKind, message: str, **fields: object) -> None:
        event = self.store.append_event(self.run_id, kind, message, **fields)
        self.node.publish(keys.RUN_EVENTS, event, run_id=self.run_id)
        if self.ros is not None or self.recording is not None:
            self._ros([event_message(event)], round(event.time * 1e9))

    def shape(self, update: ShapeUpdate, several: bool = False) -> None:
        """Publish `update`; with `several` objects, on its object's key as well."""
        self.node.publish(keys.RUN_SHAPE, update, run_id=self.run_id)
        if several:
            object_id = str(update.object_id)
            self.node.publish(
                keys.RUN_OBJECT_SHAPE, update, run_id=self.run_id, object_id=object_id
            )
        if self.ros is not None or self.recording is not None:
            stamp_ns = time.time_ns()
            self._ros(shape_messages(update, stamp_ns), stamp_ns)

    def _ros(self, messages: list[tuple[RosTopic, RosMessage]], stamp_ns: int) -> None:
        """Each message to the ROS 2 publisher and the recording. Best effort: a failure is
        logged, and the run goes on without ROS 2 output."""
        try:
            for topic, message in messages:
                data = cdr(message)
                if self.ros is not None:
                    self.ros.publish(topic, data, stamp_ns)
                if self.recording is not None:
                    self.recording.write(topic, data, stamp_ns)
        except Exception:
            log.exception(
                "ROS 2 output failed; the run goes on without it", extra={"run_id": self.run_id}
            )
            self.ros = self.recording = None

    @contextmanager
    def stage(self, stage: Stage, iteration: int) -> Iterator[None]:
        """Announce `stage`, time it, announce its end with the time it took."""
        self.current = stage
        self.event(EventKind.stage_started, stage.value, stage=stage, iteration=iteration)
        start = time.perf_counter()
        yield
        took = time.perf_counter() - start
        self._timing[stage.timing_key] = self._timing.get(stage.timing_key, 0.0) + took
        self.event(
            EventKind.stage_ended,
            f"{stage.value} took {took:.2f} s",
            stage=stage,
            iteration=iteration,
            duration_s=took,
        )

    def lap(self) -> Timing:
        """The stage times since the last lap (one iteration's), and start anew."""
        timing, self._timing = self._timing, {}
        return Timing(total_s=sum(timing.values()), **timing)
