"""How many of the grasps the planner judges held the robot then refuses, and why.

    .venv/bin/python bench/planner_feasible.py [--gripper barrett] [--arm kuka_iiwa]
        [--objects plastic_lemon plastic_plum soap small_marker glue_2 fork]

Each household object (train split by default: small ones, where a hand works near the
table) is set on the bridge's table; the planner plans every candidate on its true mesh with
a run's settings (60 surface points, a floor of 100 candidates per pre-shape, 4 turns), and
the bridge checks each grasp that held in the planner's trial (q > 0) as it checks a run's:
the hand against the table and the object, then the arm's reach and collisions. Prints per
object how many held and the bridge's verdicts on them, by kind of refusal, and how long the
checks took.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from shapegrasp.schemas import GraspRequest, PlannerParams, SceneRequest
from shapegrasp.services.completion import household
from shapegrasp.services.orchestrator.choice import refusal_kind
from shapegrasp.services.planner.plan import plan_locally
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

SMALL_TRAIN = ["plastic_lemon", "plastic_plum", "soap", "small_marker", "glue_2", "fork"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="barrett")
    parser.add_argument("--arm", default="kuka_iiwa")
    parser.add_argument("--objects", nargs="*", default=SMALL_TRAIN)
    args = parser.parse_args()
    params = PlannerParams(samples=60, min_candidates=100, rotations=4, seed=0)
    totals: Counter = Counter()
    checking_s = 0.0
    robot = SimulatedRobot()
    try:
        for name in args.objects:
            path = household.HOUSEHOLD / f"{name}.ply"
            robot.scene(SceneRequest(object=str(path), gripper=args.gripper, arm=args.arm))
            plan = plan_locally(robot.world.ground_truth_mesh(), args.gripper, params)
            held = [g for g in plan.grasps if g.quality > 0]
            verdicts: Counter = Counter()
            began = time.perf_counter()
            for grasp in held:
                check = robot.check_grasp(GraspRequest(pose=grasp.pose, preshape=grasp.preshape))
                verdicts[refusal_kind(check.reason) if check.reason else "feasible"] += 1
            checking_s += time.perf_counter() - began
            totals.update(verdicts)
            totals["held"] += len(held)
            said = "; ".join(f"{n} {kind}" for kind, n in verdicts.most_common())
            print(f"{name:<16} {len(held):>3} of {len(plan.grasps)} held: {said}", flush=True)
    finally:
        robot.close()
    per_check = 1e3 * checking_s / max(totals["held"], 1)
    print(
        f"\nall: {totals['held']} held, {totals['feasible']} feasible; the checks took "
        f"{checking_s:.1f} s, {per_check:.0f} ms each"
    )
    for kind, n in totals.most_common():
        if kind not in ("held", "feasible"):
            print(f"  {n:>3} × {kind}")


if __name__ == "__main__":
    main()
