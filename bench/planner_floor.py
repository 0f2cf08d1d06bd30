"""What bounds the planner's candidates per second at the robot bridge's physics.

    .venv/bin/python bench/planner_floor.py [--samples 40] [--gripper robotiq_2f85] \\
        [--peer-python /tmp/peer/bin/python]

For each object of `bench/planner_vs_peer.py`, on its true mesh as it stands in the bridge's
world, every candidate that passes the geometric rejection is simulated on one core, the
trial as the planner runs it (the same steps per candidate, one trial per world):

- at the bridge's settings (time step 1/240 s, PyBullet's 50 solver iterations and its
  1e-7 solver residual): steps per candidate, milliseconds per step, candidates per second
  (the mean of five passes);
- the hand parked out of reach, the object at rest on the table, stepped 1000 times (the
  fastest of five such runs): the floor of a step's cost with the hand touching nothing and
  no Python around it;
- "floor cand/s": 2 cores × candidates / (their steps × the floor), what this trial would
  reach on this machine if grasping contacts and Python cost nothing; beside it the peer's
  candidates per second with 2 processes (when its venv exists) and 10× that;
- what coarser physics would buy: a 1/120 s time step, 20 solver iterations, a 1e-4 solver
  residual, each alone, and the bridge's settings once more (which checks that a restored
  state replays the same physics whatever ran before it). Each runs between two passes at
  the bridge's settings and prints its steps per candidate, its speed-up against the mean
  of those two passes (this machine is shared and noisy), and the share of stepped
  candidates (not refused at the start pose before any step) whose verdict, held after the
  lift or not, is the one of the first pass. At 1/120 s the motions keep their speeds and
  durations; the planner's settling and stall counts stay in steps, so they last twice as
  long.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from planner_vs_peer import objects, peer, world_mesh

from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.schemas import PlannerParams, SceneRequest
from shapegrasp.services.planner.plan import candidates_to_simulate
from shapegrasp.services.planner.simulate import PlannerWorld, Scored, mesh_file
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.gripper_spec import resolve_gripper
from shapegrasp.sim.world import SimWorld

CORES = 2
LONE_STEPS = 1000
LONE_RUNS = 5


@dataclass(frozen=True)
class Physics:
    time_step: float = SimWorld.TIME_STEP
    solver_iterations: int = 50
    """PyBullet's default"""
    solver_residual: float = 1e-7
    """PyBullet's default, which getPhysicsEngineParameters leaves out"""


BRIDGE = Physics()
COARSER = {
    "time step 1/120 s": Physics(time_step=1 / 120),
    "20 solver iterations": Physics(solver_iterations=20),
    "solver residual 1e-4": Physics(solver_residual=1e-4),
    "the bridge's settings again": BRIDGE,
}


@dataclass(frozen=True)
class Pass:
    seconds: float
    steps: list[int]
    """per candidate"""
    scored: list[Scored]


class CountedWorld:
    """A planner world whose simulation steps are counted, with switchable physics."""

    def __init__(self, world: PlannerWorld) -> None:
        self.world, self.steps = world, 0
        client = world.world.client
        engine = client.getPhysicsEngineParameters()
        assert (engine["fixedTimeStep"], engine["numSolverIterations"]) == (
            BRIDGE.time_step,
            BRIDGE.solver_iterations,
        ), f"the bridge's world no longer runs at {BRIDGE}: {engine}"
        self._step = client.stepSimulation

        def counted() -> None:
            self.steps += 1
            self._step()

        client.stepSimulation = counted

    def _use(self, physics: Physics) -> None:
        client = self.world.world.client
        client.setTimeStep(physics.time_step)
        self.world.hand.time_step = physics.time_step
        client.setPhysicsEngineParameter(
            numSolverIterations=physics.solver_iterations,
            solverResidualThreshold=physics.solver_residual,
        )

    def simulate(self, poses: list[np.ndarray], physics: Physics = BRIDGE) -> Pass:
        """Every candidate under `physics`; the world is back at the bridge's afterwards."""
        self._use(physics)
        steps, scored = [], []
        try:
            began = time.perf_counter()
            for pose in poses:
                self.steps = 0
                scored.append(self.world.score(pose, side_preference=False))
                steps.append(self.steps)
            return Pass(time.perf_counter() - began, steps, scored)
        finally:
            self._use(BRIDGE)

    def lone_hand_step_s(self) -> float:
        """Seconds per step, the hand parked and the object at rest: the fastest of a few runs."""
        self.world.world.client.restoreState(self.world.rest)
        self.world.hand.park()
        runs = []
        for _ in range(LONE_RUNS):
            began = time.perf_counter()
            for _ in range(LONE_STEPS):
                self._step()
            runs.append((time.perf_counter() - began) / LONE_STEPS)
        return min(runs)


@dataclass(frozen=True)
class Bound:
    name: str
    candidates: int
    steps: int
    seconds: float
    lone_step_s: float
    peer_rate: float | None

    @property
    def floor_rate(self) -> float:
        return CORES * self.candidates / (self.steps * self.lone_step_s)


@dataclass(frozen=True)
class Coarser:
    name: str
    setting: str
    steps_per_candidate: float
    speedup: float
    agreeing: int
    stepped: int


def compare(name: str, setting: str, first: Pass, run: Pass, reference_s: float) -> Coarser:
    stepped = [i for i, (a, b) in enumerate(zip(first.steps, run.steps, strict=True)) if a or b]
    agreeing = sum(
        (first.scored[i].rejected is None) == (run.scored[i].rejected is None) for i in stepped
    )
    return Coarser(
        name, setting, statistics.mean(run.steps), reference_s / run.seconds, agreeing, len(stepped)
    )


def measure(
    name: str,
    world_file: Path,
    args: argparse.Namespace,
    folder: Path,
) -> tuple[Bound, list[Coarser]]:
    mesh = closed_mesh(trimesh.load(world_file, force="mesh"))
    params = PlannerParams(samples=args.samples)
    world = PlannerWorld(
        mesh_file(mesh, folder),
        resolve_gripper(args.gripper),
        params.object_mass,
        params.object_friction,
    )
    try:
        poses = candidates_to_simulate(mesh, params, args.gripper).poses
        if not poses:
            raise SystemExit(f"{name}: no candidate passed the geometric rejection")
        counted = CountedWorld(world)
        bridge = [counted.simulate(poses)]
        coarser = []
        for setting, physics in COARSER.items():
            run = counted.simulate(poses, physics)
            bridge.append(counted.simulate(poses))
            reference_s = (bridge[-2].seconds + bridge[-1].seconds) / 2
            coarser.append(compare(name, setting, bridge[0], run, reference_s))
        lone = counted.lone_hand_step_s()  # last, so that every pass above has one history
    finally:
        world.close()
    peer_rate = None
    if Path(args.peer_python).is_file():
        stats, _ = peer(args.peer_python, world_file, args.gripper, CORES, folder / "peer.json")
        peer_rate = stats["simulated"] / stats["total_s"]
    seconds = statistics.mean(b.seconds for b in bridge)
    return Bound(name, len(poses), sum(bridge[0].steps), seconds, lone, peer_rate), coarser


def report(bounds: list[Bound], coarser: list[Coarser]) -> None:
    header = [
        "object",
        "candidates",
        "steps/cand",
        "ms/step",
        "cand/s",
        "lone hand ms/step",
        f"floor cand/s ({CORES} cores)",
        f"peer cand/s ({CORES} procs)",
        "10× peer",
        "10× peer / floor",
    ]
    print(" | ".join(header))
    print(" | ".join("---" for _ in header))
    for b in bounds:
        target = None if b.peer_rate is None else 10 * b.peer_rate
        print(
            " | ".join(
                [
                    b.name,
                    str(b.candidates),
                    f"{b.steps / b.candidates:.0f}",
                    f"{1000 * b.seconds / b.steps:.3f}",
                    f"{b.candidates / b.seconds:.1f}",
                    f"{1000 * b.lone_step_s:.3f}",
                    f"{b.floor_rate:.1f}",
                    "-" if b.peer_rate is None else f"{b.peer_rate:.1f}",
                    "-" if target is None else f"{target:.1f}",
                    "-" if target is None else f"{target / b.floor_rate:.0%}",
                ]
            )
        )
    print("\nobject | coarser physics | steps/cand | speed-up | verdicts as at the bridge's")
    print("--- | --- | --- | --- | ---")
    for c in coarser:
        print(
            f"{c.name} | {c.setting} | {c.steps_per_candidate:.0f} | {c.speedup:.2f}× | "
            f"{c.agreeing}/{c.stepped} ({c.agreeing / max(c.stepped, 1):.0%})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--peer-python", default="/tmp/peer/bin/python")
    args = parser.parse_args()
    robot = SimulatedRobot()
    bounds, coarser = [], []
    try:
        with tempfile.TemporaryDirectory() as scratch:
            folder = Path(scratch)
            for name, path in objects(folder).items():
                scene = SceneRequest(object=str(path), gripper=args.gripper, yaw=0.3)
                world_file = world_mesh(robot, scene, folder / f"{name}-world.obj")
                bound, rows = measure(name, world_file, args, folder)
                bounds.append(bound)
                coarser += rows
                print(name, "measured", flush=True)
    finally:
        robot.close()
    print(f"\n{args.gripper}, {args.samples} samples; one core unless said\n")
    report(bounds, coarser)


if __name__ == "__main__":
    main()
