"""`shapegrasp up` as a user runs it: a run posted at once works, every service is listed,
Ctrl-C leaves nothing behind, and whatever process dies is started again."""

import signal
import time

import httpx
import psutil
import pytest

from shapegrasp.app.client import submit
from shapegrasp.platform.runtime import SERVICES
from shapegrasp.schemas import RunRequest, RunStatus, ServiceInfo, Workers

from .conftest import SMALL, answers, free_port, wait_until

pytestmark = pytest.mark.slow(seconds=100)  # every test here runs real service processes


def test_a_run_posted_as_soon_as_the_api_answers_succeeds_and_ctrl_c_stops_every_process(
    spawn, tmp_path, box
):
    port = free_port()
    up = spawn(
        "up",
        "--port",
        str(port),
        "--zenoh",
        f"tcp/127.0.0.1:{free_port()}",
        "--data-dir",
        str(tmp_path / "runs"),
    )

    api = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=api, timeout=2) as client:
        wait_until(lambda: answers(client), 30, "the API to answer")
    body = {"object": str(box), **SMALL}
    run_id = httpx.post(f"{api}/runs", json=body).json()["run_id"]

    def run_state() -> str | None:
        state = httpx.get(f"{api}/runs/{run_id}").json()["state"]
        return state if state in ("succeeded", "failed", "cancelled") else None

    assert wait_until(run_state, 180, "the run to end") == "succeeded"
    assert httpx.get(f"{api}/health").json()["ready"]

    def services() -> set[str]:
        try:
            workers = httpx.get(f"{api}/workers", timeout=2).json()["workers"]
        except httpx.TransportError:
            return set()
        return {w["service"] for w in workers if w["info"]}

    wait_until(lambda: services() == {*SERVICES, "api"}, 30, "every process in /workers")
    children = psutil.Process(up.pid).children(recursive=True)
    named = [*SERVICES, "api"]  # each process named after its service (`ps -o comm`)
    assert sorted(c.name() for c in children if c.name() in named) == sorted(named)
    others = [c for c in children if c.name() not in named]  # they fork from a server
    assert others and all("multiprocessing" in " ".join(c.cmdline()) for c in others)

    up.send_signal(signal.SIGINT)
    assert up.wait(20) == 0
    _, alive = psutil.wait_procs(children, timeout=5)
    assert alive == []
    printed = (tmp_path / "child-0.log").read_text().splitlines()
    assert any(line.startswith("shapegrasp up: ready in ") for line in printed)
    summary = printed[-1]
    assert summary == "shapegrasp up: stopped " + ", ".join(f"{s}=0" for s in [*SERVICES, "api"])


def test_a_supervisor_killed_outright_leaves_no_process_behind(spawn, tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    args = ("--port", str(free_port()), "--zenoh", endpoint, "--data-dir", str(tmp_path / "r"))
    up = spawn("up", *args)

    def started() -> list[psutil.Process]:
        found = psutil.Process(up.pid).children(recursive=True)
        return found if {*SERVICES, "api"} <= {c.name() for c in found} else []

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


def test_each_process_killed_under_up_is_restarted_and_a_run_posted_meanwhile_succeeds(
    spawn, tmp_path, box
):
    port = free_port()
    up = spawn("up", "--port", str(port), "--zenoh", f"tcp/127.0.0.1:{free_port()}",
               "--data-dir", str(tmp_path / "runs"))  # fmt: skip
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5) as api:
        wait_until(lambda: ready(api), 90, "the cluster to be ready")
        rounds = [
            ("completion", "planner", "perception", "robot_bridge", "viewer"),
            ("orchestrator",),
            ("api",),
            ("the fork server",),
        ]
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
    printed = (tmp_path / "child-0.log").read_text()
    assert "shapegrasp: completion exited with -9; restarting in 1 s" in printed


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
