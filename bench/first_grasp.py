"""Time from `POST /runs` to the first grasp attempt, on held-out objects, default settings.

Starts every service on this host (as `shapegrasp up`), posts one run per object and seed
(at the yaw `shapegrasp bench` gives it) over REST and reads the run's events: the first
grasp attempt is the start of the `grasp` stage of iteration 1. A run whose first attempt
finds no feasible grasp counts as slower than every other in the median. The paper's
pipeline takes about 5 s to complete and 5.6–7 s to plan on a 20-core workstation with a
GPU; the goal is a median under 8 s with active-stereo depth, on 2 cores.

    .venv/bin/python bench/first_grasp.py [--objects household-test urdfs-test] [--seeds 2]
        [--gripper robotiq_2f85] [--depth perfect|active_stereo] [--planners N]
        [--report docs/results]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
from tqdm import tqdm

from shapegrasp.app.bench import OBJECT_SETS, bench_yaw, objects_of
from shapegrasp.app.client import events, submit
from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services, with_planners
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.platform.runtime import host_planners
from shapegrasp.schemas import EventKind, RunRequest
from shapegrasp.schemas.robot import DepthModel

HELD_OUT = ["household-test", "urdfs-test"]
BEFORE_GRASP = ("scene", "capture", "segment", "complete", "metrics", "plan", "check", "verify")
GOAL_S = 8.0


def time_to_first_grasp(api: str, request: RunRequest) -> dict[str, float | None]:
    """Seconds from the POST to the first `grasp` stage (None: no feasible grasp was found),
    and each stage before it. The run is cancelled once its first grasp starts, and followed
    until it ends, so that the next run has the host to itself."""
    with httpx.Client(base_url=api, timeout=30.0) as http:
        posted = time.time()
        run_id = submit(http, request)
        stages: dict[str, float] = {}
        first = None
        for event in events(http, run_id):
            if first is not None:
                continue
            if event.kind is EventKind.stage_ended and event.stage in BEFORE_GRASP:
                stages[event.stage] = stages.get(event.stage, 0.0) + event.duration_s
            if event.kind is EventKind.stage_started and event.stage == "grasp":
                first = event.time - posted
                http.post(f"/runs/{run_id}/cancel")  # the rest of the run is not timed
        return {"first_grasp_s": first, **stages}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--objects",
        nargs="+",
        default=HELD_OUT,
        help=f"mesh or URDF files, or sets: {', '.join(OBJECT_SETS)} (default: the held-out "
        "objects of the grasp benches)",
    )
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--depth", type=DepthModel, default=DepthModel.perfect)
    parser.add_argument(
        "--planners",
        type=int,
        default=host_planners(),
        help="planner worker processes (default: as `shapegrasp up`, one per CPU core)",
    )
    parser.add_argument("--report", type=Path, help="also write the headline for the docs here")
    args = parser.parse_args()
    objects = objects_of(args.objects)
    runs = [(path, seed) for path in objects for seed in range(args.seeds)]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        cluster = Cluster.on_free_ports(
            Path(scratch), log_dir=Path(scratch) / "logs", services=with_planners(args.planners)
        )
        with running(cluster) as (node, _):
            wait_for_services(node, cluster.announced(), 120)
            api = f"http://127.0.0.1:{cluster.api_port}"
            for path, seed in tqdm(runs, desc="first grasps", unit="run"):
                request = RunRequest(
                    object=str(path.resolve()),
                    gripper=args.gripper,
                    max_iters=1,
                    seed=seed,
                    object_yaw=bench_yaw(path, seed),
                    depth=args.depth,
                )
                rows.append((path.stem, seed, time_to_first_grasp(api, request)))
    setting = (
        f"{args.gripper} on the {RunRequest.model_fields['arm'].default}, {args.depth} depth, "
        f"{args.planners} planner workers"
    )
    print(
        f"\nPOST /runs → first grasp attempt, {setting}, default settings (planner samples "
        f"{RunRequest.model_fields['planner_samples'].default}, first_k "
        f"{RunRequest.model_fields['planner_first_k'].default})"
    )
    header = ["object", "seed", "first grasp s", *[f"{s} s" for s in BEFORE_GRASP]]
    lines = [" | ".join(header), " | ".join("---" for _ in header)]
    for name, seed, t in rows:
        first = t["first_grasp_s"]
        cells = [
            name,
            str(seed),
            "no grasp" if first is None else f"{first:.2f}",
            *[f"{t.get(s, 0.0):.2f}" for s in BEFORE_GRASP],
        ]
        lines.append(" | ".join(cells))
    table = "\n".join(f"| {line} |" for line in lines)
    print(table)
    firsts = [t["first_grasp_s"] for _, _, t in rows]
    timed = [f for f in firsts if f is not None]
    median = statistics.median(math.inf if f is None else f for f in firsts)
    within = sum(f <= GOAL_S for f in timed)
    print(
        f"\nmedian {median:.2f} s, worst with a grasp {max(timed, default=math.nan):.2f} s, "
        f"{within} of {len(rows)} runs within {GOAL_S:g} s, {len(rows) - len(timed)} without one"
    )
    if args.report:
        named = args.objects if args.objects == HELD_OUT else [p.stem for p in objects]
        headline = {
            "runs": str(len(rows)),
            "with a grasp": str(len(timed)),
            "median s": f"{median:.2f}",
            f"within {GOAL_S:g} s": f"{within / len(rows):.2f}",
            "worst s": f"{max(timed, default=math.nan):.2f}",
            "median plan s": f"{statistics.median(t.get('plan', 0.0) for _, _, t in rows):.2f}",
            "median verify s": f"{statistics.median(t.get('verify', 0.0) for _, _, t in rows):.2f}",
        }
        report = BenchReport(
            area="speed",
            name=f"first-grasp-{args.gripper}-{args.depth}-{'-'.join(named)}".replace(
                "_", "-"
            ).lower(),
            rows={f"{setting}, {' + '.join(named)} × {args.seeds} seeds": headline},
            details=table,
            command="python bench/first_grasp.py " + " ".join(sys.argv[1:]),
        )
        print(f"wrote {save(report, args.report)}")


if __name__ == "__main__":
    main()
