"""Whether a client that posts a run the moment the cluster says it is up ever finds the API
not listening: N cluster starts, each followed at once by one POST /runs, with no retry.

    .venv/bin/python bench/first_post.py [--starts 30]

Each start is a new `shapegrasp up` process, as a user starts it; the POST is sent as soon as
every process's liveliness token is seen (the API declares its own only once its socket
listens), which is what `shapegrasp run` waits for. Prints, per start, the seconds to the
tokens and the POST's status, then how many POSTs found no listener (connection errors).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from shapegrasp.app.demo import DEMO_OBJECT, START_TIMEOUT_S
from shapegrasp.cluster.supervisor import free_port, wait_for_services
from shapegrasp.platform.runtime import SERVICES
from shapegrasp.platform.transport import NetworkConfig, Node


def one_start(folder: Path) -> tuple[float, str]:
    """Seconds until every token is seen, and what the POST sent then got."""
    port, endpoint = free_port(), f"tcp/127.0.0.1:{free_port()}"
    command = [sys.executable, "-m", "shapegrasp", "up", "--port", str(port)]
    command += ["--zenoh", endpoint, "--data-dir", str(folder)]
    up = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with Node(NetworkConfig(connect=[endpoint])) as node:
            started = wait_for_services(node, {*SERVICES, "api"}, START_TIMEOUT_S)
            body = {"object": str(DEMO_OBJECT), "max_iters": 1}
            try:
                answer = httpx.post(f"http://127.0.0.1:{port}/runs", json=body)
            except httpx.ConnectError as error:
                return started, f"connection error: {error}"
            return started, str(answer.status_code)
    finally:
        up.terminate()
        up.wait(30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=30)
    args = parser.parse_args()
    refused = 0
    began = time.perf_counter()
    with tempfile.TemporaryDirectory() as scratch:
        for index in range(args.starts):
            seconds, outcome = one_start(Path(scratch) / str(index))
            refused += outcome.startswith("connection error")
            print(f"start {index + 1:>2}: every token after {seconds:.1f} s, POST {outcome}")
    print(
        f"\n{args.starts} starts in {time.perf_counter() - began:.0f} s: {refused} POSTs found "
        "the API not listening"
    )


if __name__ == "__main__":
    main()
