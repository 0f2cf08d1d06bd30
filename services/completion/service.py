"""Wiring of the completion service.

The learned shape prior: points and free space to a watertight mesh.
"""

from __future__ import annotations

from shapegrasp.runtime import Service


class CompletionService(Service):
    name = "completion"
