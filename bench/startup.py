"""Time from `shapegrasp up` to a cluster that takes runs: each service's first liveliness,
the API's first answer, and the moment `GET /health` says ready.

    .venv/bin/python bench/startup.py [--repeats 3]

The first start is cold for this process tree (files not in the page cache yet when the
machine is fresh); the repeats are warm. Prints one row per start and the median of the
warm ones.
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import tempfile
import time
from pathlib import Path

import httpx

from shapegrasp.runtime import SERVICES
from shapegrasp.schemas import Health
from shapegrasp.supervisor import Cluster, running


def one_start(folder: Path) -> dict[str, float]:
    """Seconds from the first child's start to each milestone."""
    cluster = Cluster.on_free_ports(folder / "runs", log_dir=folder / "logs")
    seen: dict[str, float] = {}
    began = time.monotonic()
    with running(cluster) as (node, _):
        base = f"http://127.0.0.1:{cluster.api_port}"
        while "ready" not in seen and time.monotonic() - began < 120:
            with contextlib.suppress(httpx.HTTPError):  # the API is not listening yet
                health = Health.model_validate_json(
                    httpx.get(f"{base}/health", timeout=1.0).content
                )
                seen.setdefault("api", time.monotonic() - began)
                if health.ready:
                    seen["ready"] = time.monotonic() - began
            for service, _ in node.members(timeout=0.2):
                seen.setdefault(service, time.monotonic() - began)
            time.sleep(0.05)
    return seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="warm starts after the cold one")
    args = parser.parse_args()
    columns = [*SERVICES, "api", "ready"]
    print("| start | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for i in range(args.repeats + 1):
            seen = one_start(Path(scratch) / str(i))
            rows.append(seen)
            label = "cold" if i == 0 else f"warm {i}"
            cells = [f"{seen[c]:.1f}" if c in seen else "–" for c in columns]
            print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    warm = [r["ready"] for r in rows[1:] if "ready" in r]
    cold = rows[0].get("ready")
    print(f"\ncold start to ready: {cold:.1f} s" if cold else "\ncold start: never ready")
    if warm:
        print(f"warm start to ready (median of {len(warm)}): {statistics.median(warm):.1f} s")


if __name__ == "__main__":
    main()
