"""Time perception on 640×480 frames of the simulated world: segmentation and tracking.

    .venv/bin/python bench/perception.py [--repeats 20]

Prints the median and 90th percentile wall time per object, and the accuracy beside it
(fraction of segmented points within 3 mm of the true surface; tracking error after a
5 cm, 30° move).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import Pose
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.perception.tracking import track
from shapegrasp.sim.world import SimWorld

DATA = Path(pybullet_data.getDataPath())


def timed(call, repeats: int) -> tuple[float, float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), float(np.percentile(times, 90)), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    box = Path(tempfile.mkdtemp()) / "box.obj"
    trimesh.creation.box((0.06, 0.08, 0.12)).export(box)
    objects = {
        "box": (box, 1.0),
        "mug": (DATA / "objects" / "mug.obj", 1.0),
        "duck": (DATA / "duck_vhacd.obj", 0.1),
        "blob000": (DATA / "random_urdfs" / "000" / "000.obj", 0.015),
    }
    print(
        f"{'object':8s} {'segment median/p90 s':>22s} {'track median/p90 s':>20s} "
        f"{'within 3 mm':>12s} {'track error':>16s}"
    )
    for name, (path, scale) in objects.items():
        world = SimWorld()
        world.load_object(path, yaw=0.3, scale=scale)
        frame = world.capture()
        seg_med, seg_p90, found = timed(lambda f=frame: segment(f), args.repeats)
        distance = np.abs(
            trimesh.proximity.signed_distance(world.ground_truth_mesh(), found.points)
        )
        before = world.ground_truth_pose()
        turn = Rotation.from_euler("z", 30, degrees=True)
        world.set_object_pose(
            Pose(
                position=tuple(np.array(before.position) + np.array([0.03, 0.04, 0.0])),
                orientation=tuple((turn * Rotation.from_quat(before.orientation)).as_quat()),
            )
        )
        moved = world.capture()
        truth = world.ground_truth_pose().matrix() @ np.linalg.inv(before.matrix())
        trk_med, trk_p90, result = timed(
            lambda f=moved, c=found.points: track(c, segment(f).points), args.repeats
        )
        centre = found.points.mean(axis=0)
        error = np.linalg.norm(
            (result.transform[:3, :3] - truth[:3, :3]) @ centre
            + result.transform[:3, 3]
            - truth[:3, 3]
        )
        angle = np.degrees(
            Rotation.from_matrix(result.transform[:3, :3] @ truth[:3, :3].T).magnitude()
        )
        print(
            f"{name:8s} {seg_med:10.3f} / {seg_p90:.3f} "
            f"{trk_med:10.3f} / {trk_p90:.3f} {np.mean(distance < 0.003):12.4f} "
            f"{error * 1e3:6.1f} mm {angle:4.1f}°"
        )
        world.close()
    print("tracking time includes segmenting the new frame")


if __name__ == "__main__":
    main()
