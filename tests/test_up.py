"""`shapegrasp up` as a user runs it: a run posted at once works, every service is listed,
Ctrl-C leaves nothing behind."""

import signal

import httpx
import psutil
import pytest

from shapegrasp.platform.runtime import SERVICES

from .conftest import SMALL, answers, free_port, wait_until

pytestmark = pytest.mark.slow  # every test here runs real service processes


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

    wait_until(lambda: services() == set(SERVICES), 30, "every service in /workers")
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
