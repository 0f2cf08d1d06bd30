"""Typed messaging over Zenoh: publish/subscribe, queryables and queries, membership.

Every payload is a `shapegrasp.schemas` message encoded as JSON. A queryable answers either
its reply model or an `ErrorReply` (sent with Zenoh's `reply_err`); a query raises the
`ShapeGraspError` subclass of the error's code, so `except Unreachable` works across hosts.
Services speak only the operations and topics of `shapegrasp.platform.keys`, which fix the key, the
messages and the timeout::

    with Node(NetworkConfig(connect=["tcp/127.0.0.1:7447"])) as node:
        node.serve(keys.PERCEPTION_TRANSFORM, perception.transform)
        moved = node.call(keys.PERCEPTION_TRANSFORM, TransformRequest(...))  # TransformResult

Under them lies the key-level layer (`serve_key`, `request_key`, ...), which checks nothing
against the table: it is for the transport's own tests.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Literal, TypeVar

import zenoh
from pydantic import BaseModel, Field, ValidationError

from shapegrasp.platform import keys
from shapegrasp.platform.errors import (
    InvalidRequest,
    PayloadTooLarge,
    ShapeGraspError,
    Timeout,
    Unreachable,
    error_from_reply,
)
from shapegrasp.platform.keys import Operation, Topic
from shapegrasp.schemas import ErrorCode, ErrorReply, Message

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MAX_PAYLOAD_BYTES = 256 * 1024 * 1024
JSON = zenoh.Encoding.APPLICATION_JSON

M = TypeVar("M", bound=Message)
R = TypeVar("R", bound=Message)
Req = TypeVar("Req", bound=Message)

log = logging.getLogger(__name__)


class NetworkConfig(BaseModel):
    """Where this process sits in the Zenoh network.

    Without a configuration file the process is a peer that listens on an ephemeral loopback
    port and finds the others through the endpoints it connects to (gossip); multicast
    scouting stays off so that nothing leaves the host unless an endpoint says so. A
    configuration file (TLS, credentials, a client of a router) is applied first; the mode,
    the endpoints and the listeners given here override it, and multicast scouting is off
    unless `multicast_scouting` turns it on.
    """

    mode: Literal["peer", "client", "router"] | None = None
    connect: list[str] = Field(default_factory=list)
    listen: list[str] | None = None
    multicast_scouting: bool = False
    config_file: Path | None = Field(
        None, description="a Zenoh JSON5 file applied first (TLS, auth, ACL)"
    )

    def zenoh_config(self) -> zenoh.Config:
        if self.config_file is None:
            config = zenoh.Config()
            mode, listen = self.mode or "peer", self.listen
            if listen is None and mode != "client":
                listen = ["tcp/127.0.0.1:0"]
        else:
            try:
                config = zenoh.Config.from_file(str(self.config_file))
            except zenoh.ZError as error:
                raise InvalidRequest(f"Zenoh configuration {self.config_file}: {error}") from None
            mode, listen = self.mode, self.listen
        if mode is not None:
            config.insert_json5("mode", json.dumps(mode))
        if self.connect:
            config.insert_json5("connect/endpoints", json.dumps(self.connect))
        if listen is not None:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        config.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        return config


def encode(message: Message) -> bytes:
    return message.model_dump_json().encode()


def decode(payload: bytes, model: type[M], what: str) -> M:
    """Parse a payload into `model`, or raise the typed error that names the problem."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise PayloadTooLarge(
            f"{what}: payload of {len(payload)} bytes exceeds the limit of {MAX_PAYLOAD_BYTES}"
        )
    try:
        return model.model_validate_json(payload)
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, f"{what} ({model.__name__})") from None


class Node:
    """One Zenoh session with typed operations. Close it (or use `with`) when done."""

    def __init__(self, config: NetworkConfig | None = None, handler_threads: int = 8) -> None:
        self.config = config or NetworkConfig()
        try:
            self.session = zenoh.open(self.config.zenoh_config())
        except zenoh.ZError as error:
            where = ", ".join(self.config.connect) or "the configured endpoints"
            raise Unreachable(f"cannot join the Zenoh network at {where}: {error}") from None
        self._executor = ThreadPoolExecutor(handler_threads, thread_name_prefix="zenoh-handler")
        self._entities: list[object] = []
        self._lock = threading.Lock()
        self._closed = False

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def zid(self) -> str:
        return str(self.session.info.zid())

    def _keep(self, entity: object) -> None:
        with self._lock:
            self._entities.append(entity)

    # -- the operations and topics of shapegrasp.platform.keys -------------------------------

    def serve(self, op: Operation[Req, R], handler: Callable[[Req], R], **fields: str) -> object:
        """Answer `op` (at `fields`, e.g. `robot_id="sim"`) with `handler(request)`."""
        return self.serve_key(_listed(op).at(**fields), op.request, handler)

    def call(
        self, op: Operation[Req, R], request: Req, timeout: float | None = None, **fields: str
    ) -> R:
        """Ask one instance serving `op` (at `fields`); its reply, or the typed error."""
        key = _listed(op).at(**fields)
        return self.request_key(key, request, op.reply, timeout or op.timeout_s)

    def call_all(
        self, op: Operation[Req, R], request: Req, timeout: float | None = None, **fields: str
    ) -> list[R]:
        """Ask every instance serving `op`; a field not given matches any value."""
        key = _listed(op).at(**fields)
        return self.request_all_key(key, request, op.reply, timeout or op.timeout_s)

    def reachable(self, op: Operation, timeout: float, **fields: str) -> bool:
        """Whether an instance serving `op` (at `fields`) is reachable within `timeout` s."""
        return self.wait_for_key(_listed(op).at(**fields), timeout)

    def publish(self, topic: Topic[M], message: M, **fields: str) -> None:
        self.publish_key(_listed(topic).at(**fields), message)

    def subscribe(
        self, topic: Topic[M], callback: Callable[[M, str], None], **fields: str
    ) -> object:
        """Call `callback(message, key)` for every valid sample of `topic` (any field not
        given matches every value)."""
        return self.subscribe_key(_listed(topic).at(**fields), topic.message, callback)

    # -- keys ------------------------------------------------------------------------------

    def publish_key(self, key: str, message: Message) -> None:
        self.session.put(key, encode(message), encoding=JSON)

    def subscribe_key(self, key: str, model: type[M], callback: Callable[[M, str], None]) -> object:
        """Call `callback(message, key)` for every valid sample; invalid ones are logged."""

        def on_sample(sample: zenoh.Sample) -> None:
            topic = str(sample.key_expr)
            try:
                message = decode(sample.payload.to_bytes(), model, topic)
            except ShapeGraspError as error:
                log.warning("dropped sample", extra={"key": topic, "error": error.message})
                return
            try:
                callback(message, topic)
            except Exception:
                log.exception("subscriber callback failed", extra={"key": topic})

        subscriber = self.session.declare_subscriber(key, on_sample)
        self._keep(subscriber)
        return subscriber

    def serve_key(
        self, key: str, request_model: type[M], handler: Callable[[M], Message]
    ) -> object:
        """Answer queries on `key` with `handler(request)`, off Zenoh's own threads.

        A payload that does not parse, a ShapeGraspError raised by the handler, or any other
        exception becomes an ErrorReply; the queryable keeps serving.
        """

        def answer(query: zenoh.Query) -> None:
            topic = str(query.key_expr)
            try:
                payload = query.payload.to_bytes() if query.payload is not None else b"{}"
                reply = handler(decode(payload, request_model, topic))
                query.reply(query.key_expr, encode(reply), encoding=JSON)
                return
            except ShapeGraspError as error:
                failure = error.reply()
            except Exception as error:
                log.exception("handler failed", extra={"key": topic})
                failure = ErrorReply(
                    code=ErrorCode.internal, message=f"{type(error).__name__}: {error}"
                )
            query.reply_err(encode(failure), encoding=JSON)

        def on_query(query: zenoh.Query) -> None:
            self._executor.submit(answer, query)

        # complete: one instance answers all of `key`, so a query goes to one of them only
        queryable = self.session.declare_queryable(key, on_query, complete=True)
        self._keep(queryable)
        return queryable

    def withdraw(self, entity: object) -> None:
        """Undeclare one queryable, subscriber or token before the node closes."""
        with self._lock:
            if entity not in self._entities:
                return
            self._entities.remove(entity)
        entity.undeclare()

    def request_key(self, key: str, request: Message, reply_model: type[R], timeout: float) -> R:
        """Query `key` and return the first answer, or raise the typed error of its failure."""
        replies = self.session.get(key, payload=encode(request), encoding=JSON, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                return decode(reply.ok.payload.to_bytes(), reply_model, key)
            raise self._failure(reply.err.payload.to_bytes(), key, timeout)
        raise Unreachable(f"no service answers {key}")

    def request_all_key(
        self, key: str, request: Message, reply_model: type[R], timeout: float
    ) -> list[R]:
        """Query every queryable matching `key` (wildcards allowed); failed answers are skipped."""
        replies = self.session.get(
            key,
            payload=encode(request),
            encoding=JSON,
            timeout=timeout,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
        )
        answers = []
        for reply in replies:
            if reply.ok is None:
                continue
            try:
                answers.append(decode(reply.ok.payload.to_bytes(), reply_model, key))
            except ShapeGraspError as error:
                log.warning("dropped reply", extra={"key": key, "error": error.message})
        return answers

    def wait_for_key(self, key: str, timeout: float) -> bool:
        """Whether a queryable matching `key` is reachable within `timeout` seconds."""
        querier = self.session.declare_querier(key)
        try:
            deadline = time.monotonic() + timeout
            while not querier.matching_status.matching:
                if time.monotonic() >= deadline:
                    return False
                time.sleep(0.05)
            return True
        finally:
            querier.undeclare()

    @staticmethod
    def _failure(payload: bytes, key: str, timeout: float) -> ShapeGraspError:
        try:
            return error_from_reply(ErrorReply.model_validate_json(payload), key)
        except ValidationError:
            text = payload.decode(errors="replace")
            if "timeout" in text.lower():
                return Timeout(f"{key}: no answer within {timeout:g} s")
            return ShapeGraspError(f"{key}: {text}")

    def declare_alive(self, service: str, instance_id: str) -> object:
        """Announce `shapegrasp/alive/{service}/{instance_id}` while this node lives."""
        token = self.session.liveliness().declare_token(keys.alive(service, instance_id))
        self._keep(token)
        return token

    def members(self, service: str = "*", timeout: float = 2.0) -> list[tuple[str, str]]:
        """(service, instance_id) of every live member, sorted."""
        found = set()
        for reply in self.session.liveliness().get(keys.alive(service, "*"), timeout=timeout):
            if reply.ok is not None:
                _, _, name, instance = str(reply.ok.key_expr).split("/", 3)
                found.add((name, instance))
        return sorted(found)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entities, self._entities = self._entities, []
        for entity in reversed(entities):
            entity.undeclare()
        self._executor.shutdown(wait=True, cancel_futures=True)
        self.session.close()


def _listed(entry: Operation | Topic) -> Operation | Topic:
    if not keys.listed(entry):
        raise ValueError(f"{entry.key} is not an operation or topic of shapegrasp.platform.keys")
    return entry
