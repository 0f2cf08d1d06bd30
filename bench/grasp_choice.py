"""Which of a plan's best feasible grasps to execute: each rule against the robot's own world.

    .venv/bin/python bench/grasp_choice.py runs/bench-arm-barrett-P [--objects spoon 915]

For each run of a finished `shapegrasp bench` (not its true-mesh runs) whose first attempt
executed a grasp from its first plan, the attempt's best feasible grasps (up to
`ROBUST_GRASPS`, as the run's robot checks them on its recorded plan) are each:
- simulated from the run's perturbed palm poses (`shapegrasp.services.planner.robustness`, with the
  seeds of the run's own trials) on the completed O_0 and on the convex hull of the first
  view, in the planner's world;
- executed in the robot's world from the run's scene (approach with the arm, close, lift).

Printed per run the three rows, then the GSR@1 that each rule of choice would have had:
the best-ranked grasp; the most robust on the completion (the runs' rule,
`services/orchestrator/choice.py`); the highest lower share of completion and hull; the
most robust on the hull; and the best that any rule could do (one of the grasps holds).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Callable
from pathlib import Path

import trimesh

from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.schemas import (
    CaptureRequest,
    GraspCandidate,
    GraspRequest,
    LiftRequest,
    PlannerParams,
    RunRequest,
    RunStatus,
)
from shapegrasp.services.completion.baselines import convex_hull
from shapegrasp.services.orchestrator.choice import ROBUST_GRASPS
from shapegrasp.services.planner.plan import score_chunk
from shapegrasp.services.planner.robustness import held_share, most_robust, perturbed, trial_seed
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.gripper_spec import resolve_gripper


def completion_first(completion: list[float], hull: list[float]) -> int:
    """The runs' rule: in rank order until one holds in every trial on the completion, the
    most robust there."""
    tried = next((i + 1 for i, s in enumerate(completion) if s == 1.0), len(completion))
    return most_robust(completion[:tried])


def both_shapes(completion: list[float], hull: list[float]) -> int:
    """The highest lower share of the two: a grasp must hold on the completion and on the hull
    alike."""
    return most_robust([min(pair) for pair in zip(completion, hull, strict=True)])


RULES: dict[str, Callable[[list[float], list[float]], int]] = {
    "best-ranked": lambda completion, hull: 0,
    "most robust on the completion": completion_first,
    "highest lower share of both": both_shapes,
    "most robust on the hull": lambda completion, hull: most_robust(hull),
}
"""each rule picks the index of the grasp to execute from the grasps' shares of held trials
on the completion and on the hull"""


def trial_shares(
    mesh: trimesh.Trimesh, request: RunRequest, grasps: list[GraspCandidate], folder: Path
) -> list[float]:
    """Per grasp, the share of its perturbed trials that hold on `mesh` (world frame)."""
    params, plan_seed = PlannerParams(), request.seed * 1000 + 1  # attempt 1's first plan
    trials = request.planner_robust_trials
    world = PlannerWorld(
        mesh_file(closed_mesh(mesh), folder),
        resolve_gripper(request.gripper),
        params.object_mass,
        params.object_friction,
    )
    shares = []
    try:
        for index, grasp in enumerate(grasps):
            palms = list(perturbed(grasp.pose.matrix(), trials, trial_seed(plan_seed, index)))
            scored = score_chunk(
                world,
                palms,
                [grasp.approach_distance] * trials,
                [grasp.preshape] * trials,
                params.side_preference,
                "bench",
                turns=False,
            )
            shares.append(held_share([c.quality for c in scored]))
    finally:
        world.close()
    return shares


def robot_holds(robot: SimulatedRobot, request: RunRequest, grasp: GraspCandidate) -> bool:
    """The grasp executed as a run's first attempt does it, from the run's scene."""
    robot.scene(request.scene())
    robot.capture(CaptureRequest())
    robot.execute_grasp(GraspRequest(pose=grasp.pose, preshape=grasp.preshape))
    robot.capture(CaptureRequest())  # as the run tracks the object under the closed hand
    return robot.lift(LiftRequest()).held


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path, help="a `shapegrasp bench --out` folder")
    parser.add_argument("--objects", nargs="*", help="only these objects (file stems)")
    args = parser.parse_args()
    robot = SimulatedRobot()
    chosen: dict[str, list[bool]] = {name: [] for name in [*RULES, "any of them"]}
    with tempfile.TemporaryDirectory() as scratch:
        for path in sorted((args.bench / "runs").glob("*.json")):
            status = RunStatus.model_validate(json.loads(path.read_text()))
            name = Path(status.request.object).stem
            if path.stem.endswith("true-mesh") or (args.objects and name not in args.objects):
                continue
            first = status.iterations[0] if status.iterations else None
            if first is None or first.grasp is None or first.replanned:
                continue
            request = status.request
            robot.scene(request.scene())
            good = [g for g in first.planned if g.quality > 0]
            feasible = [
                g
                for g in good
                if robot.check_grasp(GraspRequest(pose=g.pose, preshape=g.preshape)).feasible
            ][:ROBUST_GRASPS]
            store = Path(first.mesh).parent
            view = trimesh.load(store / "camera_cloud_00.ply").vertices
            completion = trial_shares(
                trimesh.load(store / "mesh_00.obj"), request, feasible, Path(scratch)
            )
            hull = trial_shares(convex_hull(view), request, feasible, Path(scratch))
            held = [robot_holds(robot, request, g) for g in feasible]
            print(f"{path.stem}: completion {completion}, hull {hull}, robot {held}", flush=True)
            for rule, pick in RULES.items():
                chosen[rule].append(held[pick(completion, hull)])
            chosen["any of them"].append(any(held))
    runs = len(chosen["any of them"])
    print(f"\nGSR@1 of {runs} first attempts, by the rule that picks the grasp:")
    print("| rule | held |\n|---|---|")
    for rule, outcomes in chosen.items():
        print(f"| {rule} | {sum(outcomes)} of {runs} |")


if __name__ == "__main__":
    main()
