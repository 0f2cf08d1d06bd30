"""What the live 3D viewer shows."""

from __future__ import annotations

from pydantic import Field

from .base import Message


class ViewerState(Message):
    """The viewer's address and its scene graph (`shapegrasp/viewer/state`)."""

    url: str = Field(description="open this in a browser")
    runs: dict[str, list[str]] = Field(description="run id → its iteration groups")
    nodes: list[str] = Field(description="every scene node, e.g. /runs/RUN/iteration_1/mesh")
