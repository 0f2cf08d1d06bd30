"""Time one simulated grasp attempt (approach, close, lift) per gripper, on one CPU core.

    .venv/bin/python bench/grasp.py [--attempts 20]

Each attempt: a fresh top grasp at a new yaw on a bundled object, executed by the simulated
robot (pre-grasp 0.10 m out, move in, close, lift 0.10 m). Prints the median, 90th percentile
and worst wall time per attempt beside the issue's 1.5 s budget, and the fraction held.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import Empty, LiftRequest, SceneRequest
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.services.robot_bridge.picture import top_grasp

BUDGET_S = 1.5
DATA = Path(pybullet_data.getDataPath())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--attempts", type=int, default=20)
    args = parser.parse_args()
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    scratch = Path(tempfile.mkdtemp())
    box = scratch / "box.obj"
    trimesh.creation.box((0.05, 0.06, 0.10)).export(box)
    objects = {"box 5×6×10 cm": box, "mug": DATA / "objects" / "mug.obj"}
    print(
        f"{'gripper':<14}{'object':<16}{'median s':>9}{'p90 s':>8}{'worst s':>9}"
        f"{'budget':>8}{'held':>7}"
    )
    for gripper in ("robotiq_2f85", "barrett"):
        for name, path in objects.items():
            robot = SimulatedRobot()
            times, held = [], 0
            for attempt in range(args.attempts):
                robot.scene(SceneRequest(object=str(path), gripper=gripper))
                height = float(robot.world.object_mesh.extents[2])
                grasp = top_grasp(height)
                yaw = Rotation.from_euler("z", np.pi * attempt / args.attempts)
                turned = yaw * Rotation.from_quat(grasp.pose.orientation)
                pose = grasp.pose.model_copy(update={"orientation": tuple(turned.as_quat())})
                grasp = grasp.model_copy(update={"pose": pose})
                start = time.perf_counter()
                robot.execute_grasp(grasp)
                held += robot.lift(LiftRequest()).held
                times.append(time.perf_counter() - start)
                robot.release(Empty())
            robot.close()
            median, p90, worst = np.median(times), np.percentile(times, 90), max(times)
            print(
                f"{gripper:<14}{name:<16}{median:>9.3f}{p90:>8.3f}{worst:>9.3f}"
                f"{median / BUDGET_S:>7.0%} {held / args.attempts:>6.0%}"
            )


if __name__ == "__main__":
    main()
