"""The life of a service process: join the network, serve, announce liveliness, stop on signal."""

from __future__ import annotations

import importlib
import logging
import os
import signal
import socket
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from shapegrasp import __version__
from shapegrasp.platform import keys
from shapegrasp.platform.logs import configure_logging
from shapegrasp.platform.settings import ServiceSettings, load_settings
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import Empty, Message, ServiceInfo

SERVICES: dict[str, str] = {
    "perception": "shapegrasp.services.perception.service:PerceptionService",
    "completion": "shapegrasp.services.completion.service:CompletionService",
    "planner": "shapegrasp.services.planner.service:PlannerService",
    "robot_bridge": "shapegrasp.services.robot_bridge.service:RobotBridgeService",
    "orchestrator": "shapegrasp.services.orchestrator.service:OrchestratorService",
    "viewer": "shapegrasp.services.viewer.service:ViewerService",
}
MAX_HOST_PLANNERS = 8


def host_planners() -> int:
    """The planner workers a host runs unless told: one per CPU core this process may use
    (a plan's chunks and trials spread over them), at most `MAX_HOST_PLANNERS`."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(MAX_HOST_PLANNERS, cores or 1))


log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ServiceContext:
    """What every service is given: its node, its identity, where it may keep files and its
    settings (an instance of its class's `settings_model`)."""

    node: Node
    instance_id: str
    data_dir: Path
    robot_id: str = "sim"
    settings: ServiceSettings = field(default_factory=ServiceSettings)


Handler = Callable[[Any], Message]


class Service:
    """Base of every service. A subclass names itself and lists the operations of
    `shapegrasp.platform.keys` it answers, with the fields of their keys (`key_fields`)."""

    name: ClassVar[str]
    settings_model: ClassVar[type[ServiceSettings]] = ServiceSettings
    """what a deployer may set (`shapegrasp.platform.settings`)"""

    def __init__(self, context: ServiceContext) -> None:
        self.context = context
        self.started_at = time.time()

    def operations(self) -> dict[keys.Operation, Handler]:
        """Every operation this service answers, with its handler."""
        return {}

    def key_fields(self) -> dict[str, str]:
        """The values of the fields in the keys it serves (a robot's `robot_id`)."""
        return {}

    def _fields_of(self, op: keys.Operation) -> dict[str, str]:
        fields = self.key_fields()
        return {field: fields[field] for field in op.fields}

    def served_keys(self) -> list[str]:
        return sorted(op.at(**self._fields_of(op)) for op in self.operations())

    def info(self, _: Empty) -> ServiceInfo:
        return process_info(
            self.name,
            self.context.instance_id,
            self.started_at,
            self.served_keys(),
            self.context.settings.model_dump(mode="json"),
        )

    def start(self) -> None:
        node = self.context.node
        for op, handler in self.operations().items():
            node.serve(op, handler, **self._fields_of(op))
        node.serve(keys.INFO, self.info, service=self.name, instance_id=self.context.instance_id)
        node.declare_alive(self.name, self.context.instance_id)

    def stop(self) -> None:
        """Release what the service holds; the node is closed after this."""


RESTARTS = "SHAPEGRASP_RESTARTS"
LAST_EXIT_CODE = "SHAPEGRASP_LAST_EXIT_CODE"
"""what a supervisor tells a child it starts again (`cluster.supervisor`), for its `info`"""


def process_info(
    service: str,
    instance_id: str,
    started_at: float,
    operations: list[str],
    settings: dict[str, Any],
) -> ServiceInfo:
    """What this process says of itself in `info`: where it runs and, when a supervisor
    restarted it, how often and how it last died."""
    last_exit = os.environ.get(LAST_EXIT_CODE)
    return ServiceInfo(
        service=service,
        instance_id=instance_id,
        host=socket.gethostname(),
        pid=os.getpid(),
        version=__version__,
        started_at=started_at,
        operations=operations,
        settings=settings,
        restarts=int(os.environ.get(RESTARTS, "0")),
        last_exit_code=None if last_exit is None else int(last_exit),
    )


def service_class(name: str) -> type[Service]:
    if name not in SERVICES:
        raise ValueError(f"unknown service {name!r}; one of {sorted(SERVICES)}")
    module, _, cls = SERVICES[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def new_instance_id(service: str) -> str:
    return f"{service}-{socket.gethostname()}-{uuid.uuid4().hex[:8]}"


def wait_for_stop_signal(every_tick: Callable[[], None] = lambda: None) -> int:
    """Block until SIGTERM or SIGINT, calling `every_tick` meanwhile; returns the signal."""
    stop = threading.Event()
    received: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        received.append(signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    # A signal may land on one of Zenoh's threads, which does not wake a blocked main thread:
    # wake up regularly so that Python runs the handler.
    while not stop.wait(0.2):
        every_tick()
    return received[0]


def run_service(
    name: str,
    network: NetworkConfig,
    data_dir: Path,
    instance_id: str | None = None,
    robot_id: str = "sim",
    settings_file: Path | None = None,
    overrides: Sequence[str] = (),
) -> int:
    """The main of `shapegrasp worker NAME`: serve until SIGTERM/SIGINT, then stop cleanly.
    Its settings come from `settings_file`, the environment and `overrides`, in that order."""
    cls = service_class(name)
    settings = load_settings(cls.settings_model, name, settings_file, overrides)
    instance_id = instance_id or new_instance_id(name)
    configure_logging(name, instance_id)
    node = Node(network)
    service = cls(ServiceContext(node, instance_id, data_dir, robot_id, settings))
    try:
        service.start()
        log.info("started", extra={"pid": os.getpid(), "zid": node.zid, "connect": network.connect})
        signum = wait_for_stop_signal()
        log.info("stopping", extra={"signal": signal.Signals(signum).name})
    finally:
        service.stop()
        node.close()
    log.info("stopped")
    return 0
