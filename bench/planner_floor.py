"""What bounds the planner's candidates per second at the robot bridge's physics.

    .venv/bin/python bench/planner_floor.py [--samples 40] [--gripper robotiq_2f85] \\
        [--peer-python /tmp/peer/bin/python]

For each object of `bench/planner_vs_peer.py`, on its true mesh as it stands in the bridge's
world, every candidate that passes the geometric rejection is simulated on one core:

- at the bridge's settings (time step 1/240 s, PyBullet's 50 solver iterations): steps per
  candidate, milliseconds per step, candidates per second (the mean of five passes);
- the lone hand, parked with nothing to touch, stepped 1000 times: the floor of a step's
  cost with no contact, no object and no Python around it;
- "floor cand/s": 2 cores × candidates / (their steps × the floor), the most any
  engineering could reach on this machine without changing the physics; beside it the
  peer's candidates per second with 2 processes (when its venv exists) and 10× that;
- what coarser physics would buy: a 1/120 s time step, 20 solver iterations, a solver
  residual of 1e-4, each alone, and the bridge's settings once more (the agreement of two
  identical runs, since a restored PyBullet state does not replay bit for bit). Each runs
  between two passes at the bridge's settings and prints its speed-up against their mean
  (this machine is shared and noisy), and the share of candidates whose verdict (held after
  the lift or not) is the same as in the first pass. At 1/120 s the motions keep their
  speeds and durations; the planner's settling and stall counts stay in steps, so they last
  twice as long.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import trimesh
from planner_vs_peer import objects, peer, world_mesh

from shapegrasp.schemas import PlannerParams, SceneRequest
from shapegrasp.services.planner.plan import candidates_to_simulate, checked_mesh
from shapegrasp.services.planner.simulate import PlannerWorld, Scored, mesh_file
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.gripper_spec import resolve_gripper

CORES = 2
LONE_STEPS = 1000
DEFAULT_RESIDUAL = 1e-7
"""PyBullet's default solverResidualThreshold, which getPhysicsEngineParameters leaves out"""


@dataclass(frozen=True)
class Pass:
    seconds: float
    steps: int
    scored: list[Scored]


class CountedWorld:
    """A planner world whose simulation steps are counted."""

    def __init__(self, world: PlannerWorld) -> None:
        self.world, self.steps = world, 0
        client = world.world.client
        step = client.stepSimulation

        def counted() -> None:
            self.steps += 1
            step()

        client.stepSimulation = counted
        self._step = step
        self.defaults = client.getPhysicsEngineParameters()

    def simulate(self, poses: list, setup: Callable[[], None] | None = None) -> Pass:
        """Every candidate, with `setup` changing the physics first; the bridge's afterwards."""
        client, hand = self.world.world.client, self.world.hand
        if setup is not None:
            setup()
        self.steps, began = 0, time.perf_counter()
        scored = [self.world.score(pose, side_preference=False) for pose in poses]
        seconds = time.perf_counter() - began
        client.setTimeStep(self.defaults["fixedTimeStep"])
        hand.time_step = self.defaults["fixedTimeStep"]
        client.setPhysicsEngineParameter(
            numSolverIterations=self.defaults["numSolverIterations"],
            solverResidualThreshold=DEFAULT_RESIDUAL,
        )
        return Pass(seconds, self.steps, scored)

    def lone_hand_step_s(self) -> float:
        """Seconds per step of the parked hand, nothing in reach."""
        self.world.world.client.restoreState(self.world.rest)
        self.world.hand.park()
        began = time.perf_counter()
        for _ in range(LONE_STEPS):
            self._step()
        return (time.perf_counter() - began) / LONE_STEPS


def coarser(counted: CountedWorld) -> dict[str, Callable[[], None] | None]:
    client, hand = counted.world.world.client, counted.world.hand

    def half_rate() -> None:
        client.setTimeStep(1 / 120)
        hand.time_step = 1 / 120

    return {
        "time step 1/120 s": half_rate,
        "20 solver iterations": lambda: client.setPhysicsEngineParameter(numSolverIterations=20),
        "solver residual 1e-4": lambda: client.setPhysicsEngineParameter(
            solverResidualThreshold=1e-4
        ),
        "bridge settings again": None,
    }


def held(scored: Scored) -> bool:
    return scored.rejected is None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--peer-python", default="/tmp/peer/bin/python")
    args = parser.parse_args()
    has_peer = Path(args.peer_python).is_file()
    robot = SimulatedRobot()
    bounds, levers = [], []
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        for name, path in objects(folder).items():
            scene = SceneRequest(object=str(path), gripper=args.gripper, yaw=0.3)
            world_file = world_mesh(robot, scene, folder / f"{name}-world.obj")
            mesh = checked_mesh(trimesh.load(world_file, force="mesh"))
            params = PlannerParams(samples=args.samples)
            world = PlannerWorld(mesh_file(mesh, folder), resolve_gripper(args.gripper),
                                 params.object_mass, params.object_friction)  # fmt: skip
            poses, *_ = candidates_to_simulate(mesh, params, world)
            counted = CountedWorld(world)
            bridge = [counted.simulate(poses)]
            lone = counted.lone_hand_step_s()
            peer_rate = None
            if has_peer:
                stats, _ = peer(args.peer_python, world_file, args.gripper, CORES,
                                folder / "peer.json")  # fmt: skip
                peer_rate = stats["simulated"] / stats["total_s"]
            for lever, setup in coarser(counted).items():
                run = counted.simulate(poses, setup)
                bridge.append(counted.simulate(poses))
                reference = (bridge[-2].seconds + bridge[-1].seconds) / 2
                agree = sum(held(a) == held(b) for a, b in zip(bridge[0].scored, run.scored,
                                                               strict=True))  # fmt: skip
                levers.append((name, lever, reference / run.seconds, agree / len(poses)))
            steps = bridge[0].steps
            seconds = sum(b.seconds for b in bridge) / len(bridge)
            floor_rate = CORES * len(poses) / (steps * lone)
            bounds.append((name, len(poses), steps, seconds, lone, floor_rate, peer_rate))
            print(name, "done", flush=True)
            world.close()
    robot.close()

    print(f"\n{args.gripper}, {args.samples} samples; one core unless said\n")
    header = ["object", "candidates", "steps/cand", "ms/step", "cand/s", "lone hand ms/step",
              f"floor cand/s ({CORES} cores)", f"peer cand/s ({CORES} procs)",
              "10× peer"]  # fmt: skip
    print(" | ".join(header))
    print(" | ".join("---" for _ in header))
    for name, count, steps, seconds, lone, floor_rate, peer_rate in bounds:
        print(" | ".join([
            name, str(count), f"{steps / count:.0f}", f"{1000 * seconds / steps:.3f}",
            f"{count / seconds:.1f}",
            f"{1000 * lone:.3f}", f"{floor_rate:.1f}",
            "-" if peer_rate is None else f"{peer_rate:.1f}",
            "-" if peer_rate is None else f"{10 * peer_rate:.1f}",
        ]))  # fmt: skip
    print("\nobject | coarser physics | speed-up | verdicts as at the bridge's settings")
    print("--- | --- | --- | ---")
    for name, lever, speedup, agreement in levers:
        print(f"{name} | {lever} | {speedup:.2f}× | {agreement:.0%}")


if __name__ == "__main__":
    main()
