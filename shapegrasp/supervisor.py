"""`shapegrasp up`: every service as its own process on this host, plus the REST API.

The supervisor holds the rendezvous point of the embedded peer network (it listens on the
Zenoh endpoint; every child connects to it and then meets the others directly), starts the
children, and on SIGINT/SIGTERM stops them: SIGTERM first, SIGKILL after a grace period.
Children also get SIGTERM from the kernel if the supervisor itself dies (PR_SET_PDEATHSIG).
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from shapegrasp.errors import Unreachable
from shapegrasp.runtime import SERVICES, wait_for_stop_signal
from shapegrasp.transport import NetworkConfig, Node

PR_SET_PDEATHSIG = 1
STOP_GRACE_S = 10.0

log = logging.getLogger(__name__)


def free_port() -> int:
    """A TCP port on loopback that nothing listens on now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _die_with_parent() -> None:
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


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
    children: dict[str, subprocess.Popen] = field(default_factory=dict)

    @classmethod
    def on_free_ports(cls, data_dir: Path, **options: object) -> Cluster:
        """A cluster whose Zenoh endpoint and API listen on ports free now, on loopback."""
        return cls(data_dir, f"tcp/127.0.0.1:{free_port()}", api_port=free_port(),
                   viewer_port=free_port(), **options)  # fmt: skip

    def commands(self) -> dict[str, list[str]]:
        base = [sys.executable, "-m", "shapegrasp"]
        common = ["--connect", self.zenoh_endpoint, "--data-dir", str(self.data_dir)]
        out = {}
        for i, name in enumerate(self.services):
            repeated = self.services.count(name) > 1
            key = f"{name}-{self.services[:i].count(name) + 1}" if repeated else name
            out[key] = [*base, "worker", name, *common]
        if self.api:
            out["api"] = [*base, "api", "--host", self.api_host, "--port", str(self.api_port),
                          *common]  # fmt: skip
        return out

    def start(self) -> None:
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        environment = os.environ | {"SHAPEGRASP_VIEWER_PORT": str(self.viewer_port)}
        for name, command in self.commands().items():
            output = None
            if self.log_dir is not None:
                output = open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115 (the child's)
            self.children[name] = subprocess.Popen(
                command, stdout=output, stderr=subprocess.STDOUT if output else None,
                env=environment, preexec_fn=_die_with_parent,
            )  # fmt: skip
            if output is not None:
                output.close()
            log.info("started", extra={"child": name, "pid": self.children[name].pid})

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
    """The cluster's rendezvous node while its children run; the exit codes fill in at exit."""
    codes: dict[str, int] = {}
    with Node(NetworkConfig(listen=[cluster.zenoh_endpoint])) as node:
        cluster.start()
        try:
            yield node, codes
        finally:
            codes.update(cluster.stop())


def wait_for_services(node: Node, services: set[str], timeout: float) -> float:
    """Seconds until every one of `services` has a live instance, or Unreachable naming the
    missing ones."""
    start = time.monotonic()
    while not services <= {service for service, _ in node.members(timeout=0.5)}:
        if time.monotonic() - start > timeout:
            missing = services - {s for s, _ in node.members()}
            raise Unreachable(f"{', '.join(sorted(missing))} did not start in {timeout:g} s")
        time.sleep(0.2)
    return time.monotonic() - start


def run_up(cluster: Cluster) -> int:
    """Run the cluster until SIGINT/SIGTERM; every child is gone when this returns."""
    with running(cluster) as (_, codes):
        print(
            f"shapegrasp up: {len(cluster.children)} processes, Zenoh at {cluster.zenoh_endpoint}, "
            f"API at http://{cluster.api_host}:{cluster.api_port} (docs at /docs), 3D view at "
            f"http://127.0.0.1:{cluster.viewer_port}. Ctrl-C stops.",
            flush=True,
        )
        reported: set[str] = set()

        def report_exits() -> None:
            for name, code in cluster.exited().items():
                if name not in reported:
                    reported.add(name)
                    log.error("child exited", extra={"child": name, "code": code})

        wait_for_stop_signal(report_exits)
    print(f"shapegrasp up: stopped {', '.join(f'{n}={c}' for n, c in codes.items())}", flush=True)
    return 0
