"""Wiring of the viewer: an app like any other, fed by the runs' shape updates over Zenoh.

Subscribes to `keys.RUN_SHAPE` and `keys.RUN_EVENTS` of every run, serves the live 3D
scene with viser at http://HOST:PORT (`SHAPEGRASP_VIEWER_HOST`, `SHAPEGRASP_VIEWER_PORT`;
default 127.0.0.1:8080; the client is bundled, no CDN), and when a run ends writes into
`DATA_DIR/{run_id}/` a PNG snapshot of its final shape and grasp and the recording of the
scene (`recording.viser`, replayable in viser's client). It answers `keys.VIEWER_STATE`.
"""

from __future__ import annotations

import logging
import os
import threading

import viser

from shapegrasp import keys
from shapegrasp.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import Empty, RunEvent, ShapeUpdate, ViewerState
from shapegrasp.services.viewer.scene import RunScenes
from shapegrasp.services.viewer.snapshot import snapshot

log = logging.getLogger(__name__)

DEFAULT_PORT = 8080


class ViewerService(Service):
    name = "viewer"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.host = os.environ.get("SHAPEGRASP_VIEWER_HOST", "127.0.0.1")
        self.port = int(os.environ.get("SHAPEGRASP_VIEWER_PORT", DEFAULT_PORT))
        self.server = viser.ViserServer(host=self.host, port=self.port, verbose=False)
        self.scenes = RunScenes(self.server)
        self.last: dict[str, ShapeUpdate] = {}
        self.recorders: dict[str, object] = {}
        """run id → viser's serializer, which records the scene from the run's first shape"""
        self._lock = threading.Lock()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.get_port()}"

    def operations(self) -> dict[keys.Operation, Handler]:
        return {keys.VIEWER_STATE: self.state}

    def start(self) -> None:
        node = self.context.node
        node.subscribe(keys.RUN_SHAPE, lambda update, _: self._shape(update))
        node.subscribe(keys.RUN_EVENTS, lambda event, _: self._event(event))
        super().start()
        log.info("viewer", extra={"url": self.url})

    def stop(self) -> None:
        self.server.stop()

    def state(self, _: Empty) -> ViewerState:
        return ViewerState(
            url=self.url, runs=dict(self.scenes.iterations), nodes=self.scenes.nodes()
        )

    def _shape(self, update: ShapeUpdate) -> None:
        with self._lock:
            self.last[update.run_id] = update
            if update.run_id not in self.recorders:
                self.recorders[update.run_id] = self.server.get_scene_serializer()
        self.scenes.show(update)

    def _event(self, event: RunEvent) -> None:
        """When a run ends: its snapshot and the scene's recording beside its artifacts."""
        if event.state is None or not event.state.terminal:
            return
        with self._lock:
            final = self.last.get(event.run_id)
            recorder = self.recorders.pop(event.run_id, None)
        if final is None or recorder is None:
            return
        folder = self.context.data_dir / event.run_id
        folder.mkdir(parents=True, exist_ok=True)
        snapshot(final, folder / "snapshot.png")
        (folder / "recording.viser").write_bytes(recorder.serialize())
