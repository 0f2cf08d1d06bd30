"""The typed error every failed request answers with, over Zenoh and over REST."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from .base import Message


class ErrorCode(StrEnum):
    invalid_request = "invalid_request"
    payload_too_large = "payload_too_large"
    not_found = "not_found"
    unreachable = "unreachable"
    timeout = "timeout"
    conflict = "conflict"
    infeasible = "infeasible"
    unauthorized = "unauthorized"
    too_many_requests = "too_many_requests"
    internal = "internal"


class ErrorReply(Message):
    """What went wrong: a code to branch on, a message for people, the offending fields."""

    code: ErrorCode
    message: str = Field(max_length=20_000)
    fields: list[str] = Field(default_factory=list, description="dotted paths of bad fields")
