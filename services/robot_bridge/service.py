"""Wiring of the robot_bridge service.

The robot: a backend interface and the simulated PyBullet world.
"""

from __future__ import annotations

from shapegrasp.runtime import Service


class RobotBridgeService(Service):
    name = "robot_bridge"
