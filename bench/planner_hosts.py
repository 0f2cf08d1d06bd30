"""Planner throughput with 1, 2 and 4 workers spread over hosts (network namespaces).

    sudo .venv/bin/python bench/planner_hosts.py [--samples 100] [--gripper robotiq_2f85]

A router runs on host 1 and worker k on host k + 1, each in its own namespace with its own
address; this process submits the plans from the root namespace through the router. Every
row prints wall time, candidates simulated per second and the speed-up over one worker
measured in the same run. This machine's cores bound the speed-up, not the hosts.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import trimesh
from planner import meshes

from shapegrasp.cluster.netns import VirtualHosts, unavailable_reason
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import PlanJob, PlannerParams, TriangleMesh
from shapegrasp.services.planner.jobs import plan_on_workers

WORKERS = (1, 2, 4)


def start_in_host(hosts: VirtualHosts, host: int, log: Path, *args: str) -> subprocess.Popen:
    """`shapegrasp ARGS...` inside namespace host `host`, its output appended to `log`."""
    argv = hosts.command(host, [sys.executable, "-m", "shapegrasp", *args])
    with log.open("ab") as output:
        return subprocess.Popen(argv, stdout=output, stderr=subprocess.STDOUT)


def stop(children: list[subprocess.Popen]) -> None:
    """SIGTERM, then SIGKILL whichever is still there after 30 s."""
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    for child in children:
        try:
            child.wait(30)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def joined(router: str, timeout: float = 30.0) -> Node:
    deadline = time.monotonic() + timeout
    while True:
        try:
            return Node(NetworkConfig(mode="client", connect=[router]))
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--gripper", default="robotiq_2f85")
    args = parser.parse_args()
    if reason := unavailable_reason():
        sys.exit(f"planner_hosts: {reason}")
    folder = Path(tempfile.mkdtemp(prefix="bench-planner-hosts-"))
    jobs = {}
    for name, path in meshes(folder).items():
        mesh = trimesh.load(path, process=False)
        jobs[name] = TriangleMesh(vertices=mesh.vertices, faces=mesh.faces)
    with VirtualHosts(1 + max(WORKERS)) as hosts:
        router = f"tcp/{hosts.address(1)}:7447"
        started = [start_in_host(hosts, 1, folder / "router.log", "router", "--listen", router)]
        try:
            measure(
                hosts,
                router,
                jobs,
                args.gripper,
                PlannerParams(samples=args.samples),
                folder,
                started,
            )
        finally:
            stop(started)


def measure(
    hosts: VirtualHosts,
    router: str,
    jobs: dict[str, TriangleMesh],
    gripper: str,
    params: PlannerParams,
    folder: Path,
    started: list[subprocess.Popen],
) -> None:
    """Print a row per mesh and worker count; every process started joins `started`."""
    rates: dict[tuple[str, int], float] = {}
    print(f"{'mesh':<16}{'workers':>8}{'total s':>9}{'simulated':>10}{'per s':>8}{'speed-up':>10}")
    with joined(router) as caller:
        for count in WORKERS:
            workers = [
                start_in_host(
                    hosts,
                    2 + k,
                    folder / f"worker-h{2 + k}.log",
                    "worker",
                    "planner",
                    "--mode",
                    "client",
                    "--connect",
                    router,
                    "--instance-id",
                    f"planner-h{2 + k}",
                    "--data-dir",
                    str(folder),
                )
                for k in range(count)
            ]
            started += workers
            while len(caller.members("planner", 1.0)) < count:
                time.sleep(0.2)
            for name, mesh in jobs.items():
                job = PlanJob(
                    job_id=f"{name.split()[0]}-{count}", gripper=gripper, mesh=mesh, params=params
                )
                result = plan_on_workers(caller, job)
                total = result.timing.total_s
                rates[name, count] = result.candidates_simulated / total
                speedup = rates[name, count] / rates[name, WORKERS[0]]
                print(
                    f"{name:<16}{len(result.chunks_by_worker):>8}{total:>9.1f}"
                    f"{result.candidates_simulated:>10}{rates[name, count]:>8.2f}"
                    f"{speedup:>9.2f}×",
                    flush=True,
                )
            stop(workers)
            while caller.members("planner", 1.0):
                time.sleep(0.2)


if __name__ == "__main__":
    main()
