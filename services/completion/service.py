"""Wiring of the completion service: the trained shape prior behind one queryable.

It answers `keys.COMPLETION_COMPLETE`. The prior is loaded once at start (CUDA when torch
sees a GPU); requests run one at a time so each gets every CPU core.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import cast

from pydantic import Field

from shapegrasp.platform import keys
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.platform.settings import ServiceSettings
from shapegrasp.schemas import CompletionRequest, CompletionResult
from shapegrasp.services.completion.camera_space import CameraSpaceConfig
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.infer import WEIGHTS, Completer, InferenceConfig


class CompletionSettings(ServiceSettings):
    device: str | None = Field(
        None, description="torch device (default: cuda when torch sees one, else cpu)"
    )
    weights: Path = Field(WEIGHTS, description="the prior's weights (`train-completion`)")
    inference: InferenceConfig = Field(
        default_factory=InferenceConfig, description="the latent fit, its losses and the meshing"
    )
    camera_space: CameraSpaceConfig = Field(
        default_factory=CameraSpaceConfig, description="how a camera's free space is drawn"
    )


class CompletionService(Service):
    name = "completion"
    settings_model = CompletionSettings

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        settings = cast(CompletionSettings, context.settings)
        # warmed up before the liveliness token: alive means ready
        self.completer = Completer(settings.weights, settings.device, settings.inference)
        self.camera_space = settings.camera_space
        self._lock = threading.Lock()

    def operations(self) -> dict[keys.Operation, Handler]:
        return {keys.COMPLETION_COMPLETE: self.complete}

    def complete(self, request: CompletionRequest) -> CompletionResult:
        with self._lock:
            return complete(request, self.completer, self.camera_space)
