"""Exceptions that carry a typed error across process boundaries."""

from __future__ import annotations

from pydantic import ValidationError

from shapegrasp.schemas import ErrorCode, ErrorReply


class ShapeGraspError(Exception):
    """An error with a code; raised by handlers, answered to callers as an ErrorReply."""

    code = ErrorCode.internal

    def __init__(self, message: str, fields: list[str] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.fields = fields or []

    def reply(self) -> ErrorReply:
        return ErrorReply(code=self.code, message=self.message, fields=self.fields)


class InvalidRequest(ShapeGraspError):
    code = ErrorCode.invalid_request

    @classmethod
    def from_validation(cls, error: ValidationError, what: str) -> InvalidRequest:
        fields = [".".join(str(p) for p in e["loc"]) or "(body)" for e in error.errors()]
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '(body)'}: {e['msg']}" for e in error.errors()
        )
        return cls(f"invalid {what}: {problems}", fields)


class PayloadTooLarge(ShapeGraspError):
    code = ErrorCode.payload_too_large


class NotFound(ShapeGraspError):
    code = ErrorCode.not_found


class Unreachable(ShapeGraspError):
    code = ErrorCode.unreachable


class Timeout(ShapeGraspError):
    code = ErrorCode.timeout


class Conflict(ShapeGraspError):
    code = ErrorCode.conflict


class Infeasible(ShapeGraspError):
    code = ErrorCode.infeasible


class Unauthorized(ShapeGraspError):
    code = ErrorCode.unauthorized


class TooManyRequests(ShapeGraspError):
    code = ErrorCode.too_many_requests


_BY_CODE = {cls.code: cls for cls in ShapeGraspError.__subclasses__()}


def error_from_reply(reply: ErrorReply, key: str) -> ShapeGraspError:
    """The local exception for an ErrorReply received from `key`, of the class of its code."""
    return _BY_CODE.get(reply.code, ShapeGraspError)(f"{key}: {reply.message}", reply.fields)
