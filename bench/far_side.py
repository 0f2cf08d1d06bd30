"""What the wrist camera's look at an object's far side adds to its completion.

    .venv/bin/python bench/far_side.py [--split validation] [--limit 30]
        [--depth perfect] [--seed 7] [--json runs/bench-far-side.json] [--report docs/results]

Each household object (`--split validation`: the train split, which tuning may look at;
`test`: the held-out split) stands on the simulated table at a random yaw. The table camera
sees it; then the wrist camera looks at its far side as a run does after a failed attempt
(`viewing.far_side_pose`: 0.4 m from its centre, 35° down). On the same segmented clouds:
- table: the learned completion with the table camera (a run's O_0);
- far side: the same with the far-side view as another view (its points, in the hull, and the
  space its camera saw empty);
- hull of both: the convex hull of both views' points.
Prints per object and in the mean the Chamfer distance (mm) and Jaccard similarity of each;
the report's headline row gives the table camera's ("camera") and the far side's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from shapegrasp.evaluation.metrics import shape_metrics
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.schemas import (
    CameraName,
    CaptureRequest,
    CompletionRequest,
    PointCloud,
    SceneRequest,
)
from shapegrasp.schemas.robot import DepthModel
from shapegrasp.services.completion import household
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.infer import Completer
from shapegrasp.services.orchestrator.viewing import far_side_pose
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

SPLITS = {"validation": "train", "test": "test"}
METHODS = ("table", "far side", "hull of both")


def evaluate(path: Path, yaw: float, depth: DepthModel, completer: Completer, seed: int) -> dict:
    """Each method's metrics on one object's table view and far-side view."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=yaw, depth=depth, seed=seed))
        truth = robot.world.ground_truth_mesh()
        frame = robot.capture(CaptureRequest())
        near = segment(frame)
        palm = far_side_pose(near.points.mean(axis=0), np.array(frame.camera_pose.position))
        wrist = robot.capture(CaptureRequest(camera=CameraName.wrist, palm=palm))
        far = segment(wrist)
    finally:
        robot.close()
    table, other = (PointCloud(points=v.points, normals=v.normals) for v in (near, far))
    both = PointCloud(points=np.vstack([near.points, far.points]))
    requests = {
        "table": CompletionRequest(cloud=table, camera=frame.view(), seed=seed),
        "far side": CompletionRequest(
            cloud=table,
            views=[other],
            view_cameras=[wrist.view()],
            camera=frame.view(),
            seed=seed,
        ),
        "hull of both": CompletionRequest(cloud=both, method="convex_hull"),
    }
    row: dict = {"object": path.stem, "yaw": yaw, "points": [len(near.points), len(far.points)]}
    for method, request in requests.items():
        result = complete(request, completer)
        mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
        row[method] = shape_metrics(mesh, truth).model_dump()
    return row


def report(rows: list[dict]) -> tuple[str, dict[str, str]]:
    """The per-object table (markdown) and the headline."""
    head = "| object | " + " | ".join(f"{m} CD mm / JS" for m in METHODS) + " |"
    lines = [head, "|---|" + "---|" * len(METHODS)]
    for row in rows:
        cells = [f"{row[m]['chamfer_mm']:.1f} / {row[m]['jaccard']:.2f}" for m in METHODS]
        lines.append(f"| {row['object']} | " + " | ".join(cells) + " |")
    means = {m: np.mean([r[m]["chamfer_mm"] for r in rows]) for m in METHODS}
    jaccard = {m: np.mean([r[m]["jaccard"] for r in rows]) for m in METHODS}
    cells = [f"**{means[m]:.1f} / {jaccard[m]:.2f}**" for m in METHODS]
    lines.append(f"| **mean of {len(rows)}** | " + " | ".join(cells) + " |")
    headline = {
        "camera CD mm": f"{means['table']:.1f}",
        "far side CD mm": f"{means['far side']:.1f}",
        "camera JS": f"{jaccard['table']:.2f}",
        "far side JS": f"{jaccard['far side']:.2f}",
    }
    return "\n".join(lines), headline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=sorted(SPLITS), default="validation")
    parser.add_argument("--limit", type=int, default=30, help="objects at most")
    parser.add_argument("--depth", type=DepthModel, default=DepthModel.perfect)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--json", type=Path, default=Path("runs/bench-far-side.json"))
    parser.add_argument("--report", type=Path, metavar="DIR", help="write the headline here")
    args = parser.parse_args()
    completer = Completer()
    rng = np.random.default_rng(args.seed)
    names = household.names(SPLITS[args.split])[: args.limit]
    rows = []
    for name in tqdm(names, desc="objects", unit="object"):
        yaw = float(rng.uniform(-np.pi, np.pi))
        path = household.HOUSEHOLD / f"{name}.ply"
        row = evaluate(path, yaw, args.depth, completer, args.seed)
        rows.append(row)
        tqdm.write(
            f"{name:<22}" + "  ".join(f"{m} {row[m]['chamfer_mm']:5.1f} mm" for m in METHODS)
        )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=1))
    tables, headline = report(rows)
    print(tables)
    if args.report:
        command = "python bench/far_side.py " + " ".join(sys.argv[1:])
        name = f"{args.split}-far-side-{args.depth}"
        split = "" if args.split == "test" else f" {args.split}"
        label = f"household{split}, {args.depth} depth, with the far side ({len(rows)} objects)"
        table = {label: headline}
        found = BenchReport(
            area="completion", name=name, rows=table, details=tables, command=command
        )
        print(f"wrote {save(found, args.report)}")


if __name__ == "__main__":
    main()
