"""Wiring of the robot_bridge service: the simulated world behind the robot's key space.

Keys served, for robot id R (`--robot-id`, default `sim`):
- `shapegrasp/robot/R/scene` (SceneRequest → SceneReady): simulation only
- `shapegrasp/robot/R/capture` (CaptureRequest → RGBDFrame): the table camera
"""

from __future__ import annotations

import threading
from pathlib import Path

from shapegrasp import keys
from shapegrasp.errors import Conflict
from shapegrasp.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import CaptureRequest, Message, RGBDFrame, SceneReady, SceneRequest
from shapegrasp.services.robot_bridge.world import SimWorld


class RobotBridgeService(Service):
    name = "robot_bridge"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.world = SimWorld()
        self._lock = threading.Lock()  # one PyBullet world: one operation at a time

    def operations(self) -> dict[str, tuple[type[Message], Handler]]:
        robot = self.context.robot_id
        return {
            keys.robot(robot, "scene"): (SceneRequest, self.scene),
            keys.robot(robot, "capture"): (CaptureRequest, self.capture),
        }

    def scene(self, request: SceneRequest) -> SceneReady:
        with self._lock:
            self.world.load_object(
                Path(request.object), request.position, request.yaw,
                request.mass, request.friction, request.scale,
            )  # fmt: skip
            self.world.settle(0.5)
            return SceneReady(object=request.object, extents=tuple(self.world.object_mesh.extents))

    def capture(self, _: CaptureRequest) -> RGBDFrame:
        with self._lock:
            if self.world.object is None:
                raise Conflict("no scene yet: set one with the scene operation first")
            return self.world.capture()

    def stop(self) -> None:
        self.world.close()
