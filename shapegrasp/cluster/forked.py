"""Children of `shapegrasp up` forked from one server that has imported every service once.

Each service imports torch, Open3D, PyBullet, SciPy or FastAPI, seconds of CPU apiece, paid
seven times over on the same cores when every child starts its own interpreter. Instead the
supervisor's children come from a multiprocessing fork server that imported all of them once
(`PRELOADED`): a child is a copy-on-write fork that runs `shapegrasp ARGS` at once. The server
runs no Python threads and has opened no Zenoh session, so forking it is safe; it lives as
long as the thread that started it (`forked_lifeline`), so a restarted child forks from it
too. A server that died is started anew by the next `start`, in the caller's thread: the
supervisor's watcher, which therefore outlives every child's stop.

`start` returns a `Child`, which answers as `subprocess.Popen` does (pid, poll, wait, kill,
send_signal, returncode). A child starts in the caller's working directory with the caller's
environment (but for what the server's libraries read when it imported them, such as
OMP_NUM_THREADS), writes its output to its log file when given one, is named after its
service (`ps -o comm`, `top`), and gets SIGTERM when the fork server, and so the supervisor,
dies; a child that has not stopped `ORPHAN_GRACE_S` later writes its threads' stacks to its
log and exits, as the supervisor's own stop would kill it. As in any multiprocessing program,
a script that starts children this way (a `Cluster` in a benchmark) keeps its entry point
under `if __name__ == "__main__":`, since each child imports it again.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import faulthandler
import multiprocessing
import os
import select
import signal
import subprocess
import sys
import threading
import time
from importlib.metadata import entry_points
from pathlib import Path

import psutil

from shapegrasp.platform.runtime import SERVICES

PR_SET_PDEATHSIG = 1
PR_SET_NAME = 15
ORPHAN_GRACE_S = 10.0
"""how long a child whose fork server died may take to stop on its SIGTERM"""

(COMMAND,) = entry_points(group="console_scripts", name="shapegrasp")
"""the installed `shapegrasp` command, which a child runs: found by name, as a shell finds it,
so that this layer below the command line never imports it"""
PRELOADED = [
    "shapegrasp.cluster.forked_lifeline",
    COMMAND.module,
    "shapegrasp.cluster.router",
    "shapegrasp.services.orchestrator.api",
    *(target.split(":")[0] for target in SERVICES.values()),
]
"""every module a child of the supervisor runs, imported once in the fork server (which
swallows an ImportError: `tests/test_forked.py` imports them all)"""

_libc = ctypes.CDLL("libc.so.6", use_errno=True)
_context = multiprocessing.get_context("forkserver")
_context.set_forkserver_preload(PRELOADED)


class Child:
    """A forked child, with the part of `subprocess.Popen`'s interface the supervisor uses."""

    def __init__(self, name: str, process: multiprocessing.process.BaseProcess) -> None:
        self.name = name
        self._process = process

    @property
    def pid(self) -> int:
        return self._process.pid

    @property
    def returncode(self) -> int | None:
        """The exit code, −N for signal N; None while it runs."""
        return self._process.exitcode

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(self.name, timeout or 0.0)
        return self._process.exitcode

    def send_signal(self, signum: int) -> None:
        if self._process.exitcode is None:
            with contextlib.suppress(ProcessLookupError):  # exited, its code not yet told
                os.kill(self._process.pid, signum)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def gone(self) -> bool:
        """Whether the process no longer runs. `poll` says 255 as soon as the fork server
        died, while the child may still be stopping on the SIGTERM that death sent it."""
        try:
            return psutil.Process(self.pid).status() == psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return True


def start(
    name: str, args: list[str], log: Path | None = None, environment: dict[str, str] | None = None
) -> Child:
    """`shapegrasp ARGS` as child `name`, its output appended to `log` (else this terminal),
    with the caller's environment and `environment` on top. A fork server that died is
    started anew first (multiprocessing does that)."""
    process = _context.Process(
        target=_child_main,
        args=(name, args, None if log is None else str(log), os.environ | (environment or {})),
        name=name,
        daemon=False,
    )
    process.start()
    child = Child(name, process)
    _started.append(child)
    return child


_started: list[Child] = []


@atexit.register
def _kill_the_left() -> None:
    """Kill the children still running when this process exits: multiprocessing's own exit
    hook (registered earlier, so run later) would otherwise wait for them for ever."""
    for child in _started:
        child.kill()


def die_with_parent() -> None:
    """Ask the kernel for SIGTERM when this process's parent dies."""
    _libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


def _exit_when_orphaned(parent: int, grace_s: float) -> None:
    """Wait for `parent` to exit, give this process `grace_s` to stop on its SIGTERM, then
    write every thread's stack to stderr (the log) and exit: a stop that hangs is shown, not
    left running."""
    with contextlib.suppress(ProcessLookupError):  # already gone: the grace starts now
        descriptor = os.pidfd_open(parent)
        select.select([descriptor], [], [])
    time.sleep(grace_s)
    print(f"{grace_s:g} s after its fork server died, still running:", file=sys.stderr)
    faulthandler.dump_traceback(all_threads=True)
    os._exit(1)


def _child_main(name: str, args: list[str], log: str | None, environment: dict[str, str]) -> None:
    die_with_parent()
    _libc.prctl(PR_SET_NAME, name.encode()[:15])
    parent = os.getppid()
    if parent == 1:  # the server died before the line above
        os._exit(1)
    os.environ.clear()
    os.environ.update(environment)
    if log is not None:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
        output = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(output, 1)
        os.dup2(output, 2)
        os.close(output)
    threading.Thread(
        target=_exit_when_orphaned, args=(parent, ORPHAN_GRACE_S), name="orphan-watch", daemon=True
    ).start()
    sys.argv = ["shapegrasp", *args]
    sys.exit(COMMAND.load()(args))
