"""This planner against the authors' (`pybullet-grasper` 0.0.2), side by side on the same
meshes and the same cores: total time, candidates simulated per second, and the success of
each planner's best feasible grasp executed in the robot bridge's world on the true mesh.

Both plan on the true mesh as it stands in the bridge's world (world coordinates), with two
worker processes. The peer runs in its own virtual environment (it pins numpy<2):

    python3 -m venv /tmp/peer && /tmp/peer/bin/pip install "numpy<2" pybullet open3d \\
        scipy pyyaml scikit-learn matplotlib pybullet-grasper==0.0.2
    .venv/bin/python bench/planner_vs_peer.py [--peer-python /tmp/peer/bin/python]

The peer's poses are its hand's base at the start pose (0.10 m out); its grasp is that pose
moved 0.10 m along the hand's z, which is this project's palm frame (the same URDF rooted at
the hand). A grasp succeeds when the object is held after the bridge's 0.10 m lift.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from shapegrasp.demo import DEMO_OBJECT
from shapegrasp.schemas import Empty, GraspRequest, LiftRequest, Pose, SceneRequest
from shapegrasp.services.completion.dataset import upright_mesh, urdf_mesh
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

ROOT = Path(__file__).resolve().parents[1]
PEER = ROOT.parent / "shared" / "bench" / "peer_planner.py"
PEER_GRIPPER = {"robotiq_2f85": "robotiq", "barrett": "barrett"}
APPROACH = 0.10
"""the peer's hand moves this far along its z from the pose it reports to the grasp"""


def objects(folder: Path) -> dict[str, Path]:
    """YCB-sized test meshes: the bundled bottle and mug, a box, a can, a held-out shape."""
    made = {
        "box": trimesh.creation.box((0.05, 0.06, 0.10)),
        "can": trimesh.creation.cylinder(0.033, 0.12, sections=48),
        "blob": upright_mesh(urdf_mesh(906), 0.12),
    }
    out = {"bottle": DEMO_OBJECT, "mug": DEMO_OBJECT.with_name("mug.obj")}
    for name, mesh in made.items():
        mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
        out[name] = folder / f"{name}.obj"
        mesh.export(out[name])
    return out


def world_mesh(robot: SimulatedRobot, scene: SceneRequest, path: Path) -> Path:
    """The object set on the bridge's table; its true mesh in world coordinates, as OBJ."""
    robot.scene(scene)
    truth = robot.ground_truth(Empty()).mesh
    trimesh.Trimesh(truth.vertices, truth.faces).export(path)
    return path


def ours(mesh: Path, gripper: str, samples: int, workers: int, out: Path) -> tuple[dict, list]:
    subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "plan",
            str(mesh),
            "--gripper",
            gripper,
            "--workers",
            str(workers),
            "--samples",
            str(samples),
            "--json",
            str(out),
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    result = json.loads(out.read_text())
    poses = [Pose.model_validate(g["pose"]) for g in result["grasps"] if g["quality"] > 0]
    stats = {"total_s": result["timing"]["total_s"], "simulated": result["candidates_simulated"]}
    return stats, poses


def peer(python: str, mesh: Path, gripper: str, workers: int, out: Path) -> tuple[dict, list]:
    subprocess.run(
        [
            python,
            str(PEER),
            str(mesh),
            PEER_GRIPPER[gripper],
            "--procs",
            str(workers),
            "--json",
            str(out),
            "--top",
            "50",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    result = json.loads(out.read_text())
    poses = []
    for grasp in result["best"]:
        if grasp["quality"] <= 0:
            continue
        start = Pose(position=grasp["position"], orientation=grasp["quaternion_xyzw"]).matrix()
        start[:3, 3] += APPROACH * start[:3, 2]
        poses.append(Pose.from_matrix(start))
    stats = {"total_s": result["total_s"], "simulated": result["candidates"]}
    return stats, poses


def first_feasible_holds(robot: SimulatedRobot, scene: SceneRequest, poses: list[Pose]) -> bool:
    """Execute the best grasp the bridge finds feasible; whether the lift holds the object."""
    for pose in poses:
        robot.scene(scene)
        request = GraspRequest(pose=pose)
        if robot.check_grasp(request).feasible:
            robot.execute_grasp(request)
            return robot.lift(LiftRequest()).held
    return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer-python", default="/tmp/peer/bin/python")
    parser.add_argument("--gripper", default="robotiq_2f85", choices=sorted(PEER_GRIPPER))
    parser.add_argument("--samples", type=int, default=300, help="this planner's surface points")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--yaws", type=int, default=1, help="placements per object")
    args = parser.parse_args()
    robot = SimulatedRobot()
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for name, path in objects(folder).items():
            for k in range(args.yaws):
                scene = SceneRequest(object=str(path), gripper=args.gripper, yaw=0.7 * k + 0.3)
                mesh = world_mesh(robot, scene, folder / f"{name}-{k}-world.obj")
                mine, my_poses = ours(
                    mesh, args.gripper, args.samples, args.workers, folder / "ours.json"
                )
                theirs, their_poses = peer(
                    args.peer_python, mesh, args.gripper, args.workers, folder / "peer.json"
                )
                rows.append(
                    (
                        name,
                        k,
                        mine,
                        theirs,
                        first_feasible_holds(robot, scene, my_poses),
                        first_feasible_holds(robot, scene, their_poses),
                    )
                )
                print(rows[-1], flush=True)
    robot.close()

    print(
        f"\n{args.gripper}, {args.workers} worker processes each; this planner with "
        f"{args.samples} samples × 3 approach distances\n"
    )
    header = [
        "object",
        "ours total s",
        "ours simulated",
        "ours cand/s",
        "peer total s",
        "peer simulated",
        "peer cand/s",
        "speed-up",
        "ours top-1 held",
        "peer top-1 held",
    ]
    print(" | ".join(header))
    print(" | ".join("---" for _ in header))
    speedups = []
    for name, k, mine, theirs, my_held, their_held in rows:
        my_rate = mine["simulated"] / mine["total_s"]
        their_rate = theirs["simulated"] / theirs["total_s"]
        speedups.append(my_rate / their_rate)
        print(
            " | ".join(
                [
                    f"{name}-{k}",
                    f"{mine['total_s']:.1f}",
                    str(mine["simulated"]),
                    f"{my_rate:.1f}",
                    f"{theirs['total_s']:.1f}",
                    str(theirs["simulated"]),
                    f"{their_rate:.1f}",
                    f"{speedups[-1]:.2f}×",
                    "yes" if my_held else "no",
                    "yes" if their_held else "no",
                ]
            )
        )
    my_success = np.mean([r[4] for r in rows])
    their_success = np.mean([r[5] for r in rows])
    print(
        f"\ncandidates/s: median speed-up {statistics.median(speedups):.2f}× (goal ≥ 10×); "
        f"top-1 success: ours {my_success:.0%}, peer {their_success:.0%}"
    )


if __name__ == "__main__":
    main()
