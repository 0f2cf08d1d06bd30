"""Wiring of the viewer: an app like any other, fed by the runs' shape updates over Zenoh.

Subscribes to `keys.RUN_SHAPE` and `keys.RUN_EVENTS` of every run, serves the live 3D
scene with viser at http://HOST:PORT (`ViewerSettings`; default 127.0.0.1:8080; the client
is bundled, no CDN), and when a run ends writes into
`DATA_DIR/{run_id}/` a PNG snapshot of its final shape and grasp and the recording of the
scene (`recording.viser`, replayable in viser's client). It answers `keys.VIEWER_STATE`.
"""

from __future__ import annotations

import logging
import threading
from typing import cast

import viser
from pydantic import Field

from shapegrasp.platform import keys
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.platform.settings import ServiceSettings
from shapegrasp.schemas import Empty, RunEvent, ShapeUpdate, ViewerState
from shapegrasp.services.viewer.scene import RunScenes
from shapegrasp.services.viewer.snapshot import snapshot

log = logging.getLogger(__name__)


class ViewerSettings(ServiceSettings):
    host: str = Field("127.0.0.1", description="address the 3D view listens on")
    port: int = Field(8080, ge=0, le=65535, description="its port (0: any free one)")


class ViewerService(Service):
    name = "viewer"
    settings_model = ViewerSettings

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        settings = cast(ViewerSettings, context.settings)
        self.host = settings.host
        self.server = viser.ViserServer(host=self.host, port=settings.port, verbose=False)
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
