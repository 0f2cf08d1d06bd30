"""Children forked from the preloaded server behave as the subprocesses they replace."""

from __future__ import annotations

import importlib
import signal
import subprocess
import sys

import psutil
import pytest

from shapegrasp.cluster import forked

from .conftest import free_port, wait_until


def test_a_child_runs_the_cli_in_the_callers_directory_and_logs_there(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    child = forked.start("schemas", ["schemas", "export", "exported"], tmp_path / "schemas.log")
    assert child.wait(60) == 0 and child.returncode == 0
    assert (tmp_path / "exported" / "RunRequest.schema.json").is_file()  # relative to the caller
    assert "exported" in (tmp_path / "schemas.log").read_text()
    bad = forked.start("bad", ["worker", "no-such-service"], tmp_path / "bad.log")
    assert bad.wait(60) == 2  # argparse's exit code, as the CLI's
    assert "no-such-service" in (tmp_path / "bad.log").read_text()


def test_a_child_is_named_after_its_service_and_dies_by_the_signal_it_is_sent(tmp_path):
    args = ["router", "--listen", f"tcp/127.0.0.1:{free_port()}"]
    child = forked.start("router", args, tmp_path / "router.log")
    log = tmp_path / "router.log"
    wait_until(lambda: log.is_file() and "listening on" in log.read_text(), 30, "listening")
    assert psutil.Process(child.pid).name() == "router"
    with pytest.raises(subprocess.TimeoutExpired):
        child.wait(0.2)
    assert child.poll() is None
    child.send_signal(signal.SIGTERM)
    assert child.wait(30) == 0  # the router stops cleanly on SIGTERM
    child.kill()  # a dead child: nothing happens
    again = forked.start("router", args, log)
    again.kill()
    assert again.wait(30) == -signal.SIGKILL


def test_every_preloaded_module_imports():
    """The fork server swallows an ImportError of a preloaded module: a renamed one would only
    make every start slow again, so this says which."""
    for module in forked.PRELOADED:
        importlib.import_module(module)


ORPHAN = """
import os, signal
from shapegrasp.cluster import forked
if os.fork() == 0:  # the child: deaf to SIGTERM, as a stop that hangs would be
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print(os.getpid(), flush=True)
    forked._exit_when_orphaned(os.getppid(), 0.5)
signal.pause()  # the parent lives until the test kills it
"""


def test_a_child_that_ignores_its_stop_exits_with_its_stacks_once_its_parent_died(tmp_path):
    log = tmp_path / "orphan.log"
    with log.open("w") as output:
        parent = subprocess.Popen(
            [sys.executable, "-c", ORPHAN], stdout=subprocess.PIPE, stderr=output, text=True
        )
        child = psutil.Process(int(parent.stdout.readline()))
        with pytest.raises(psutil.TimeoutExpired):  # it waits while its parent lives
            child.wait(timeout=1.5)
        parent.kill()
        parent.wait(10)
        child.wait(timeout=20)  # raises psutil.TimeoutExpired if it outlived its grace
    printed = log.read_text()
    assert "0.5 s after its fork server died, still running:" in printed
    assert "_exit_when_orphaned" in printed  # the stack of every thread, this one's too
