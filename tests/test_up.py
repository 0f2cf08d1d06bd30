"""`shapegrasp up` as a user runs it: a run posted at once works, every service is listed,
whatever process dies is started again, and Ctrl-C or a killed supervisor leaves nothing
behind."""

import signal
import time

import httpx
import psutil
import pytest

from shapegrasp.app.client import submit
from shapegrasp.cluster.supervisor import Cluster, with_planners
from shapegrasp.platform.runtime import SERVICES, host_planners
from shapegrasp.schemas import RunRequest, RunStatus, ServiceInfo, Workers

from .conftest import SMALL, answers, free_port, wait_until

pytestmark = pytest.mark.slow(seconds=60)  # every test here runs real service processes


def test_a_supervisor_killed_outright_leaves_no_process_behind(spawn, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = ("--port", str(free_port()), "--zenoh", endpoint, "--data-dir", str(tmp_path / "r"))
    up = spawn("up", *args)

    by_default = Cluster(tmp_path, endpoint, services=with_planners(host_planners()))
    expected = set(by_default.commands())  # a planner worker per core: planner-1, planner-2, …

    def started() -> list[psutil.Process]:
        found = psutil.Process(up.pid).children(recursive=True)
        return found if expected <= {c.name() for c in found} else []

    children = wait_until(started, 60, "every service's process")
    up.kill()  # no SIGTERM, no chance to stop its children
    _, alive = psutil.wait_procs(children, timeout=20)
    assert alive == [], [(c.pid, c.name()) for c in alive]


QUICK = {
    "max_iters": 2,
    "planner_samples": 30,
    "planner_min_candidates": 30,
    "planner_first_k": 4,
    "planner_robust_trials": 0,
}
"""a run that holds the box within seconds: the kills are under test, not the grasp"""
RECOVERY_S = 60.0
"""a bound for a loaded machine; bench/recovery.py measures the seconds to ready"""


def test_up_serves_a_run_posted_at_once_restarts_each_process_killed_and_stops_on_ctrl_c(
    spawn, tmp_path, box
):
    """A run posted as soon as the API answers succeeds; every process killed (each service
    and the API, then the fork server they come from) is started again, and a run posted
    during the outage succeeds; Ctrl-C then stops every process."""
    port = free_port()
    up = spawn("up", "--port", str(port), "--zenoh", f"tcp/127.0.0.1:{free_port()}",
               "--data-dir", str(tmp_path / "runs"), "--planners", "1")  # fmt: skip
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5) as api:
        wait_until(lambda: answers(api), 30, "the API to answer")
        first = submit(api, RunRequest.model_validate({"object": str(box), **SMALL}))
        status = wait_until(lambda: ended(api, first), 180, "the run posted at once")
        assert status.state == "succeeded", status.error
        wait_until(lambda: ready(api), 30, "every process in /workers")
        children = psutil.Process(up.pid).children(recursive=True)
        named = [*SERVICES, "api"]  # each process named after its service (`ps -o comm`)
        assert sorted(c.name() for c in children if c.name() in named) == sorted(named)
        others = [c for c in children if c.name() not in named]  # they fork from a server
        assert others and all("multiprocessing" in " ".join(c.cmdline()) for c in others)
        rounds = [(*SERVICES, "api"), ("the fork server",)]  # each process, then their server
        for victims in rounds:
            before, server = pids(api), fork_server(up.pid)
            doomed = [
                psutil.Process(server.pid if victim == "the fork server" else before[victim])
                for victim in victims
            ]
            for process in doomed:
                process.kill()
            killed = time.monotonic()
            if victims == ("the fork server",):  # every process dies with it
                doomed += [psutil.Process(pid) for pid in before.values()]
            psutil.wait_procs(doomed, timeout=RECOVERY_S)  # the outage has begun
            run_id = submit(api, RunRequest.model_validate({"object": str(box), **QUICK}))
            wait_until(lambda: ready(api), 60, f"ready again after killing {victims}")
            assert time.monotonic() - killed <= RECOVERY_S, f"{victims}: ready only after that"
            status = wait_until(lambda r=run_id: ended(api, r), 180, f"the run after {victims}")
            assert status.state == "succeeded", (victims, status.error)
            after = infos(api)
            for name in set(before) if victims == ("the fork server",) else victims:
                assert after[name].pid != before[name], f"{name} was not restarted"
                assert after[name].restarts >= 1 and after[name].last_exit_code is not None
        assert fork_server(up.pid).pid != server.pid, "no new fork server"
    children = psutil.Process(up.pid).children(recursive=True)
    up.send_signal(signal.SIGINT)
    assert up.wait(20) == 0
    _, alive = psutil.wait_procs(children, timeout=5)
    assert alive == []
    printed = (tmp_path / "child-0.log").read_text().splitlines()
    assert any(line.startswith("shapegrasp up: ready in ") for line in printed)
    assert "shapegrasp: completion exited with -9; restarting in 1 s" in printed
    [summary] = [line for line in printed if line.startswith("shapegrasp up: stopped")]
    assert summary == "shapegrasp up: stopped " + ", ".join(f"{s}=0" for s in [*SERVICES, "api"])


def ready(api: httpx.Client) -> bool:
    try:
        return api.get("/health").json()["ready"] and len(infos(api)) == len(SERVICES) + 1
    except httpx.TransportError:
        return False


def infos(api: httpx.Client) -> dict[str, ServiceInfo]:
    """Each process's info (services and the API) by service name."""
    workers = Workers.model_validate(api.get("/workers").json()).workers
    return {w.service: w.info for w in workers if w.info is not None}


def pids(api: httpx.Client) -> dict[str, int]:
    return {name: info.pid for name, info in infos(api).items()}


def fork_server(supervisor: int) -> psutil.Process:
    (server,) = [
        child
        for child in psutil.Process(supervisor).children()
        if "multiprocessing.forkserver" in " ".join(child.cmdline())
    ]
    return server


def ended(api: httpx.Client, run_id: str) -> RunStatus | None:
    try:
        status = RunStatus.model_validate(api.get(f"/runs/{run_id}").json())
    except httpx.TransportError:
        return None
    return status if status.state.terminal else None
