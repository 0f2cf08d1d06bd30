"""Wiring of the perception service.

RGB-D frames to segmented object clouds, camera free space and ICP pose tracking.
"""

from __future__ import annotations

from shapegrasp.runtime import Service


class PerceptionService(Service):
    name = "perception"
