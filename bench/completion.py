"""Shape completion on objects the prior never saw, one simulated table-camera view each.

    .venv/bin/python bench/completion.py [--sets household procedural urdfs]
        [--depth perfect active_stereo] [--split test] [--limit N] [--cli N] [--json OUT]
        [--report docs/results]

Sets (`--split test`, the default; never trained or tuned on):
- household: the household test split (household.py's rule), as each object lies;
- procedural: procedural shapes of a seed training never used;
- urdfs: pybullet_data random_urdfs 900–999.
`--split validation` gives the sets tuning may look at instead: the household train split,
procedural shapes of another seed, random_urdfs 800–899.

Each object stands on the simulated table at a random yaw and is seen by the table camera with
perfect depth and with the active-stereo model (shapegrasp/sim/depth_model.py). On the same
segmented cloud:
- hull: the convex hull of the observed points and their table projection (the baseline);
- prior: the learned completion from the points alone;
- viewpoint: the learned completion from the bare cloud, bounded by the space before it as
  seen from the viewpoint its normals imply (`shapegrasp complete --cloud` without a camera);
- camera: the learned completion with the camera that saw them (`shapegrasp complete --camera`).
Prints per object and per set the Chamfer distance and Jaccard similarity, the evidence-fit
figures (observed points within 2 mm of the mesh; the camera's seen-empty samples inside it)
and the median completion time, then times `shapegrasp complete --camera` on --cli views, one
process each, and writes every row to --json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d as o3d
import trimesh
from tqdm import tqdm

from shapegrasp.evaluation.metrics import shape_metrics
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.geometry.camera_file import write_camera
from shapegrasp.geometry.files import write_cloud
from shapegrasp.geometry.raycast import occupied, raycasting_scene
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    CaptureRequest,
    CompletionRequest,
    PointCloud,
    RGBDFrame,
    SceneRequest,
)
from shapegrasp.schemas.robot import DepthModel
from shapegrasp.services.completion import household
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.dataset import shape_mesh, upright_mesh, urdf_mesh
from shapegrasp.services.completion.infer import Completer
from shapegrasp.services.completion.shapes import random_shape
from shapegrasp.services.completion.viewpoint import implied_viewpoint
from shapegrasp.services.perception.deproject import deproject
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

METHODS = ("hull", "prior", "viewpoint", "camera")
SETS = ("household", "procedural", "urdfs")
QUALITIES = ("chamfer_mm", "jaccard", "hausdorff_mm")
FIT_RADIUS = 0.002
SEEN_EMPTY_GAP = 0.006
"""Seen-empty samples stop this far before the observed depth (the depth noise), m."""
SPLITS = {
    "test": {"procedural_seed": 100, "urdfs": range(900, 1000), "household": "test"},
    "validation": {"procedural_seed": 200, "urdfs": range(800, 900), "household": "train"},
}


def objects(name: str, split: str, limit: int, folder: Path) -> list[Path]:
    """Mesh files of one set, at most `limit`."""
    spec = SPLITS[split]
    rng = np.random.default_rng(spec["procedural_seed"])
    paths = []
    if name == "household":
        for item in household.names(spec["household"])[:limit]:
            paths.append(folder / f"{item}.ply")
            household.mesh(item).export(paths[-1])
    elif name == "procedural":
        for index in range(limit):
            shape = random_shape(rng, index)
            paths.append(folder / f"{shape.name}.obj")
            shape_mesh(shape).export(paths[-1])
    else:
        found = [i for i in spec["urdfs"] if urdf_mesh(i) is not None]
        for index in rng.choice(found, size=min(limit, len(found)), replace=False):
            paths.append(folder / f"urdf-{index:03d}.obj")
            upright_mesh(urdf_mesh(int(index)), rng.uniform(0.08, 0.22)).export(paths[-1])
    return paths


def seen_empty(
    frame: RGBDFrame, around: np.ndarray, rng: np.random.Generator, count: int = 4000
) -> np.ndarray:
    """Points the camera saw empty near the object: on pixel rays with a return, before it.

    Drawn from the whole depth image, independently of the completion's own free-space field,
    within the object's bounding box grown by 3 cm and above the table.
    """
    world = deproject(frame.depth, frame.intrinsics, frame.camera_pose).reshape(-1, 3)
    hit = np.isfinite(world).all(axis=1)
    eye = np.array(frame.camera_pose.position)
    ends = world[hit]
    lengths = np.linalg.norm(ends - eye, axis=1)
    t = rng.uniform(0.0, 1.0, (len(ends), 4)) * ((lengths - SEEN_EMPTY_GAP) / lengths)[:, None]
    points = (eye + t[..., None] * (ends - eye)[:, None, :]).reshape(-1, 3)
    low, high = around.min(axis=0) - 0.03, around.max(axis=0) + 0.03
    low[2] = max(low[2], 0.003)
    near = points[np.all((points >= low) & (points <= high), axis=1)]
    return near[rng.choice(len(near), min(count, len(near)), replace=False)]


def evidence_fit(mesh: trimesh.Trimesh, observed: np.ndarray, empty: np.ndarray) -> dict:
    scene = raycasting_scene(mesh)
    distance = scene.compute_distance(o3d.core.Tensor(observed.astype(np.float32))).numpy()
    return {
        "observed_within_2mm": float(np.mean(distance <= FIT_RADIUS)),
        "seen_empty_inside": float(np.mean(occupied(scene, empty))) if len(empty) else 0.0,
    }


def evaluate(
    path: Path, depth: DepthModel, yaw: float, completer: Completer, seed: int, views: Path
) -> dict:
    """One view of one object: every method's metrics; the view's cloud and camera are
    written to `views` as `shapegrasp complete` reads them."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=yaw, depth=depth, seed=seed))
        truth = robot.world.ground_truth_mesh()
        frame = robot.capture(CaptureRequest())
        seen = segment(frame)
        cloud = PointCloud(points=seen.points, normals=seen.normals)
        stem = views / f"{path.stem}-{depth}"
        write_cloud(cloud, stem.with_suffix(".ply"))
        write_camera(frame.view(), stem.with_suffix(".json"))
        empty = seen_empty(frame, seen.points, np.random.default_rng(seed))
        requests = {
            "hull": CompletionRequest(cloud=cloud, method="convex_hull"),
            "prior": CompletionRequest(cloud=cloud, seed=seed),
            "viewpoint": CompletionRequest(
                cloud=cloud,
                viewpoint=tuple(implied_viewpoint(seen.points, seen.normals)),
                seed=seed,
            ),
            "camera": CompletionRequest(cloud=cloud, camera=frame.view(), seed=seed),
        }
        row = {
            "object": path.stem,
            "depth": str(depth),
            "yaw": yaw,
            "points": len(seen.points),
            "truth_fit": evidence_fit(truth, seen.points, empty),
        }
        for method, request in requests.items():
            try:
                result = complete(request, completer)
            except InvalidRequest as error:  # e.g. a view too flat for any hull
                return row | {"error": f"{method}: {error}"}
            mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
            row[method] = (
                shape_metrics(mesh, truth).model_dump()
                | evidence_fit(mesh, seen.points, empty)
                | {
                    "watertight": result.watertight,
                    "warnings": result.warnings,
                    "timing": result.timing.model_dump(),
                }
            )
        return row
    finally:
        robot.close()


def report(rows: list[dict]) -> tuple[str, dict[str, dict[str, str]]]:
    """The table per set and depth model as Markdown, with what was left out and the
    completion time; and the headline rows."""
    header = [
        "set", "depth", "n", *(f"{m} {q}" for m in METHODS for q in ("CD mm", "JS", "HD mm")),
        "fit 2 mm", "truth", "empty in", "closed",
    ]  # fmt: skip
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    headline = {}
    for name in SETS:
        for depth in DepthModel:
            group = [
                r
                for r in rows
                if r["set"] == name and r["depth"] == str(depth) and "error" not in r
            ]
            if not group:
                continue
            means = {
                (method, metric): np.mean([r[method][metric] for r in group])
                for method in METHODS
                for metric in QUALITIES
            }
            fit = np.mean([r["camera"]["observed_within_2mm"] for r in group])
            truth = np.mean([r["truth_fit"]["observed_within_2mm"] for r in group])
            inside = np.mean([r["camera"]["seen_empty_inside"] for r in group])
            closed = sum(r["camera"]["watertight"] and not r["camera"]["warnings"] for r in group)
            cells = [
                f"{means[m, q]:.3f}" if q == "jaccard" else f"{means[m, q]:.1f}"
                for m in METHODS
                for q in QUALITIES
            ]
            lines.append(
                f"| {name} | {depth} | {len(group)} | "
                + " | ".join(cells)
                + f" | {fit:.1%} | {truth:.1%} | {inside:.2%} | {closed}/{len(group)} |"
            )
            headline[f"{name}, {depth} depth ({len(group)} objects)"] = {
                **{f"{m} CD mm": f"{means[m, 'chamfer_mm']:.1f}" for m in METHODS},
                **{f"{m} JS": f"{means[m, 'jaccard']:.2f}" for m in METHODS},
                **{f"{m} HD mm": f"{means[m, 'hausdorff_mm']:.1f}" for m in ("hull", "viewpoint")},
            }
    lines += [
        "",
        *(
            f"- left out of every mean: {r['set']} {r['object']} {r['depth']}: {r['error']}"
            for r in rows
            if "error" in r
        ),
    ]
    times = [r["camera"]["timing"]["total_s"] for r in rows if "error" not in r]
    lines += [
        f"Camera completion time: median {np.median(times):.2f} s, max {np.max(times):.2f} s "
        f"over {len(times)} views. fit 2 mm: observed points within 2 mm of the camera "
        "completion; truth: of the true surface (the depth noise's floor); empty in: seen-empty "
        "samples inside the mesh.",
    ]
    return "\n".join(lines) + "\n", headline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", nargs="+", choices=SETS, default=list(SETS))
    parser.add_argument("--depth", nargs="+", type=DepthModel, default=list(DepthModel))
    parser.add_argument("--split", choices=sorted(SPLITS), default="test")
    parser.add_argument("--limit", type=int, default=15, help="objects per set at most")
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--weights", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=Path("runs/bench-completion.json"))
    parser.add_argument(
        "--cli", type=int, default=10, help="views also timed through `shapegrasp complete`"
    )
    parser.add_argument("--report", type=Path, metavar="DIR", help="write the headline here")
    args = parser.parse_args()
    completer = Completer(args.weights) if args.weights else Completer()
    folder = Path(tempfile.mkdtemp(prefix="completion-bench-"))
    (folder / "views").mkdir()
    rng = np.random.default_rng(args.seed)
    views = [
        (name, path, float(rng.uniform(-np.pi, np.pi)))
        for name in args.sets
        for path in objects(name, args.split, args.limit, folder)
    ]
    rows = []
    bar = tqdm(total=len(views) * len(args.depth), desc="views", unit="view")
    for name, path, yaw in views:
        for depth in args.depth:
            rows.append(
                {"set": name} | evaluate(path, depth, yaw, completer, args.seed, folder / "views")
            )
            row = rows[-1]
            if "error" in row:
                bar.write(f"{name:<11}{path.stem:<22}{depth!s:<14}left out: {row['error']}")
                bar.update()
                continue
            bar.write(
                f"{name:<11}{path.stem:<22}{depth!s:<14}"
                f"hull {row['hull']['chamfer_mm']:5.1f} mm {row['hull']['jaccard']:.2f}  "
                f"viewpoint {row['viewpoint']['chamfer_mm']:5.1f} mm "
                f"{row['viewpoint']['jaccard']:.2f}  "
                f"camera {row['camera']['chamfer_mm']:5.1f} mm {row['camera']['jaccard']:.2f}"
                f"  fit {row['camera']['observed_within_2mm']:.0%}"
                f"  empty in {row['camera']['seen_empty_inside']:.1%}"
            )
            bar.update()
    bar.close()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=1))
    tables, headline = report(rows)
    print(tables)
    if args.report:
        command = "python bench/completion.py " + " ".join(sys.argv[1:])
        found = BenchReport(
            area="completion", name=args.split, rows=headline, details=tables, command=command
        )
        print(f"wrote {save(found, args.report)}")
    if args.cli:
        command_line_times(folder / "views", args.cli)
    print(f"per-view rows: {args.json}")


def command_line_times(folder: Path, count: int) -> None:
    """`shapegrasp complete --cloud --camera` on the first `count` saved views, each in a
    process of its own (so each is the first call of its process)."""
    totals, walls = [], []
    for cloud in sorted(folder.glob("*.ply"))[:count]:
        summary = folder / f"{cloud.stem}-result.json"
        command = [
            sys.executable,
            "-m",
            "shapegrasp",
            "complete",
            "--cloud",
            str(cloud),
            "--camera",
            str(cloud.with_suffix(".json")),
            "--out",
            str(folder / f"{cloud.stem}-mesh.obj"),
            "--json",
            str(summary),
        ]
        started = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True)
        walls.append(time.perf_counter() - started)
        totals.append(json.loads(summary.read_text())["timing"]["total_s"])
    print(
        f"\nshapegrasp complete --camera, one process per view ({len(totals)} views): "
        f"timing.total_s median {np.median(totals):.2f} s, max {np.max(totals):.2f} s; "
        f"wall time with start-up, imports and loading the prior median "
        f"{np.median(walls):.1f} s"
    )


if __name__ == "__main__":
    main()
