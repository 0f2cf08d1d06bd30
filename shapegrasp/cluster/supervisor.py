"""`shapegrasp up`: every service as its own process on this host, plus the REST API.

By default the supervisor holds the rendezvous point of the embedded peer network (it listens
on the Zenoh endpoint; every child connects to it and then meets the others directly). Routed,
a `shapegrasp router` child listens there instead and every process is its client, as on
several hosts; secured, that router takes TLS, users and its access-control list from a
`shapegrasp secure-setup` directory and each process joins with its own role's credentials.

The supervisor starts the children, forked from a server that imported every service once
(`forked`), and on SIGINT/SIGTERM stops them: SIGTERM first, SIGKILL after a grace
period. Children also get SIGTERM from the kernel if the supervisor itself dies.

While it runs it supervises: a child that exits unasked is started again after a back-off
(1 s, doubling to 30 s, back to 1 s once a child has run for a minute), and is told how often
and how it died, which it shows in its `info` (and so `GET /workers`). Five exits within a
minute are reported as a crash loop. When the fork server itself dies, every child dies with
it; each is restarted from a new server once its old process is gone.
"""

from __future__ import annotations

import logging
import signal
import socket
import subprocess
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from shapegrasp.cluster import forked
from shapegrasp.platform.errors import InvalidRequest, Unreachable
from shapegrasp.platform.keys import RUN_SERVICES
from shapegrasp.platform.runtime import LAST_EXIT_CODE, RESTARTS, SERVICES, wait_for_stop_signal
from shapegrasp.platform.transport import NetworkConfig, Node

STOP_GRACE_S = 10.0
FIRST_BACKOFF_S = 1.0
MAX_BACKOFF_S = 30.0
STEADY_AFTER_S = 60.0
"""a child that ran this long before it died is restarted after FIRST_BACKOFF_S again"""
CRASH_LOOP_EXITS = 5
"""this many exits within STEADY_AFTER_S are a crash loop"""
SUPERVISE_EVERY_S = 0.2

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
class Restarts:
    """What the supervisor knows of one child's deaths."""

    count: int = 0
    last_exit_code: int | None = None
    backoff_s: float = 0.0
    due: float | None = None
    """when (monotonic) the child, now dead, is started again"""
    exits: deque[float] = field(default_factory=deque)
    """when it died, within the last STEADY_AFTER_S"""

    @property
    def crash_loop(self) -> bool:
        return len(self.exits) >= CRASH_LOOP_EXITS

    def died(self, code: int, now: float, ran_s: float) -> None:
        """Note an exit and when to start again: the back-off doubles while the child keeps
        dying soon after it starts."""
        self.last_exit_code = code
        steady = ran_s >= STEADY_AFTER_S or self.backoff_s == 0.0
        self.backoff_s = FIRST_BACKOFF_S if steady else min(2 * self.backoff_s, MAX_BACKOFF_S)
        self.due = now + self.backoff_s
        self.exits.append(now)
        while self.exits and self.exits[0] < now - STEADY_AFTER_S:
            self.exits.popleft()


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
    supervised: bool = True
    """restart a child that exits unasked (`supervise`)"""
    children: dict[str, forked.Child] = field(default_factory=dict)
    restarts: dict[str, Restarts] = field(default_factory=dict)
    started_at: dict[str, float] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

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

    def announced(self) -> set[str]:
        """Every service whose liveliness token says this cluster takes runs: the services,
        and the API once it listens."""
        return {*self.services, *(["api"] if self.api else [])}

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
        """Start child `name` (again, after it died or was killed), telling it how often it
        was restarted and how it last died."""
        if name in self.children and self.children[name].poll() is None:
            raise ValueError(f"{name} is still running (pid {self.children[name].pid})")
        log_file = None if self.log_dir is None else self.log_dir / f"{name}.log"
        record = self.restarts.setdefault(name, Restarts())
        told = {RESTARTS: str(record.count)}
        if record.last_exit_code is not None:
            told[LAST_EXIT_CODE] = str(record.last_exit_code)
        child = forked.start(name, self.commands()[name], log_file, told)
        self.children[name] = child
        self.started_at[name] = time.monotonic()
        log.info("started", extra={"child": name, "pid": child.pid, "restarts": record.count})
        return child

    def supervise(self) -> list[str]:
        """One look at every child: a death noted, a restart that is due made. Returns what
        happened, a line each, for the terminal."""
        said: list[str] = []
        now = time.monotonic()
        with self._lock:
            if not self.supervised:
                return said
            for name, child in self.children.items():
                record = self.restarts.setdefault(name, Restarts())
                if record.due is None and child.poll() is not None:
                    said.append(self._note_death(name, child, record, now))
                elif record.due is not None and now >= record.due and child.gone():
                    record.due = None
                    record.count += 1
                    self.restart(name)
        return said

    def _note_death(self, name: str, child: forked.Child, record: Restarts, now: float) -> str:
        record.died(child.returncode, now, now - self.started_at.get(name, now))
        said = f"{name} exited with {child.returncode}; restarting in {record.backoff_s:g} s"
        if record.crash_loop:
            said += f" (crash loop: {len(record.exits)} exits in {STEADY_AFTER_S:g} s)"
        level = logging.ERROR if record.crash_loop else logging.WARNING
        log.log(level, said, extra={"child": name, "code": child.returncode})
        return said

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

    def stop(self, grace_s: float = STOP_GRACE_S) -> dict[str, int]:
        """Stop every child; returns their exit codes."""
        with self._lock:
            self.supervised = False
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
    children run, supervised when the cluster is; the exit codes fill in at exit."""
    codes: dict[str, int] = {}
    watching = threading.Event()
    watcher = threading.Thread(target=_supervise, args=(cluster, watching), daemon=True)
    try:
        if cluster.routed:
            cluster.start()
        with Node(cluster.member_network()) as node:
            if not cluster.routed:
                cluster.start()
            if cluster.supervised:
                watcher.start()
            yield node, codes
    finally:
        # the children first: a fork server started anew by a restart dies with the thread
        # that started it (the kernel's parent-death signal), taking their exit codes along
        codes.update(cluster.stop())
        watching.set()
        if watcher.is_alive():
            watcher.join()


def _supervise(cluster: Cluster, stop: threading.Event) -> None:
    while not stop.wait(SUPERVISE_EVERY_S):
        for line in cluster.supervise():
            print(f"shapegrasp: {line}", flush=True)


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
        ready: list[float] = []
        started = time.monotonic()

        def report() -> None:
            if not ready and set(RUN_SERVICES) <= alive_services(node):
                ready.append(time.monotonic() - started)
                print(f"shapegrasp up: ready in {ready[0]:.1f} s", flush=True)

        wait_for_stop_signal(report)
    print(f"shapegrasp up: stopped {', '.join(f'{n}={c}' for n, c in codes.items())}", flush=True)
    return 0
