"""Shared fixtures: free ports, real child processes that are always cleaned up."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
import trimesh

from shapegrasp.cluster import forked
from shapegrasp.cluster.supervisor import Cluster, free_port, running, wait_for_services
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import RGBDFrame, RunStatus
from shapegrasp.sim.world import SimWorld

__all__ = ["SMALL", "event_messages", "finished", "free_port", "start_run", "wait_until"]


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> None:
    """Tests (and the processes they start) cache convex decompositions in a folder fresh for
    this test run and shared by its xdist workers, so each mesh is decomposed once (a cache
    entry is written whole or not at all)."""
    run_root = tmp_path_factory.getbasetemp()
    if worker_id != "master":
        run_root = run_root.parent  # pytest-N/, above every worker's popen-gwK/
    os.environ["SHAPEGRASP_CACHE"] = str(run_root / "cache")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Modules with slow tests first, the longest first (`slow(seconds=S)` on the module or
    any of its tests: about what the module takes in `make test`): two workers take whole
    modules in this order (loadfile, no reordering), so the long ones start at once and the
    quick ones fill in at the end."""
    cost: dict[Path, float] = {}
    for item in items:
        marker = item.get_closest_marker("slow")
        seconds = 0.0 if marker is None else float(marker.kwargs.get("seconds", 1.0))
        cost[item.path] = max(cost.get(item.path, 0.0), seconds)
    items.sort(key=lambda item: -cost[item.path])


def wait_until(predicate: Callable[[], object], timeout: float, what: str) -> object:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def hub(endpoint: str) -> Iterator[Node]:
    """The rendezvous peer of a test network; other nodes connect to `endpoint`."""
    with Node(NetworkConfig(listen=[endpoint])) as node:
        yield node


@pytest.fixture
def node(hub: Node, endpoint: str) -> Iterator[Node]:
    with Node(NetworkConfig(connect=[endpoint])) as node:
        yield node


@pytest.fixture
def spawn(tmp_path: Path) -> Iterator[Callable[..., forked.Child]]:
    """Start `shapegrasp ARGS...` as a real process, forked as `shapegrasp up` forks its
    children (`shapegrasp.cluster.forked`); every one is stopped at teardown."""
    children: list[forked.Child] = []

    def start(*args: str, log_name: str = "child") -> forked.Child:
        name = f"{log_name}-{len(children)}"
        child = forked.start(name, list(args), tmp_path / f"{name}.log")
        children.append(child)
        return child

    yield start
    stop_all(children)


def stop_all(children: list[forked.Child] | list[subprocess.Popen], grace_s: float = 10.0) -> None:
    """SIGTERM every child still running, then SIGKILL whichever outlives `grace_s`."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    for child in children:
        try:
            child.wait(grace_s)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


@pytest.fixture(scope="module")
def box(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5 × 6 × 10 cm box mesh, the object most run tests grasp."""
    path = tmp_path_factory.mktemp("objects") / "box.obj"
    trimesh.creation.box((0.05, 0.06, 0.10)).export(path)
    return path


@pytest.fixture(scope="module")
def box_view(tmp_path_factory: pytest.TempPathFactory) -> RGBDFrame:
    """A 6 × 8 × 12 cm box at yaw 0.3, as the simulated table camera sees it."""
    path = tmp_path_factory.mktemp("seen") / "box.obj"
    trimesh.creation.box((0.06, 0.08, 0.12)).export(path)
    world = SimWorld()
    try:
        world.load_object(path, yaw=0.3)
        return world.capture()
    finally:
        world.close()


SMALL = {
    "arm": "none",
    "max_iters": 3,
    "planner_samples": 30,
    "planner_min_candidates": 30,
    "planner_first_k": 4,
    "planner_robust_trials": 0,
}
"""small settings: a box is held by the hand alone within a few seconds of planning (the
floor of candidates has its own tests in test_planner.py, the arm in test_arm.py, the
choice of the most robust grasp in test_runs.py)"""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """Every service as a real process on one Zenoh network, one cluster per test module."""
    folder = tmp_path_factory.mktemp("cluster")
    cluster = Cluster.on_free_ports(folder / "runs", log_dir=folder / "logs")
    with running(cluster) as (node, _):
        wait_for_services(node, cluster.announced(), 120)
        yield cluster


def answers(api: httpx.Client) -> bool:
    """Whether the API answers `/health`; False while it is not listening yet (its process
    may come up after the services it fronts)."""
    try:
        return api.get("/health").status_code == 200
    except httpx.TransportError:
        return False


@pytest.fixture(scope="module")
def api(cluster: Cluster) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=f"http://127.0.0.1:{cluster.api_port}", timeout=30) as client:
        wait_until(lambda: answers(client), 30, "API")
        yield client


def start_run(api: httpx.Client, body: dict) -> str:
    response = api.post("/runs", json=body)
    assert response.status_code == 202, response.text
    return response.json()["run_id"]


def finished(api: httpx.Client, run_id: str, timeout: float = 300) -> RunStatus:
    def terminal() -> RunStatus | None:
        status = RunStatus.model_validate(api.get(f"/runs/{run_id}").json())
        return status if status.state.terminal else None

    return wait_until(terminal, timeout, f"run {run_id} to end")


def event_messages(api: httpx.Client, run_id: str) -> list[dict]:
    """The events of a finished run, as the API streams them."""
    with api.stream("GET", f"/runs/{run_id}/events") as stream:
        return [json.loads(line[6:]) for line in stream.iter_lines() if line.startswith("data: ")]
