"""Wiring of the planner service.

A worker of the grasp planner pool (Algorithm 1).
"""

from __future__ import annotations

from shapegrasp.runtime import Service


class PlannerService(Service):
    name = "planner"
