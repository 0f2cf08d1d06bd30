"""Wiring of the robot_bridge service: a robot backend behind the robot's key space.

It answers the `keys.ROBOT_*` operations at its robot id (`--robot-id`, default `sim`),
one motion at a time. `scene` and `ground_truth` exist in simulation only.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from shapegrasp.platform import keys
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import Message
from shapegrasp.services.robot_bridge.backend import SimulatedRobot


class RobotBridgeService(Service):
    name = "robot_bridge"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self.robot = SimulatedRobot()
        self._lock = threading.Lock()  # one robot: one motion at a time

    def operations(self) -> dict[keys.Operation, Handler]:
        robot = self.robot
        methods: dict[keys.Operation, Callable] = {
            keys.ROBOT_CAPTURE: robot.capture,
            keys.ROBOT_CHECK_GRASP: robot.check_grasp,
            keys.ROBOT_EXECUTE_GRASP: robot.execute_grasp,
            keys.ROBOT_LIFT: robot.lift,
            keys.ROBOT_RELEASE: robot.release,
            keys.ROBOT_PLACE: robot.place,
            keys.ROBOT_TACTILE: robot.tactile,
            keys.ROBOT_FREE_SPACE: robot.free_space,
            keys.ROBOT_SCENE: robot.scene,
            keys.ROBOT_GROUND_TRUTH: robot.ground_truth,
        }
        return {op: self._serialised(method) for op, method in methods.items()}

    def key_fields(self) -> dict[str, str]:
        return {"robot_id": self.context.robot_id}

    def _serialised(self, method: Callable[[Message], Message]) -> Handler:
        def handle(request: Message) -> Message:
            with self._lock:
                return method(request)

        return handle

    def stop(self) -> None:
        self.robot.close()
