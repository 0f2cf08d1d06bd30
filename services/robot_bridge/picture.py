"""Pictures of the simulated robot at a grasp, for people: PNG via PyBullet's TinyRenderer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image
from scipy.spatial.transform import Rotation

from shapegrasp.schemas import Empty, GraspRequest, LiftRequest, Pose, SceneRequest
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.world import View

TOP_GRASP_DEPTH = 0.11
"""Palm-to-surface distance of the default top grasp, m (the middle of the paper's D)."""


VIEW_OFFSET = (0.42, -0.42, 0.22)
"""Camera of the picture relative to the point between palm and object, m."""


def top_grasp(height: float, depth: float = TOP_GRASP_DEPTH) -> GraspRequest:
    """A top-down grasp over the table origin with the palm `depth` above `height`."""
    down = Rotation.from_euler("x", 180, degrees=True).as_quat()
    return GraspRequest(pose=Pose(position=(0.0, 0.0, height + depth), orientation=tuple(down)))


def grasp_picture(
    scene: SceneRequest,
    grasp: GraspRequest | None = None,
    lift: bool = False,
) -> tuple[np.ndarray, bool]:
    """(RGB picture, held) of the hand closed at `grasp` (a top grasp if None), lifted or not.

    `held` is the lift's outcome, or whether the hand touches the object when not lifting.
    """
    robot = SimulatedRobot(seed=scene.seed)
    try:
        robot.scene(scene)
        height = float(robot.world.object_mesh.extents[2])
        outcome = robot.execute_grasp(grasp or top_grasp(height))
        held = robot.lift(LiftRequest()).held if lift else outcome.contact
        palm = np.array(outcome.palm.position)
        target = (palm + np.array([*scene.position, height / 2])) / 2
        view = View(eye=tuple(target + np.array(VIEW_OFFSET)), target=tuple(target))
        picture = robot.world.picture(view)
        robot.release(Empty())
        return picture, bool(held)
    finally:
        robot.close()


def save_png(picture: np.ndarray, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(picture).save(path)
    return path
