"""Wiring of the robot_bridge service: a robot backend behind the robot's key space.

Keys served, for robot id R (`--robot-id`, default `sim`), each `request → reply`:
- `shapegrasp/robot/R/capture` (CaptureRequest → RGBDFrame)
- `shapegrasp/robot/R/check_grasp` (GraspRequest → GraspCheck)
- `shapegrasp/robot/R/execute_grasp` (GraspRequest → GraspOutcome)
- `shapegrasp/robot/R/lift` (LiftRequest → LiftOutcome)
- `shapegrasp/robot/R/release` (Empty → Empty)
- `shapegrasp/robot/R/tactile` (Empty → TactileReading)
- `shapegrasp/robot/R/free_space` (Empty → FreeSpace)
- simulation only: `.../scene` (SceneRequest → SceneReady), `.../ground_truth` (Empty →
  GroundTruth, for evaluation)
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from shapegrasp import keys
from shapegrasp.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import (
    CaptureRequest,
    Empty,
    GraspRequest,
    LiftRequest,
    Message,
    SceneRequest,
)
from shapegrasp.services.robot_bridge.backend import SimulatedRobot


class RobotBridgeService(Service):
    name = "robot_bridge"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.robot = SimulatedRobot()
        self._lock = threading.Lock()  # one robot: one motion at a time

    def operations(self) -> dict[str, tuple[type[Message], Handler]]:
        robot = self.robot
        table: dict[str, tuple[type[Message], Callable]] = {
            "capture": (CaptureRequest, robot.capture),
            "check_grasp": (GraspRequest, robot.check_grasp),
            "execute_grasp": (GraspRequest, robot.execute_grasp),
            "lift": (LiftRequest, robot.lift),
            "release": (Empty, robot.release),
            "tactile": (Empty, robot.tactile),
            "free_space": (Empty, robot.free_space),
            "scene": (SceneRequest, robot.scene),
            "ground_truth": (Empty, robot.ground_truth),
        }
        return {
            keys.robot(self.context.robot_id, op): (schema, self._serialised(method))
            for op, (schema, method) in table.items()
        }

    def _serialised(self, method: Callable[[Message], Message]) -> Handler:
        def handle(request: Message) -> Message:
            with self._lock:
                return method(request)

        return handle

    def stop(self) -> None:
        self.robot.close()
