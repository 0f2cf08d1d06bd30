"""The simulated cameras' depth: perfect by default, or an active-stereo (D435-like) sensor."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh

from shapegrasp.schemas import CaptureRequest, RGBDFrame, SceneRequest
from shapegrasp.schemas.robot import DepthModel
from shapegrasp.services.perception.deproject import deproject, pixel_rays
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.depth_model import D435
from shapegrasp.sim.world import CameraSpec, SimWorld

HEIGHT = 0.6
"""m: the camera over the bare table, looking straight down"""


@pytest.fixture(scope="module")
def robot() -> Iterator[SimulatedRobot]:
    robot = SimulatedRobot()
    yield robot
    robot.close()


def table_from_above(camera: CameraSpec, seed: int = 0) -> RGBDFrame:
    """A frame of the bare table from `HEIGHT` straight above its centre."""
    world = SimWorld(camera, seed)
    optical = np.eye(4)
    optical[:3, :3] = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]  # x along y, z down
    optical[:3, 3] = [0.0, 0.0, HEIGHT]
    try:
        return world.capture_from(optical)
    finally:
        world.close()


def scene_frame(robot: SimulatedRobot, path: Path, **scene: object) -> RGBDFrame:
    robot.scene(SceneRequest(object=str(path), **scene))
    return robot.capture(CaptureRequest())


def test_perfect_depth_is_the_default_and_exact_whatever_the_seed(robot, box):
    assert SceneRequest(object=str(box)).depth is DepthModel.perfect
    first, second = (scene_frame(robot, box, seed=seed).depth for seed in (1, 2))
    np.testing.assert_array_equal(first, second)
    np.testing.assert_allclose(table_from_above(CameraSpec()).depth, HEIGHT, atol=1e-5)


def test_range_noise_on_a_plane_at_0_6_m_has_a_std_of_1_7_mm_and_5_percent_drop_out():
    frame = table_from_above(CameraSpec(depth_model=D435))
    measured = np.isfinite(frame.depth)
    range_error = (frame.depth - HEIGHT) * np.linalg.norm(pixel_rays(frame.intrinsics), axis=-1)
    assert np.std(range_error[measured]) == pytest.approx(0.0017, rel=0.03)
    assert abs(np.mean(range_error[measured])) < 1e-4
    assert 1 - measured.mean() == pytest.approx(0.05, abs=0.005)


def test_a_top_face_at_grazing_incidence_loses_returns_and_a_face_seen_head_on_keeps_them(
    robot, tmp_path
):
    tall = tmp_path / "tall.obj"
    trimesh.creation.box((0.10, 0.10, 0.22)).export(tall)  # its top is 8 cm below the camera
    perfect = scene_frame(robot, tall)
    lowest, highest = robot.world.ground_truth_mesh().bounds
    points = deproject(perfect.depth, perfect.intrinsics, perfect.camera_pose)
    top = np.abs(points[..., 2] - highest[2]) < 1e-3  # seen at about 80°
    front = np.abs(points[..., 0] - lowest[0]) < 1e-3  # facing the camera
    assert top.sum() > 1000 and front.sum() > 10000
    stereo = scene_frame(robot, tall, depth=DepthModel.active_stereo).depth
    assert np.isfinite(stereo[top]).mean() < 0.25
    assert np.isfinite(stereo[front]).mean() >= 0.9


def test_the_same_seed_gives_the_same_noisy_depth_and_another_seed_another(robot, box):
    first, again, other = (
        scene_frame(robot, box, depth=DepthModel.active_stereo, seed=seed).depth
        for seed in (5, 5, 6)
    )
    assert first.dtype == np.float32
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other, equal_nan=True)


def test_segmentation_finds_a_box_in_a_noisy_frame(robot, box):
    frame = scene_frame(robot, box, depth=DepthModel.active_stereo, seed=3)
    points = segment(frame).points
    half = np.array([0.025, 0.03, 0.05])  # the 5 × 6 × 10 cm box, standing at the origin
    inside = np.all(np.abs(points - [0.0, 0.0, half[2]]) <= half + 0.005, axis=1)
    assert inside.mean() > 0.98
    assert points[:, 2].max() == pytest.approx(0.10, abs=0.01)
