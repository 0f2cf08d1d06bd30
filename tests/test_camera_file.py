"""Camera files (`--camera`): the two forms, their errors, and what a run writes beside a cloud."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from shapegrasp.geometry.camera_file import parse_camera, read_camera, write_camera
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas.geometry import optical_pose
from shapegrasp.sim.world import SimWorld

LOOK_AT = {
    "eye": [-0.55, 0.0, 0.30],
    "target": [0.0, 0.0, 0.05],
    "fov_deg": 42.0,
    "width": 640,
    "height": 480,
}


def write(folder: Path, data: object, name: str = "camera.json") -> Path:
    path = folder / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def test_a_look_at_camera_is_the_simulated_table_camera_it_describes():
    world = SimWorld()
    try:
        spec = world.camera
        eye, target = spec.eye(world.object_xy)
        frame = world.capture()
    finally:
        world.close()
    data = {
        "eye": eye.tolist(),
        "target": target.tolist(),
        "fov_deg": spec.vertical_fov_deg,
        "width": spec.width,
        "height": spec.height,
    }
    view = parse_camera(data)
    assert view.intrinsics == frame.intrinsics
    assert np.allclose(view.pose.matrix(), frame.camera_pose.matrix(), atol=1e-9)


def test_a_look_at_camera_looks_along_its_optical_z_with_image_y_down():
    view = parse_camera(LOOK_AT)
    pose = view.pose.matrix()
    forward = np.subtract(LOOK_AT["target"], LOOK_AT["eye"])
    assert np.allclose(pose[:3, 2], forward / np.linalg.norm(forward))
    assert pose[2, 1] < 0, "image y (down) points away from +z"
    assert np.allclose(pose[:3, 3], LOOK_AT["eye"])
    k = view.intrinsics
    assert (k.cx, k.cy) == (319.5, 239.5) and k.fx == k.fy
    assert k.fy == pytest.approx(240 / np.tan(np.radians(21.0)))


def test_a_written_camera_reads_back_as_the_same_view(tmp_path):
    view = parse_camera(LOOK_AT)
    path = write_camera(view, tmp_path / "camera_00.json")
    written = json.loads(path.read_text())
    assert set(written) == {"K", "pose", "width", "height"}
    again = read_camera(path)
    assert again.intrinsics == view.intrinsics
    assert np.allclose(again.pose.matrix(), view.pose.matrix(), atol=1e-12)


def test_a_matrix_camera_gives_its_intrinsics_and_pose():
    pose = optical_pose(np.array([0.3, -0.4, 0.5]), np.array([0.0, 0.0, 0.1])).matrix()
    data = {
        "K": [[600.0, 0.0, 320.0], [0.0, 610.0, 240.0], [0.0, 0.0, 1.0]],
        "pose": pose.tolist(),
        "width": 640,
        "height": 480,
    }
    view = parse_camera(data)
    k = view.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (600, 610, 320, 240, 640, 480)
    assert np.allclose(view.pose.matrix(), pose, atol=1e-12)


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ([1, 2, 3], "must hold a JSON object, not list"),
        ({"width": 640, "height": 480}, "neither a look-at camera"),
        ({**LOOK_AT, "K": np.eye(3).tolist()}, "mixes a look-at camera"),
        ({**LOOK_AT, "fov_deg": 0}, "fov_deg: Input should be greater than 0"),
        ({k: v for k, v in LOOK_AT.items() if k != "target"}, "target: Field required"),
        ({**LOOK_AT, "up": [0, 0, 1]}, "up: Extra inputs are not permitted"),
        ({**LOOK_AT, "target": LOOK_AT["eye"]}, "eye and target are the same point"),
        ({**LOOK_AT, "eye": [0.0, 0.0, 1.0], "target": [0.0, 0.0, 0.0]}, "straight up or down"),
        ({**LOOK_AT, "width": 0}, "width: Input should be greater than 0"),
        (
            {
                "K": [[600, 0, 320], [0, 600, 240]],
                "pose": np.eye(4).tolist(),
                "width": 640,
                "height": 480,
            },
            r"K must be 3×3, got 2 rows of \[3\] numbers",
        ),
        (
            {
                "K": np.eye(3).tolist(),
                "pose": np.eye(4)[:, :3].tolist(),
                "width": 640,
                "height": 480,
            },
            r"pose must be 4×4, got 4 rows of \[3\] numbers",
        ),
        (
            {
                "K": [[600, 1, 320], [0, 600, 240], [0, 0, 1]],
                "pose": np.eye(4).tolist(),
                "width": 640,
                "height": 480,
            },
            "no skew",
        ),
        (
            {
                "K": [[600, 0, 320], [0, 600, 240], [0, 0, 2]],
                "pose": np.eye(4).tolist(),
                "width": 640,
                "height": 480,
            },
            r"last row of K must be \[0, 0, 1\]",
        ),
        (
            {
                "K": [[-600, 0, 320], [0, 600, 240], [0, 0, 1]],
                "pose": np.eye(4).tolist(),
                "width": 640,
                "height": 480,
            },
            "fx: Input should be greater than 0",
        ),
        (
            {
                "K": np.eye(3).tolist(),
                "pose": (2 * np.eye(4)).tolist(),
                "width": 640,
                "height": 480,
            },
            r"last row of pose must be \[0, 0, 0, 1\]",
        ),
        (
            {
                "K": np.eye(3).tolist(),
                "pose": np.diag([1.0, 1.0, 2.0, 1.0]).tolist(),
                "width": 640,
                "height": 480,
            },
            "the rotation of pose is not a rotation",
        ),
        (
            {
                "K": np.eye(3).tolist(),
                "pose": np.diag([1.0, 1.0, -1.0, 1.0]).tolist(),
                "width": 640,
                "height": 480,
            },
            "det = -1.000",
        ),
    ],
)
def test_a_bad_camera_file_is_refused_naming_the_problem(tmp_path, data, words):
    with pytest.raises(InvalidRequest, match=words) as error:
        read_camera(write(tmp_path, data))
    assert str(tmp_path / "camera.json") in error.value.message


def test_a_missing_or_unreadable_camera_file_is_refused(tmp_path):
    with pytest.raises(InvalidRequest, match="does not exist"):
        read_camera(tmp_path / "nope.json")
    with pytest.raises(InvalidRequest, match="is not readable JSON"):
        read_camera(write(tmp_path, "{eye: [0, 0, 1]"))
    with pytest.raises(InvalidRequest, match="is not readable JSON"):
        read_camera(write(tmp_path, '{"eye": [NaN, 0, 1]}'))
