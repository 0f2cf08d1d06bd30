"""Shape completion on held-out objects seen from one simulated camera view.

    .venv/bin/python bench/completion.py [--procedural 12] [--urdfs 12] [--seed 100]

Objects never used in training: procedural shapes from another seed and pybullet_data
random_urdfs 900–999, each on the simulated table at a random yaw. Per object: capture,
segment (perception), then complete with every method on the same evidence:

- hull: convex hull of the observed points extruded to the table (baseline)
- mirror: mirror-symmetry completion (baseline, after Bohg et al. 2011)
- igr: the learned prior on the observed points only (visual-only)
- igr+cam: the same plus the camera's free space (silhouette)
- igr+tactile: visual-only plus the tactile patches and gripper free space of one top grasp
- igr+all: camera free space, tactile and gripper free space together

Prints Chamfer, Jaccard, F1 and Hausdorff per method (means over objects), the median
completion time with its breakdown, and writes per-object rows to --json.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from shapegrasp.metrics import shape_metrics
from shapegrasp.schemas import (
    CaptureRequest,
    CompletionRequest,
    Empty,
    FreeSpace,
    GraspRequest,
    PointCloud,
    Pose,
    SceneRequest,
)
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.dataset import TEST_URDFS, shape_mesh, upright_mesh, urdf_mesh
from shapegrasp.services.completion.infer import Completer
from shapegrasp.services.completion.shapes import random_shape
from shapegrasp.services.perception.free_space import camera_free_space
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.perception.transforms import transform_cloud
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

METHODS = ("hull", "mirror", "igr", "igr+cam", "igr+tactile", "igr+all")


def held_out(procedural: int, urdfs: int, seed: int, folder: Path) -> list[Path]:
    """Mesh files of objects outside the training set."""
    rng = np.random.default_rng(seed)
    paths = []
    for index in range(procedural):
        shape = random_shape(rng, index)
        paths.append(folder / f"{shape.name}.obj")
        shape_mesh(shape).export(paths[-1])
    found = [i for i in TEST_URDFS if urdf_mesh(i) is not None]
    for index in rng.choice(found, size=min(urdfs, len(found)), replace=False):
        paths.append(folder / f"urdf-{index:03d}.obj")
        upright_mesh(urdf_mesh(int(index)), rng.uniform(0.08, 0.22)).export(paths[-1])
    return paths


FINGER_REACH = 0.165
"""Palm to fingertip of the open Robotiq 2F-85, m."""


def top_grasp_from(points: np.ndarray) -> GraspRequest:
    """A top grasp over the observed points, closing across their narrower horizontal side,
    as deep as the fingertips may go without touching the table."""
    centre = points.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((points[:, :2] - centre[:2]).T))
    yaw = np.arctan2(axes[1, 0], axes[0, 0])  # the narrow axis: fingers close along palm y
    turn = Rotation.from_euler("z", yaw - np.pi / 2) * Rotation.from_euler("x", np.pi)
    height = points[:, 2].max()
    depth = float(np.clip(FINGER_REACH + 0.005 - height, 0.10, 0.16))
    position = (*centre[:2], height + depth)
    return GraspRequest(pose=Pose(position=position, orientation=tuple(turn.as_quat())))


def grasp_evidence(robot: SimulatedRobot, grasp: GraspRequest):
    """Tactile reading and gripper free space of one grasp, in the first view's frame.

    The grasp may push the object; the pipeline undoes that with the tracked pose, here with
    the true one (evaluation only), so the bench measures completion, not tracking.
    """
    before = robot.world.ground_truth_pose().matrix()
    robot.execute_grasp(grasp)
    back = before @ np.linalg.inv(robot.world.ground_truth_pose().matrix())
    tactile = robot.tactile(Empty())
    for patch in tactile.patches:
        patch.patch = transform_cloud(patch.patch, back, "world")
    free = robot.free_space(Empty())
    return tactile, FreeSpace(source="gripper", cloud=transform_cloud(free.cloud, back, "world"))


def evaluate(path: Path, completer: Completer, yaw: float) -> dict:
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=yaw))
        truth = robot.world.ground_truth_mesh()
        frame = robot.capture(CaptureRequest())
        seen = segment(frame)
        camera = FreeSpace(
            source="camera", cloud=PointCloud(points=camera_free_space(frame, seen.points))
        )
        cloud = PointCloud(points=seen.points, normals=seen.normals)
        grasp = top_grasp_from(seen.points)
        tactile = gripper = None
        if robot.check_grasp(grasp).feasible:
            tactile, gripper = grasp_evidence(robot, grasp)
        requests = {
            "hull": CompletionRequest(cloud=cloud, method="convex_hull"),
            "mirror": CompletionRequest(cloud=cloud, free_space=[camera], method="mirror"),
            "igr": CompletionRequest(cloud=cloud),
            "igr+cam": CompletionRequest(cloud=cloud, free_space=[camera]),
            "igr+tactile": CompletionRequest(
                cloud=cloud, tactile=tactile, free_space=[gripper] if gripper else []
            ),
            "igr+all": CompletionRequest(
                cloud=cloud, tactile=tactile, free_space=[camera] + ([gripper] if gripper else [])
            ),
        }
        row = {"object": path.stem, "yaw": yaw, "tactile_patches":
               len(tactile.patches) if tactile else 0}  # fmt: skip
        for method, request in requests.items():
            result = complete(request, completer)
            mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
            row[method] = shape_metrics(mesh, truth).model_dump() | {
                "watertight": result.watertight, "timing": result.timing.model_dump(),
                "warnings": result.warnings,
            }  # fmt: skip
        return row
    finally:
        robot.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--procedural", type=int, default=12)
    parser.add_argument("--urdfs", type=int, default=12)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--weights", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=Path("runs/bench-completion.json"))
    args = parser.parse_args()
    completer = Completer(args.weights) if args.weights else Completer()
    folder = Path(tempfile.mkdtemp(prefix="held-out-"))
    paths = held_out(args.procedural, args.urdfs, args.seed, folder)
    rng = np.random.default_rng(args.seed)
    rows = [evaluate(path, completer, float(rng.uniform(-np.pi, np.pi)))
            for path in tqdm(paths, desc="objects", unit="object")]  # fmt: skip
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(rows, indent=1))
    print(f"\n{len(rows)} held-out objects, one camera view each")
    print(f"{'method':<13}{'chamfer mm':>11}{'jaccard':>9}{'f1':>7}{'hausdorff mm':>13}"
          f"{'watertight':>11}")  # fmt: skip
    for method in METHODS:
        values = [row[method] for row in rows]
        mean = {k: np.mean([v[k] for v in values]) for k in ("chamfer_mm", "jaccard", "f1",
                                                             "hausdorff_mm")}  # fmt: skip
        closed = sum(v["watertight"] for v in values)
        print(f"{method:<13}{mean['chamfer_mm']:>11.1f}{mean['jaccard']:>9.3f}{mean['f1']:>7.3f}"
              f"{mean['hausdorff_mm']:>13.1f}{closed:>8}/{len(values)}")  # fmt: skip
    times = [row["igr+all"]["timing"] for row in rows]
    stages = sorted({k for t in times for k in t})
    print("\nigr+all completion time, median over objects: " + ", ".join(
        f"{k} {np.median([t.get(k, 0.0) for t in times]):.2f} s" for k in stages))  # fmt: skip
    print(f"per-object rows: {args.json}")


if __name__ == "__main__":
    main()
