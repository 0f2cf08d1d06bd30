"""What each pre-shape of a hand holds on the true meshes of the household test split.

    .venv/bin/python bench/preshapes.py [--gripper barrett] [--objects spoon pitcher]

Plans every candidate (no early answer) on each object's true mesh, upright as it lies on
the table, with a run's planner settings (60 surface points, a floor of 100 candidates per
pre-shape, 4 turns), and prints per object and pre-shape how many candidates were simulated
and how many held after the lift and turns (q > 0), and the pre-shape of the best grasp.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

from shapegrasp.schemas import OPEN, PlannerParams
from shapegrasp.services.completion import household
from shapegrasp.services.planner.plan import plan_locally
from shapegrasp.sim.gripper_spec import resolve_gripper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="barrett")
    parser.add_argument("--objects", nargs="*", default=household.names("test"))
    args = parser.parse_args()
    shapes = [OPEN, *(p.name for p in resolve_gripper(args.gripper).spec.preshapes)]
    params = PlannerParams(samples=60, min_candidates=100, rotations=4)
    print(
        f"{'object':<22}" + "".join(f"{s + ' held':>14}" for s in shapes) + f"{'best':>8}{'s':>6}"
    )
    totals: Counter = Counter()
    for name in args.objects:
        started = time.perf_counter()
        plan = plan_locally(household.mesh(name), args.gripper, params)
        simulated = Counter(g.preshape for g in plan.grasps)
        held = Counter(g.preshape for g in plan.grasps if g.quality > 0)
        totals.update([*(s for s in shapes if held[s]), *(["any"] if held else [])])
        best = plan.grasps[0].preshape if plan.grasps and plan.grasps[0].quality > 0 else "-"
        cells = "".join(f"{f'{held[s]} / {simulated[s]}':>14}" for s in shapes)
        print(f"{name:<22}{cells}{best:>8}{time.perf_counter() - started:>6.0f}", flush=True)
    print(
        "objects with a held grasp: "
        + ", ".join(f"{s} {totals[s]}" for s in [*shapes, "any"])
        + f" of {len(args.objects)}"
    )


if __name__ == "__main__":
    main()
