"""Which services and workers are alive, and what each says about itself."""

from __future__ import annotations

from pydantic import Field, JsonValue

from .base import Message


class ServiceInfo(Message):
    """The reply of `shapegrasp/info/{service}/{instance_id}`."""

    service: str
    instance_id: str
    host: str
    pid: int
    version: str
    started_at: float
    operations: list[str] = Field(default_factory=list, description="key expressions served")
    settings: dict[str, JsonValue] = Field(
        default_factory=dict, description="the instance's settings model, as JSON"
    )
    restarts: int = Field(
        0, ge=0, description="how often its supervisor has started it again after it died"
    )
    last_exit_code: int | None = Field(
        None, description="how it last died (−N: signal N), when it was restarted"
    )


class Worker(Message):
    """One live member, from its liveliness token (and its info, when it answered)."""

    service: str
    instance_id: str
    info: ServiceInfo | None = None


class Workers(Message):
    workers: list[Worker]


class Health(Message):
    """`ready` once every service a run needs has a live, warmed-up instance."""

    status: str
    version: str
    runs: int = Field(ge=0)
    members: int = Field(ge=0)
    ready: bool
    missing: list[str] = Field(description="services a run needs that have no live instance")
