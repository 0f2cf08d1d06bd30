"""Time from `shapegrasp up` to a cluster that takes runs: each service's first liveliness,
the API's first answer, and the moment `GET /health` says ready.

    .venv/bin/python bench/startup.py [--repeats 3] [--report docs/results]

Every start is a new `shapegrasp up` process, as a user starts it, so each pays for its fork
server's imports (`shapegrasp.cluster.forked`). The first start is cold for this process tree
(files not in the page cache yet when the machine is fresh); the repeats are warm. Prints one
row per start, the median of the warm ones, and the CPU seconds the whole process tree used.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import psutil

from shapegrasp.cluster.supervisor import free_port
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.platform.runtime import SERVICES
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import Health


def one_start(folder: Path) -> dict[str, float]:
    """Seconds from `shapegrasp up`'s start to each milestone, and `cpu_s`: the CPU time of
    the supervisor and its children until ready."""
    port, endpoint = free_port(), f"tcp/127.0.0.1:{free_port()}"
    command = [sys.executable, "-m", "shapegrasp", "up", "--port", str(port), "--zenoh", endpoint]
    command += ["--data-dir", str(folder / "runs")]
    seen: dict[str, float] = {}
    began = time.monotonic()
    folder.mkdir(parents=True)
    with open(folder / "up.log", "wb") as log:
        up = subprocess.Popen(command, stdout=log, stderr=log)
    try:
        with Node(NetworkConfig(connect=[endpoint])) as node:
            while "ready" not in seen and time.monotonic() - began < 120:
                with contextlib.suppress(httpx.HTTPError):  # the API is not listening yet
                    answer = httpx.get(f"http://127.0.0.1:{port}/health", timeout=1.0)
                    health = Health.model_validate_json(answer.content)
                    seen.setdefault("api", time.monotonic() - began)
                    if health.ready:
                        seen["ready"] = time.monotonic() - began
                for service, _ in node.members(timeout=0.2):
                    seen.setdefault(service, time.monotonic() - began)
                time.sleep(0.05)
            tree = [psutil.Process(up.pid), *psutil.Process(up.pid).children(recursive=True)]
            seen["cpu_s"] = sum(p.cpu_times().user + p.cpu_times().system for p in tree)
    finally:
        up.terminate()
        up.wait(30)
    return seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="warm starts after the cold one")
    parser.add_argument("--report", type=Path, metavar="DIR", help="write the table here too")
    args = parser.parse_args()
    columns = [*SERVICES, "api", "ready", "cpu_s"]
    print("| start | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    rows, table = [], {}
    with tempfile.TemporaryDirectory() as scratch:
        for i in range(args.repeats + 1):
            seen = one_start(Path(scratch) / str(i))
            rows.append(seen)
            label = "cold" if i == 0 else f"warm {i}"
            table[label] = {c: f"{seen[c]:.1f}" if c in seen else "–" for c in columns}
            print(f"| {label} | " + " | ".join(table[label].values()) + " |", flush=True)
    warm = [r["ready"] for r in rows[1:] if "ready" in r]
    cold = rows[0].get("ready")
    print(f"\ncold start to ready: {cold:.1f} s" if cold else "\ncold start: never ready")
    if warm:
        print(f"warm start to ready (median of {len(warm)}): {statistics.median(warm):.1f} s")
    if args.report:
        command = "python bench/startup.py " + " ".join(sys.argv[1:])
        found = BenchReport(area="startup", name="up", rows=table, command=command)
        print(f"wrote {save(found, args.report)}")


if __name__ == "__main__":
    main()
