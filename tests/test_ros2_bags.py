"""`shapegrasp complete --bag`: a depth image and its camera info from a ROS 2 bag that rosbags
writes, completed as the same frame is through `--cloud` and `--camera`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from shapegrasp.app.cli import main
from shapegrasp.evaluation.metrics import chamfer, surface_points
from shapegrasp.geometry.camera_file import write_camera
from shapegrasp.geometry.files import write_cloud
from shapegrasp.ros2.bags import depth_metres, read_depth_frame
from shapegrasp.ros2.messages import header, transform
from shapegrasp.ros2.names import typestore
from shapegrasp.schemas import PointCloud, Pose, RGBDFrame
from shapegrasp.services.perception.segment import segment

DEPTH, INFO = "/camera/depth/image_rect_raw", "/camera/depth/camera_info"
OPTICAL = "camera_depth_optical_frame"
STAMP_NS = 1_700_000_000_000_000_000


def image(depth: np.ndarray, encoding: str) -> object:
    """A sensor_msgs/Image of `depth` in metres: 32FC1 as it is, 16UC1 in millimetres."""
    pixels = (
        depth.astype("<f4")
        if encoding == "32FC1"
        else np.nan_to_num(depth * 1000, nan=0).round().astype("<u2")
    )
    height, width = depth.shape
    return typestore().types["sensor_msgs/msg/Image"](
        header=header(STAMP_NS, OPTICAL),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * pixels.itemsize,
        data=pixels.view(np.uint8).reshape(-1),
    )


def camera_info(frame: RGBDFrame) -> object:
    types, k = typestore().types, frame.intrinsics
    return types["sensor_msgs/msg/CameraInfo"](
        header=header(STAMP_NS, OPTICAL),
        height=k.height,
        width=k.width,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], float),
        r=np.eye(3).reshape(-1),
        p=np.array([k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0], float),
        binning_x=0,
        binning_y=0,
        roi=types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )


def write_bag(path: Path, frame: RGBDFrame, links: list[tuple[str, str, Pose]]) -> Path:
    """A ROS 2 bag (MCAP storage) of one frame: its depth, its camera info and `links`
    (parent, child, pose) on /tf_static."""
    store = typestore()
    messages = [(DEPTH, image(frame.depth, "32FC1")), (INFO, camera_info(frame))]
    if links:
        transforms = [transform(parent, child, pose, STAMP_NS) for parent, child, pose in links]
        messages.append(
            ("/tf_static", store.types["tf2_msgs/msg/TFMessage"](transforms=transforms))
        )
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, message in messages:
            connection = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connection, STAMP_NS, store.serialize_cdr(message, message.__msgtype__))
    return path


def completed(argv: list[str], out: Path) -> dict:
    summary = out.with_suffix(".json")
    assert main(["complete", *argv, "--out", str(out), "--json", str(summary)]) == 0
    return json.loads(summary.read_text())


def test_a_bag_of_a_depth_frame_completes_to_the_mesh_of_its_cloud_and_camera(box_view, tmp_path):
    frame = box_view
    bag = write_bag(tmp_path / "seen", frame, [("world", OPTICAL, frame.camera_pose)])
    found = segment(frame)
    cloud = write_cloud(PointCloud(points=found.points, normals=found.normals), tmp_path / "c.ply")
    camera = write_camera(frame.view(), tmp_path / "camera.json")
    from_bag = completed(
        ["--bag", str(bag), "--depth-topic", DEPTH, "--info-topic", INFO], tmp_path / "bag.obj"
    )
    completed(["--cloud", str(cloud), "--camera", str(camera)], tmp_path / "cloud.obj")
    assert from_bag["frame"] == "world" and from_bag["camera_frame"] == OPTICAL
    a, b = (trimesh.load(tmp_path / name) for name in ("bag.obj", "cloud.obj"))
    assert chamfer(surface_points(a), surface_points(b)) * 1e3 <= 0.5


def test_the_camera_pose_is_the_chain_of_the_bags_transforms_from_the_world(box_view, tmp_path):
    frame = box_view
    link = Pose(position=(0.1, -0.2, 0.3), orientation=(0.0, 0.0, 0.3826834, 0.9238795))
    optical = Pose.from_matrix(np.linalg.inv(link.matrix()) @ frame.camera_pose.matrix())
    links = [("camera_link", OPTICAL, optical), ("world", "camera_link", link)]
    bag = write_bag(tmp_path / "chained", frame, links)
    found = read_depth_frame(bag, DEPTH, INFO)
    assert np.allclose(found.camera_pose.matrix(), frame.camera_pose.matrix(), atol=1e-9)
    assert read_depth_frame(bag, DEPTH, INFO, world_frame="map").camera_pose is None
    assert np.array_equal(np.isnan(found.depth), np.isnan(frame.depth))
    assert found.intrinsics == frame.intrinsics and found.warnings == []


def test_a_bag_without_transforms_completes_in_the_frame_of_the_table_it_sees(box_view, tmp_path):
    frame = box_view
    bag = write_bag(tmp_path / "bare", frame, [])
    argv = ["--bag", str(bag), "--depth-topic", DEPTH, "--info-topic", INFO]
    summary = completed([*argv, "--method", "convex_hull"], tmp_path / "hull.obj")
    assert summary["frame"] == "table"
    eye = np.array(frame.camera_pose.position)  # the table top is z = 0 in the world
    found = np.array(Pose.model_validate(summary["camera_pose"]).position)
    assert found[2] == pytest.approx(eye[2], abs=0.005)  # the camera's height over the table
    hull = trimesh.load(tmp_path / "hull.obj")
    assert hull.bounds[0, 2] == pytest.approx(0.0, abs=0.006)
    assert hull.bounds[1, 2] == pytest.approx(0.12, abs=0.006)  # the box stands on the table


def test_a_16UC1_depth_image_reads_in_metres_and_a_zero_as_no_measurement():
    depth = np.array([[0.5, np.nan], [1.25, 0.0]])
    metres = depth_metres(image(depth, "16UC1"))
    assert metres.dtype == np.float32 and metres[0, 0] == pytest.approx(0.5)
    assert metres[1, 0] == pytest.approx(1.25) and np.isnan(metres[0, 1]) and np.isnan(metres[1, 1])


def test_a_bag_without_the_named_topic_says_which_topics_it_has(box_view, tmp_path, capsys):
    frame = box_view
    bag = write_bag(tmp_path / "seen", frame, [])
    argv = ["complete", "--bag", str(bag), "--depth-topic", "/depth", "--info-topic", INFO]
    assert main([*argv, "--out", str(tmp_path / "x.obj")]) == 2
    said = capsys.readouterr().err
    assert "no topic '/depth'" in said and DEPTH in said and INFO in said
    assert main(["complete", "--bag", str(bag), "--out", str(tmp_path / "x.obj")]) == 2
    assert "--bag needs --depth-topic and --info-topic" in capsys.readouterr().err


def test_a_ros1_bag_reads_its_camera_infos_ros1_field_names(box_view, tmp_path):
    store = get_typestore(Stores.ROS1_NOETIC)
    types, k, frame = store.types, box_view.intrinsics, box_view
    time = types["builtin_interfaces/msg/Time"](sec=STAMP_NS // 10**9, nanosec=0)
    header = types["std_msgs/msg/Header"](seq=0, stamp=time, frame_id=OPTICAL)
    pixels = frame.depth.astype("<f4")
    depth = types["sensor_msgs/msg/Image"](
        header=header,
        height=k.height,
        width=k.width,
        encoding="32FC1",
        is_bigendian=0,
        step=k.width * 4,
        data=pixels.view(np.uint8).reshape(-1),
    )
    info = types["sensor_msgs/msg/CameraInfo"](
        header=header,
        height=k.height,
        width=k.width,
        distortion_model="plumb_bob",
        D=np.zeros(5),
        K=np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], float),
        R=np.eye(3).reshape(-1),
        P=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )
    bag = tmp_path / "seen.bag"
    with Writer1(bag) as writer:
        for topic, message in ((DEPTH, depth), (INFO, info)):
            connection = writer.add_connection(topic, message.__msgtype__, typestore=store)
            writer.write(connection, STAMP_NS, store.serialize_ros1(message, message.__msgtype__))
    found = read_depth_frame(bag, DEPTH, INFO)
    assert found.intrinsics == k and found.camera_pose is None
    assert np.array_equal(np.isnan(found.depth), np.isnan(frame.depth))
