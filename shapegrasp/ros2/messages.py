"""What a run says, as ROS 2 messages (rosbags' Jazzy types), and their CDR bytes.

A shape update becomes a `Marker` (TRIANGLE_LIST, frame `world`, placed by the object's pose
T_r), a `PointCloud2` of the camera's view, a `PoseArray` of the planned grasps and a
`TFMessage` with `world` → `shapegrasp_object`; every run event a `String` of its JSON::

    for topic, message in shape_messages(update, stamp_ns=time.time_ns()):
        payload = cdr(message)  # what rmw_zenoh puts on topic.key(domain_id)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shapegrasp.ros2.names import (
    CLOUD,
    EVENTS,
    GRASPS,
    OBJECT_FRAME,
    SHAPE,
    TF,
    WORLD,
    RosTopic,
    typestore,
)
from shapegrasp.schemas import Pose, RunEvent, ShapeUpdate

SHAPE_COLOUR = (0.2, 0.6, 1.0, 0.8)
"""RGBA of the shape's marker"""

RosMessage = Any
"""an instance of one of rosbags' generated message classes"""


def _types() -> dict[str, type]:
    return typestore().types


def cdr(message: RosMessage) -> bytes:
    """The message in CDR (little-endian, with its 4-byte encapsulation header)."""
    return bytes(typestore().serialize_cdr(message, message.__msgtype__))


def from_cdr(data: bytes, msgtype: str) -> RosMessage:
    return typestore().deserialize_cdr(data, msgtype)


def header(stamp_ns: int, frame_id: str = WORLD) -> RosMessage:
    types = _types()
    time = types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000
    )
    return types["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


def ros_pose(pose: Pose) -> RosMessage:
    types = _types()
    x, y, z = pose.position
    qx, qy, qz, qw = pose.orientation
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=z),
        orientation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
    )


def triangle_marker(
    vertices: np.ndarray, faces: np.ndarray, pose: Pose, stamp_ns: int, marker_id: int = 0
) -> RosMessage:
    """A TRIANGLE_LIST marker in `world`: the triangles in the frame that `pose` places."""
    types = _types()
    marker_type = types["visualization_msgs/msg/Marker"]
    point, colour = types["geometry_msgs/msg/Point"], types["std_msgs/msg/ColorRGBA"]
    corners = np.asarray(vertices, dtype=float)[np.asarray(faces).reshape(-1)]
    r, g, b, a = SHAPE_COLOUR
    return marker_type(
        header=header(stamp_ns),
        ns="shapegrasp",
        id=marker_id,
        type=marker_type.TRIANGLE_LIST,
        action=marker_type.ADD,
        pose=ros_pose(pose),
        scale=types["geometry_msgs/msg/Vector3"](x=1.0, y=1.0, z=1.0),
        color=colour(r=r, g=g, b=b, a=a),
        lifetime=types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
        frame_locked=False,
        points=[point(x=float(x), y=float(y), z=float(z)) for x, y, z in corners],
        colors=[],
        texture_resource="",
        texture=types["sensor_msgs/msg/CompressedImage"](
            header=header(stamp_ns), format="", data=np.zeros(0, np.uint8)
        ),
        uv_coordinates=[],
        text="",
        mesh_resource="",
        mesh_file=types["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False,
    )


def point_cloud(points: np.ndarray, stamp_ns: int) -> RosMessage:
    """An unordered PointCloud2 in `world` with float32 fields x, y, z."""
    types = _types()
    field = types["sensor_msgs/msg/PointField"]
    xyz = np.ascontiguousarray(points, dtype="<f4")
    return types["sensor_msgs/msg/PointCloud2"](
        header=header(stamp_ns),
        height=1,
        width=len(xyz),
        fields=[
            field(name=name, offset=4 * i, datatype=field.FLOAT32, count=1)
            for i, name in enumerate("xyz")
        ],
        is_bigendian=False,
        point_step=12,
        row_step=12 * len(xyz),
        data=xyz.view(np.uint8).reshape(-1),
        is_dense=True,
    )


def cloud_points(message: RosMessage) -> np.ndarray:
    """The N×3 points of a PointCloud2 that `point_cloud` made."""
    return np.frombuffer(message.data.tobytes(), "<f4").reshape(-1, 3).astype(float)


def pose_array(poses: list[Pose], stamp_ns: int) -> RosMessage:
    return _types()["geometry_msgs/msg/PoseArray"](
        header=header(stamp_ns), poses=[ros_pose(p) for p in poses]
    )


def transform(parent: str, child: str, pose: Pose, stamp_ns: int) -> RosMessage:
    types = _types()
    x, y, z = pose.position
    qx, qy, qz, qw = pose.orientation
    return types["geometry_msgs/msg/TransformStamped"](
        header=header(stamp_ns, parent),
        child_frame_id=child,
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
            rotation=types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
        ),
    )


def shape_messages(update: ShapeUpdate, stamp_ns: int) -> list[tuple[RosTopic, RosMessage]]:
    """The messages of one shape update, all in `world`: the canonical frame's evidence and
    grasps moved by the object's pose at that attempt."""
    pose, world = update.object_pose, update.object_pose.matrix()
    seen = update.camera_cloud or update.cloud
    points = seen.points @ world[:3, :3].T + world[:3, 3]
    grasps = [Pose.from_matrix(world @ g.matrix()) for g in update.grasps]
    tf = _types()["tf2_msgs/msg/TFMessage"](
        transforms=[transform(WORLD, OBJECT_FRAME, pose, stamp_ns)]
    )
    return [
        (TF, tf),
        (SHAPE, triangle_marker(update.mesh.vertices, update.mesh.faces, pose, stamp_ns)),
        (CLOUD, point_cloud(points, stamp_ns)),
        (GRASPS, pose_array(grasps, stamp_ns)),
    ]


def event_message(event: RunEvent) -> tuple[RosTopic, RosMessage]:
    return EVENTS, _types()["std_msgs/msg/String"](data=event.model_dump_json())
