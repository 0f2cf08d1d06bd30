"""Shared fixtures: free ports, real child processes that are always cleaned up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import trimesh

from shapegrasp.supervisor import free_port
from shapegrasp.transport import NetworkConfig, Node

__all__ = ["free_port", "wait_until"]


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Tests (and the processes they start) cache convex decompositions in a fresh folder."""
    os.environ["SHAPEGRASP_CACHE"] = str(tmp_path_factory.mktemp("cache"))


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
def spawn(tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start `shapegrasp ARGS...` as a real process; every one is stopped at teardown."""
    children: list[subprocess.Popen] = []

    def start(*args: str, log_name: str = "child") -> subprocess.Popen:
        log = open(tmp_path / f"{log_name}-{len(children)}.log", "wb")  # noqa: SIM115
        child = subprocess.Popen(
            [sys.executable, "-m", "shapegrasp", *args], stdout=log, stderr=subprocess.STDOUT
        )
        children.append(child)
        return child

    yield start
    stop_all(children)


def stop_all(children: list[subprocess.Popen], grace_s: float = 10.0) -> None:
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
