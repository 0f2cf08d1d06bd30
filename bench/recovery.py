"""How soon `shapegrasp up` takes runs again after its processes are killed, one kind at a time.

    .venv/bin/python bench/recovery.py [--repeats 1]

Starts `shapegrasp up` as a user does, then, once it is ready, SIGKILLs in turn: the five
services a run needs apart from the orchestrator (completion, planner, perception,
robot_bridge) with the viewer, the orchestrator, the API, and the fork server every process
is forked from. After each kill it posts a small run at once (the client waits for an API
that takes no connection) and prints the seconds from the kill until `GET /health` is ready
again and until the run has succeeded.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import httpx
import psutil

from shapegrasp.app.client import submit
from shapegrasp.app.demo import DEMO_OBJECT
from shapegrasp.cluster.supervisor import free_port
from shapegrasp.schemas import RunRequest, RunStatus, Workers

ROUNDS = {
    "services": ("completion", "planner", "perception", "robot_bridge", "viewer"),
    "orchestrator": ("orchestrator",),
    "api": ("api",),
    "fork server": (),
}
RUN = {
    "max_iters": 2,
    "planner_samples": 30,
    "planner_min_candidates": 30,
    "planner_robust_trials": 0,
}


def pids(api: httpx.Client) -> dict[str, int]:
    workers = Workers.model_validate(api.get("/workers").json()).workers
    return {w.service: w.info.pid for w in workers if w.info}


def until(predicate: Callable[[], bool], timeout: float = 300.0) -> float:
    """Seconds until `predicate()` holds (it may fail while the API is down)."""
    began = time.monotonic()
    while time.monotonic() - began < timeout:
        with contextlib.suppress(httpx.TransportError):  # the API is down meanwhile
            if predicate():
                return time.monotonic() - began
        time.sleep(0.1)
    raise TimeoutError(f"not within {timeout:g} s")


def ready(api: httpx.Client) -> bool:
    return api.get("/health").json()["ready"] and len(pids(api)) == 7


def one_round(
    api: httpx.Client, up: subprocess.Popen, victims: tuple[str, ...]
) -> tuple[float, float]:
    """Seconds from the kill to ready, and to the run posted after it having succeeded. No
    victims: the fork server, and with it every process."""
    before = pids(api)
    children = psutil.Process(up.pid).children()
    (server,) = [c for c in children if "forkserver" in " ".join(c.cmdline())]
    doomed = [psutil.Process(before[v]) for v in victims] if victims else [server]
    killed = time.monotonic()
    for process in doomed:
        process.kill()
    if not victims:
        doomed += [psutil.Process(pid) for pid in before.values()]
    psutil.wait_procs(doomed, 30)  # the outage has begun
    run_id = submit(api, RunRequest.model_validate({"object": str(DEMO_OBJECT), **RUN}))
    until(lambda: ready(api))
    to_ready = time.monotonic() - killed

    def succeeded() -> bool:
        status = RunStatus.model_validate(api.get(f"/runs/{run_id}").json())
        if status.state.terminal and status.state != "succeeded":
            raise RuntimeError(
                f"the run after killing {victims or 'the fork server'}: {status.error}"
            )
        return status.state == "succeeded"

    until(succeeded)
    return to_ready, time.monotonic() - killed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="rounds of every kind of kill")
    args = parser.parse_args()
    port = free_port()
    with tempfile.TemporaryDirectory() as scratch:
        endpoint, runs = f"tcp/127.0.0.1:{free_port()}", str(Path(scratch) / "runs")
        command = [sys.executable, "-m", "shapegrasp", "up", "--port", str(port)]
        command += ["--zenoh", endpoint, "--data-dir", runs]
        with open(Path(scratch) / "up.log", "wb") as log:
            up = subprocess.Popen(command, stdout=log, stderr=log)
        try:
            with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5) as api:
                print(f"ready {until(lambda: ready(api)):.1f} s after start")
                found: dict[str, list[tuple[float, float]]] = {name: [] for name in ROUNDS}
                for _ in range(args.repeats):
                    for name, victims in ROUNDS.items():
                        found[name].append(one_round(api, up, victims))
                        to_ready, to_run = found[name][-1]
                        print(
                            f"killed {name}: ready after {to_ready:.1f} s, run held {to_run:.1f} s"
                        )
        finally:
            up.terminate()
            up.wait(30)
    print("\n| killed | ready again s (median) | run held s (median) |\n|---|---|---|")
    for name, times in found.items():
        to_ready, to_run = (statistics.median(column) for column in zip(*times, strict=True))
        print(f"| {name} | {to_ready:.1f} | {to_run:.1f} |")


if __name__ == "__main__":
    main()
