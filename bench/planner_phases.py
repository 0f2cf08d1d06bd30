"""Where a planner candidate's time goes: physics steps and seconds per phase of the trial.

    .venv/bin/python bench/planner_phases.py [--gripper robotiq_2f85] [--objects NAME ...]

On each household test mesh given (default: four of them), with the peer's number of surface
points, every candidate the planner would simulate is scored on one core, as a worker does
(`PlannerWorld.score`). The steps of `SimGripper.step` are counted by the phase that asked
for them: the approach (start pose → grasp pose), the close, the lift and hold, the turns
(what `score` does after the lift), and the rest (the world's restore and settling). Printed
per mesh and over all: steps per candidate and milliseconds per candidate for each phase,
and the verdicts.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.schemas import PlannerParams
from shapegrasp.services.completion import household
from shapegrasp.services.planner import simulate
from shapegrasp.services.planner.plan import candidates_to_simulate
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.gripper_spec import resolve_gripper

PHASES = ("approach", "close", "lift and hold", "turns", "rest")


class PhaseClock:
    """Steps and seconds of `SimGripper.step`, by the phase of the trial that runs them."""

    def __init__(self) -> None:
        self.phase = "rest"
        self.closed = False
        """whether this trial's hand has closed: a move after it is a turn"""
        self.steps: Counter = Counter()
        self.seconds: Counter = Counter()

    def reset(self) -> None:
        self.steps.clear()
        self.seconds.clear()

    @contextlib.contextmanager
    def during(self, phase: str) -> Iterator[None]:
        outer, self.phase = self.phase, phase
        try:
            yield
        finally:
            self.phase = outer


def instrument(clock: PhaseClock) -> None:
    """Attribute every step of a trial to its phase (this process only)."""
    step, close, move = SimGripper.step, SimGripper.close, SimGripper.move
    lift, score = simulate.lift_and_hold, PlannerWorld.score

    def counted_step(hand: SimGripper, count: int = 1) -> None:
        began = time.perf_counter()
        step(hand, count)
        clock.seconds[clock.phase] += time.perf_counter() - began
        clock.steps[clock.phase] += count

    def timed_close(hand: SimGripper) -> None:
        with clock.during("close"):
            close(hand)
        clock.closed = True

    def timed_move(hand: SimGripper, *args, **kwargs) -> bool:
        inside = clock.phase != "rest"  # a lift's move stays the lift's
        phase = clock.phase if inside else "turns" if clock.closed else "approach"
        with clock.during(phase):
            return move(hand, *args, **kwargs)

    def timed_lift(*args, **kwargs) -> bool:
        with clock.during("lift and hold"):
            return lift(*args, **kwargs)

    def timed_score(world: PlannerWorld, *args, **kwargs):
        clock.closed = False
        return score(world, *args, **kwargs)

    SimGripper.step, SimGripper.close, SimGripper.move = counted_step, timed_close, timed_move
    simulate.lift_and_hold, PlannerWorld.score = timed_lift, timed_score


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument(
        "--objects",
        nargs="*",
        default=["plastic_peach", "blue_cup", "remote_controller_2", "potato_chip_1"],
    )
    args = parser.parse_args()
    clock = PhaseClock()
    instrument(clock)
    total_steps: Counter = Counter()
    total_seconds: Counter = Counter()
    candidates = 0
    print(f"{'mesh':<22}{'n':>5}" + "".join(f"{p:>16}" for p in PHASES) + f"{'all':>12}  verdicts")
    for name in args.objects:
        mesh = closed_mesh(household.mesh(name))
        points = int(np.clip(int(mesh.area * 10_000), 250, 500))
        kept = candidates_to_simulate(mesh, PlannerParams(samples=points), args.gripper)
        with tempfile.TemporaryDirectory() as scratch:
            world = PlannerWorld(
                mesh_file(mesh, Path(scratch)), resolve_gripper(args.gripper), 0.2, 1.0
            )
            clock.reset()
            verdicts = Counter(world.score(pose, False).rejected or "held" for pose in kept.poses)
            world.close()
        n = len(kept.poses)
        candidates += n
        total_steps.update(clock.steps)
        total_seconds.update(clock.seconds)
        cells = "".join(
            f"{clock.steps[p] / n:>7.0f} {1e3 * clock.seconds[p] / n:>5.1f} ms" for p in PHASES
        )
        everything = 1e3 * sum(clock.seconds.values()) / n
        print(f"{name:<22}{n:>5}{cells}{everything:>9.1f} ms  {dict(verdicts)}")
    cells = "".join(
        f"{total_steps[p] / candidates:>7.0f} {1e3 * total_seconds[p] / candidates:>5.1f} ms"
        for p in PHASES
    )
    everything = 1e3 * sum(total_seconds.values()) / candidates
    print(f"{'all':<22}{candidates:>5}{cells}{everything:>9.1f} ms")
    print("(each phase: physics steps per candidate, then its milliseconds per candidate)")


if __name__ == "__main__":
    main()
