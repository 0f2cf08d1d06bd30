"""A bare cloud knows where it was seen from: its normals face the sensor, a PLY may say, or
the user does; the space before the seen surface then bounds its completion."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shapegrasp.app.cli import main
from shapegrasp.geometry.files import read_cloud, read_viewpoint, write_cloud
from shapegrasp.schemas import (
    CaptureRequest,
    CompletionRequest,
    LookAtCamera,
    PointCloud,
    SceneRequest,
)
from shapegrasp.services.completion.complete import other_views
from shapegrasp.services.completion.viewpoint import implied_viewpoint
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

CAN_HEIGHT = 0.10
EYE = (-0.50, 0.10, 0.16)
"""a camera a little above the can's top, looking at it"""


@pytest.fixture(scope="module")
def can(tmp_path_factory):
    """(the can's cloud as a PLY with normals facing the camera, the camera's eye)."""
    folder = tmp_path_factory.mktemp("can")
    trimesh.creation.cylinder(radius=0.033, height=CAN_HEIGHT, sections=48).export(
        folder / "can.obj"
    )
    camera = LookAtCamera(eye=EYE, target=(0.0, 0.0, 0.06), fov_deg=42, width=640, height=480)
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(folder / "can.obj"), camera=camera))
        frame = robot.capture(CaptureRequest())
    finally:
        robot.close()
    assert np.allclose(frame.camera_pose.position, EYE)  # the scene's camera stands there
    seen = segment(frame)
    assert (seen.points[:, 2] > CAN_HEIGHT - 0.004).sum() > 100  # its top face is seen
    cloud = PointCloud(points=seen.points, normals=seen.normals)
    return write_cloud(cloud, folder / "can.ply"), np.array(EYE)


def test_the_viewpoint_a_clouds_normals_face_lies_towards_its_camera(can):
    path, eye = can
    cloud = read_cloud(path)
    found = implied_viewpoint(cloud.points, cloud.normals)
    centre = cloud.points.mean(axis=0)
    towards, truly = found - centre, eye - centre
    cosine = towards @ truly / np.linalg.norm(towards) / np.linalg.norm(truly)
    assert np.degrees(np.arccos(cosine)) < 30


def test_another_view_carves_from_the_viewpoint_its_normals_face_and_one_without_does_not(can):
    path, eye = can
    cloud = read_cloud(path)
    bare = PointCloud(points=cloud.points)
    request = CompletionRequest(cloud=cloud, views=[bare, cloud])
    others = other_views(request, np.vstack([bare.points, cloud.points]), None, None)
    [view] = others  # the bare view is surface evidence only
    assert np.allclose(view.points, cloud.points)
    before_the_top = np.array([[0.0, 0.0, CAN_HEIGHT + 0.02]])  # seen empty above the top
    inside = np.array([[0.0, 0.0, CAN_HEIGHT / 2]])
    assert view.camera.free(before_the_top)[0] > 0 and view.camera.free(inside)[0] <= 0
    assert np.linalg.norm(view.camera.origin - eye) < 0.5  # the side the can was seen from


def test_a_can_seen_from_a_little_above_and_completed_from_its_cloud_alone_is_no_taller(
    can, tmp_path
):
    path, _ = can
    out, summary = tmp_path / "can.obj", tmp_path / "can.json"
    argv = ["complete", "--cloud", str(path), "--out", str(out), "--json", str(summary)]
    assert main(argv) == 0
    said = json.loads(summary.read_text())
    assert said["viewpoint_from"] == "the normals"
    assert trimesh.load(out).bounds[1, 2] <= CAN_HEIGHT + 0.005


def test_a_cloud_file_says_its_viewpoint_in_a_ply_comment_or_a_pcd_header(tmp_path):
    ply = tmp_path / "seen.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\ncomment viewpoint -0.5 0.1 0.3\nelement vertex 1\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n"
    )
    assert read_viewpoint(ply).tolist() == [-0.5, 0.1, 0.3]
    pcd = tmp_path / "seen.pcd"
    header = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
    pcd.write_text(header + "VIEWPOINT 1 2 3 1 0 0 0\nPOINTS 1\nDATA ascii\n0 0 0\n")
    assert read_viewpoint(pcd).tolist() == [1.0, 2.0, 3.0]
    pcd.write_text(header + "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1\nDATA ascii\n0 0 0\n")
    assert read_viewpoint(pcd) is None  # PCL's default says nothing
