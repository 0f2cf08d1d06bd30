"""`shapegrasp up`: every service as its own process on this host, plus the REST API.

By default the supervisor holds the rendezvous point of the embedded peer network (it listens
on the Zenoh endpoint; every child connects to it and then meets the others directly). Routed,
a `shapegrasp router` child listens there instead and every process is its client, as on
several hosts; secured, that router takes TLS, users and its access-control list from a
`shapegrasp secure-setup` directory and each process joins with its own role's credentials.

The supervisor starts the children, forked from a server that imported every service once
(`forked`), and on SIGINT/SIGTERM stops them: SIGTERM first, SIGKILL after a grace
period. Children also get SIGTERM from the kernel if the supervisor itself dies.
"""

from __future__ import annotations

import logging
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from shapegrasp.cluster import forked
from shapegrasp.platform.errors import InvalidRequest, Unreachable
from shapegrasp.platform.keys import RUN_SERVICES
from shapegrasp.platform.runtime import SERVICES, wait_for_stop_signal
from shapegrasp.platform.transport import NetworkConfig, Node

STOP_GRACE_S = 10.0

log = logging.getLogger(__name__)


def with_planners(count: int) -> tuple[str, ...]:
    """Every service once, the planner `count` times (`planner-1` … `planner-N`)."""
    if count < 1:
        raise InvalidRequest(f"planners must be at least 1, got {count}", ["planners"])
    return (*SERVICES, *["planner"] * (count - 1))


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@dataclass
class Cluster:
    """The processes of one host."""

    data_dir: Path
    zenoh_endpoint: str
    api_host: str = "127.0.0.1"
    api_port: int = 8000
    services: tuple[str, ...] = tuple(SERVICES)
    """one process per entry; a service named twice runs twice (`planner-1`, `planner-2`)"""
    api: bool = True
    viewer_port: int = 8080
    log_dir: Path | None = None
    """each child's output goes to `log_dir/NAME.log` when set, else to this terminal"""
    routed: bool = False
    """a `router` child listens on the endpoint and every process is its client"""
    secure_dir: Path | None = None
    """`shapegrasp secure-setup` output: TLS, credentials per role and the ACL (routed)"""
    children: dict[str, forked.Child] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.routed = self.routed or self.secure_dir is not None
        scheme, _, address = self.zenoh_endpoint.partition("/")
        if self.secure_dir is not None and scheme != "tls":
            self.zenoh_endpoint = f"tls/{address}"

    @classmethod
    def on_free_ports(cls, data_dir: Path, **options: object) -> Cluster:
        """A cluster whose Zenoh endpoint and API listen on ports free now, on loopback (the
        endpoint becomes `tls/` when secured)."""
        return cls(
            data_dir,
            f"tcp/127.0.0.1:{free_port()}",
            api_port=free_port(),
            viewer_port=free_port(),
            **options,
        )

    def _joining(self, role: str) -> list[str]:
        """How a process of `role` joins: the endpoint, and when routed as a client."""
        options = ["--connect", self.zenoh_endpoint]
        if self.routed:
            options += ["--mode", "client"]
        if self.secure_dir is not None:
            options += ["--zenoh-config", str(self.secure_dir / f"{role}.json5")]
        return options

    def member_network(self) -> NetworkConfig:
        """The supervisor's own place in the network: the rendezvous, or the router's client."""
        if not self.routed:
            return NetworkConfig(listen=[self.zenoh_endpoint])
        config = self.secure_dir / "operator.json5" if self.secure_dir else None
        return NetworkConfig(mode="client", connect=[self.zenoh_endpoint], config_file=config)

    def commands(self) -> dict[str, list[str]]:
        """Each child's `shapegrasp` arguments, by child name."""
        out = {}
        if self.routed:
            out["router"] = ["router", "--listen", self.zenoh_endpoint]
            if self.secure_dir is not None:
                out["router"] += ["--zenoh-config", str(self.secure_dir / "router.json5")]
        data = ["--data-dir", str(self.data_dir)]
        for i, name in enumerate(self.services):
            repeated = self.services.count(name) > 1
            key = f"{name}-{self.services[:i].count(name) + 1}" if repeated else name
            out[key] = ["worker", name, *self._joining(name), *data]
            if name == "viewer":
                out[key] += ["--set", f"port={self.viewer_port}"]
        if self.api:
            out["api"] = [
                "api",
                "--host",
                self.api_host,
                "--port",
                str(self.api_port),
                *self._joining("api"),
                *data,
            ]
        return out

    def start(self) -> None:
        """Start every child; the router first, and the others once it accepts connections."""
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        for name in self.commands():
            self.restart(name)
            if name == "router":
                self.wait_for_router()

    def restart(self, name: str) -> forked.Child:
        """Start child `name` (again, after it died or was killed)."""
        if name in self.children and self.children[name].poll() is None:
            raise ValueError(f"{name} is still running (pid {self.children[name].pid})")
        log_file = None if self.log_dir is None else self.log_dir / f"{name}.log"
        child = forked.start(name, self.commands()[name], log_file)
        self.children[name] = child
        log.info("started", extra={"child": name, "pid": child.pid})
        return child

    def wait_for_router(self, timeout: float = 30.0) -> None:
        address = self.zenoh_endpoint.split("/", 1)[1].split("?")[0].split("#")[0]
        host, _, port = address.rpartition(":")
        deadline = time.monotonic() + timeout
        while True:
            try:
                socket.create_connection((host.strip("[]"), int(port)), timeout=1.0).close()
                return
            except OSError:
                if self.children["router"].poll() is not None or time.monotonic() > deadline:
                    where = self.zenoh_endpoint
                    raise Unreachable(f"the router did not listen on {where}") from None
                time.sleep(0.1)

    def exited(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.children.items() if p.poll() is not None}

    def stop(self, grace_s: float = STOP_GRACE_S) -> dict[str, int]:
        """Stop every child; returns their exit codes."""
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for name, child in self.children.items():
            try:
                child.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("killing after grace period", extra={"child": name})
                child.kill()
                child.wait()
        return {name: child.returncode for name, child in self.children.items()}


@contextmanager
def running(cluster: Cluster) -> Iterator[tuple[Node, dict[str, int]]]:
    """A node of the cluster's network (its rendezvous, or a client of its router) while its
    children run; the exit codes fill in at exit."""
    codes: dict[str, int] = {}
    try:
        if cluster.routed:
            cluster.start()
        with Node(cluster.member_network()) as node:
            if not cluster.routed:
                cluster.start()
            yield node, codes
    finally:
        codes.update(cluster.stop())


def alive_services(node: Node) -> set[str]:
    """The services with at least one live (and so warmed-up) instance."""
    return {service for service, _ in node.members(timeout=0.5)}


def wait_for_services(node: Node, services: set[str], timeout: float) -> float:
    """Seconds until every one of `services` has a live instance, or Unreachable naming the
    missing ones."""
    start = time.monotonic()
    while not services <= alive_services(node):
        if time.monotonic() - start > timeout:
            missing = services - alive_services(node)
            raise Unreachable(f"{', '.join(sorted(missing))} did not start in {timeout:g} s")
        time.sleep(0.2)
    return time.monotonic() - start


def run_up(cluster: Cluster) -> int:
    """Run the cluster until SIGINT/SIGTERM; every child is gone when this returns."""
    with running(cluster) as (node, codes):
        print(
            f"shapegrasp up: {len(cluster.children)} processes, Zenoh at {cluster.zenoh_endpoint}, "
            f"API at http://{cluster.api_host}:{cluster.api_port} (docs at /docs), 3D view at "
            f"http://127.0.0.1:{cluster.viewer_port}. Ctrl-C stops.",
            flush=True,
        )
        reported: set[str] = set()
        started = time.monotonic()

        def report() -> None:
            if "ready" not in reported and set(RUN_SERVICES) <= alive_services(node):
                reported.add("ready")
                print(f"shapegrasp up: ready in {time.monotonic() - started:.1f} s", flush=True)
            for name, code in cluster.exited().items():
                if name not in reported:
                    reported.add(name)
                    log.error("child exited", extra={"child": name, "code": code})

        wait_for_stop_signal(report)
    print(f"shapegrasp up: stopped {', '.join(f'{n}={c}' for n, c in codes.items())}", flush=True)
    return 0
