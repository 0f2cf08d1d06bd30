"""How many of the grasps the planner judges held the robot bridge then holds.

    .venv/bin/python bench/planner_transfer.py [--samples 150] [--top 30] [--gripper robotiq_2f85]
        [--arm none]

For each object of `bench/planner_vs_peer.py`, set on the bridge's table unturned (so that
both worlds collide it as the same V-HACD parts), the planner plans on its true mesh in one
process; then its `--top` best grasps that held in its own trial (q > 0) and that the bridge
finds feasible are executed in the bridge's world (approach, close, lift). It prints how
many the bridge's lift held.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from planner_vs_peer import objects, world_mesh

from shapegrasp.schemas import GraspRequest, LiftRequest, PlannerParams, SceneRequest
from shapegrasp.services.planner.plan import plan_locally
from shapegrasp.services.robot_bridge.backend import SimulatedRobot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=150)
    parser.add_argument("--top", type=int, default=30)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--arm", default="none", help="the arm the bridge executes with")
    args = parser.parse_args()
    robot = SimulatedRobot()
    rows = []
    try:
        with tempfile.TemporaryDirectory() as scratch:
            folder = Path(scratch)
            for name, path in objects(folder).items():
                scene = SceneRequest(object=str(path), gripper=args.gripper, arm=args.arm)
                mesh = world_mesh(robot, scene)
                plan = plan_locally(mesh, args.gripper, PlannerParams(samples=args.samples))
                held = tried = 0
                for grasp in (g for g in plan.grasps if g.quality > 0):
                    if tried == args.top:
                        break
                    robot.scene(scene)
                    request = GraspRequest(pose=grasp.pose, preshape=grasp.preshape)
                    if not robot.check_grasp(request).feasible:
                        continue
                    robot.execute_grasp(request)
                    held += robot.lift(LiftRequest()).held
                    tried += 1
                rows.append((name, tried, held))
                print(rows[-1], flush=True)
    finally:
        robot.close()
    print(
        f"\n{args.gripper} on arm {args.arm}, {args.samples} samples, "
        f"the best {args.top} held, feasible\n"
    )
    print("object | executed | held by the bridge")
    print("--- | --- | ---")
    for name, tried, held in rows:
        print(f"{name} | {tried} | {held} ({held / max(tried, 1):.0%})")
    total, holding = sum(r[1] for r in rows), sum(r[2] for r in rows)
    print(f"\nall objects: {holding}/{total} held ({holding / max(total, 1):.0%})")


if __name__ == "__main__":
    main()
