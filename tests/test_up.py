"""`shapegrasp up` as a user runs it: every service listed, Ctrl-C leaves nothing behind."""

import signal

import httpx
import psutil

from shapegrasp.runtime import SERVICES

from .conftest import free_port, wait_until


def test_up_lists_every_service_and_ctrl_c_stops_every_process(spawn, tmp_path):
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

    def services() -> set[str]:
        try:
            workers = httpx.get(f"http://127.0.0.1:{port}/workers", timeout=2).json()["workers"]
        except httpx.TransportError:
            return set()
        return {w["service"] for w in workers if w["info"]}

    wait_until(lambda: services() == set(SERVICES), 30, "every service in /workers")
    children = psutil.Process(up.pid).children(recursive=True)
    assert len(children) == len(SERVICES) + 1  # and the API

    up.send_signal(signal.SIGINT)
    assert up.wait(20) == 0
    _, alive = psutil.wait_procs(children, timeout=5)
    assert alive == []
    summary = (tmp_path / "child-0.log").read_text().splitlines()[-1]
    assert summary == "shapegrasp up: stopped " + ", ".join(f"{s}=0" for s in [*SERVICES, "api"])
