"""Several hosts for real: network namespaces with their own addresses, a router on one."""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import trimesh

from shapegrasp.cluster.netns import VirtualHosts, unavailable_reason
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import PlanJob, PlannerParams, TriangleMesh
from shapegrasp.services.planner.jobs import plan_on_workers

from .conftest import stop_all, wait_until

reason = unavailable_reason()
pytestmark = pytest.mark.skipif(reason is not None, reason=reason or "")

PORT = 7447


@pytest.fixture
def hosts() -> Iterator[VirtualHosts]:
    with VirtualHosts(3) as made:
        yield made


@pytest.fixture
def on_host(hosts: VirtualHosts, tmp_path: Path) -> Iterator[Callable[..., subprocess.Popen]]:
    """Start `shapegrasp ARGS...` inside a host; every process is stopped at teardown."""
    children: list[subprocess.Popen] = []

    def start(host: int, *args: str) -> subprocess.Popen:
        log = open(tmp_path / f"h{host}-{len(children)}.log", "wb")  # noqa: SIM115
        argv = hosts.command(host, [sys.executable, "-m", "shapegrasp", *args])
        children.append(subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT))
        return children[-1]

    yield start
    stop_all(children)


def test_a_plan_is_shared_by_planner_workers_on_two_hosts_through_a_router_on_a_third(
    hosts: VirtualHosts, on_host: Callable[..., subprocess.Popen], tmp_path: Path
) -> None:
    router = f"tcp/{hosts.address(1)}:{PORT}"
    on_host(1, "router", "--listen", router)
    for host in (2, 3):
        on_host(
            host,
            "worker",
            "planner",
            "--mode",
            "client",
            "--connect",
            router,
            "--instance-id",
            f"planner-h{host}",
            "--data-dir",
            str(tmp_path),
        )

    def joined() -> Node | None:
        try:
            return Node(NetworkConfig(mode="client", connect=[router]))
        except Exception:
            return None

    with wait_until(joined, 30, "the router in host 1") as caller:
        wait_until(lambda: len(caller.members("planner", 1.0)) == 2, 60, "both workers")
        box = trimesh.creation.box((0.05, 0.06, 0.10))
        job = PlanJob(
            job_id="two-hosts",
            gripper="robotiq_2f85",
            chunk_size=2,
            mesh=TriangleMesh(vertices=box.vertices, faces=box.faces),
            params=PlannerParams(samples=24, seed=1),
        )
        result = plan_on_workers(caller, job)
    assert result.complete
    assert set(result.chunks_by_worker) == {"planner-h2", "planner-h3"}
    assert {g.worker for g in result.grasps} == {"planner-h2", "planner-h3"}
    chunks = math.ceil(result.candidates_simulated / job.chunk_size)
    done = sorted(c for ids in result.chunks_by_worker.values() for c in ids)
    assert done == list(range(chunks)), "every chunk done exactly once"
