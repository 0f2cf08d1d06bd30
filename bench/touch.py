"""Whether touch pays: the shape after a run's attempts, and after `explore` touches, against O_0.

    .venv/bin/python bench/touch.py [--objects household-test urdfs-test] [--seeds 1]
        [--explore 3] [--gripper robotiq_2f85] [--depth active_stereo] [--planners 2]
        [--out runs/bench-touch] [--report docs/results]

Starts every service on this host (as `shapegrasp up`) and runs each object with the arm,
R = 3 and `explore` touches after the hold, writing each run's status to OUT/ (an interrupted
bench resumes). Prints per run the Chamfer distance of O_0, of the shape once the attempts are
over (held, or R failed), and after the touches; and the means, their ratios to O_0 and the
median run's ratio: over every run, the runs that held, and the runs whose first attempt
failed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from tqdm import tqdm

from shapegrasp.app.bench import objects_of
from shapegrasp.app.client import follow
from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services, with_planners
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.schemas import RunRequest, RunState, RunStatus
from shapegrasp.schemas.robot import DepthModel


def shapes(status: RunStatus) -> tuple[float, float, float] | None:
    """CD (mm) of O_0, of the last shape of the attempts, and of the last shape of all; None
    for a run without metrics."""
    if status.initial is None or status.initial.metrics is None:
        return None
    start = status.initial.metrics.chamfer_mm
    attempts = [it.metrics.chamfer_mm for it in status.iterations if it.metrics and not it.touch]
    touched = [it.metrics.chamfer_mm for it in status.iterations if it.metrics]
    held = attempts[-1] if attempts else start
    return start, held, touched[-1] if touched else held


def summary(rows: list[tuple[str, RunStatus]]) -> tuple[dict[str, dict[str, str]], str]:
    """The headline rows (every run that succeeded; those that held, and so were touched;
    those whose first attempt failed) and a per-run table, with the runs that failed named."""
    lines = [
        "| run | first attempt | held | touches | O_0 CD mm | after the attempts | "
        "after the touches |",
        "|---|---|---|---|---|---|---|",
    ]
    measured: list[tuple[bool, bool, tuple[float, float, float]]] = []
    failed = []
    for name, status in rows:
        if status.state != RunState.succeeded or (cds := shapes(status)) is None:
            failed.append(f"{name} ({status.state.value}: {status.error})")
            continue
        attempts = [it for it in status.iterations if not it.touch]
        first_failed = not (attempts and attempts[0].grasp_success)
        touches = sum(it.touch and it.grasp is not None for it in status.iterations)
        measured.append((first_failed, bool(status.success), cds))
        first = "failed" if first_failed else "held"
        cells = " | ".join(f"{c:.2f}" for c in cds)
        held = "yes" if status.success else "no"
        lines.append(f"| {name} | {first} | {held} | {touches} | {cells} |")
    if failed:
        lines += ["", "Runs that did not succeed, left out: " + "; ".join(failed)]
    headline = {}
    for label, chosen in (
        ("every run", [c for _, _, c in measured]),
        ("runs that held (and were touched)", [c for _, h, c in measured if h]),
        ("runs whose first attempt failed", [c for f, _, c in measured if f]),
    ):
        if not chosen:
            continue
        start, held, touched = (statistics.mean(c[i] for c in chosen) for i in range(3))
        headline[label] = {
            "runs": str(len(chosen)),
            "O_0 CD mm": f"{start:.2f}",
            "after the attempts CD mm": f"{held:.2f} ({held / start:.2f} × O_0)",
            "after the touches CD mm": f"{touched:.2f} ({touched / start:.2f} × O_0)",
            "median run after the touches": f"{statistics.median(c[2] / c[0] for c in chosen):.2f}"
            " × its O_0",
        }
    return headline, "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["household-test", "urdfs-test"])
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--explore", type=int, default=3)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--depth", type=DepthModel, default=DepthModel.active_stereo)
    parser.add_argument("--planners", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/bench-touch"))
    parser.add_argument("--report", type=Path, help="also write the headline for the docs here")
    args = parser.parse_args()
    out = args.out / f"{Path(args.gripper).stem}-{args.depth.value}-explore{args.explore}"
    out.mkdir(parents=True, exist_ok=True)
    todo = [(path, seed) for path in objects_of(args.objects) for seed in range(args.seeds)]
    rows: list[tuple[str, RunStatus]] = []
    cluster = Cluster.on_free_ports(
        out / "store", log_dir=out / "logs", services=with_planners(args.planners)
    )
    with running(cluster) as (node, _):
        wait_for_services(node, cluster.announced(), 120)
        api = f"http://127.0.0.1:{cluster.api_port}"
        for path, seed in tqdm(todo, unit="run", desc="touch bench", dynamic_ncols=True):
            name = f"{path.stem}-{seed}"
            saved = out / f"{name}.json"
            if saved.is_file():
                status = RunStatus.model_validate_json(saved.read_text())
            else:
                request = RunRequest(
                    object=str(path.resolve()),
                    gripper=args.gripper,
                    max_iters=3,
                    explore=args.explore,
                    seed=seed,
                    object_yaw=0.4 * seed,
                    depth=args.depth,
                )
                status = follow(api, request, progress=False)
                saved.write_text(status.model_dump_json(indent=1))
            rows.append((name, status))
    headline, table = summary(rows)
    print(f"\n{args.gripper} on the arm, {args.depth.value} depth, R = 3, explore {args.explore}")
    print(table)
    for label, row in headline.items():
        print(f"{label}: " + ", ".join(f"{k} {v}" for k, v in row.items()))
    if args.report:
        name = f"{Path(args.gripper).stem.lower()}-{args.depth.value}-explore{args.explore}"
        report = BenchReport(
            area="touch",
            name=name.replace("_", "-"),
            rows={
                f"{args.gripper}, {args.depth.value} depth: {label}": row
                for label, row in headline.items()
            },
            details=table,
            command="python bench/touch.py " + " ".join(sys.argv[1:]),
        )
        print(f"wrote {save(report, args.report)}")


if __name__ == "__main__":
    main()
