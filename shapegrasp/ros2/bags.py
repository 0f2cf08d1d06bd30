"""Depth frames from a recorded bag: ROS 2 (MCAP or SQLite) or ROS 1, read with rosbags.

A frame is one `sensor_msgs/msg/Image` (16UC1 in millimetres or 32FC1 in metres) with the
`sensor_msgs/msg/CameraInfo` whose header stamp is nearest its own. Where the bag's
`/tf_static` and `/tf` (up to the image's stamp) link the image's frame (its optical frame) to
`world_frame`, the frame also has the camera's pose::

    frame = read_depth_frame(Path("kitchen"), "/camera/depth/image_rect_raw",
                             "/camera/depth/camera_info")
    frame.depth  # H×W float32 metres, NaN where nothing was measured
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.ros2.messages import RosMessage
from shapegrasp.ros2.names import WORLD, typestore
from shapegrasp.schemas import CameraIntrinsics, Pose

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPICS = ("/tf_static", "/tf")
DEPTH_ENCODINGS = {
    "16UC1": (np.uint16, 1e-3),
    "mono16": (np.uint16, 1e-3),
    "32FC1": (np.float32, 1),
}
"""image encoding → its pixel type and the metres per unit"""


@dataclass(frozen=True)
class BagFrame:
    depth: np.ndarray
    """H×W float32 metres along the optical axis, NaN where there is no measurement"""
    intrinsics: CameraIntrinsics
    frame_id: str
    stamp_ns: int
    """the image's header stamp, ns since the epoch"""
    camera_pose: Pose | None
    """the optical frame in `world_frame`, when the bag's transforms link them"""
    warnings: list[str] = field(default_factory=list)


def read_depth_frame(
    bag: Path, depth_topic: str, info_topic: str, index: int = 0, world_frame: str = WORLD
) -> BagFrame:
    """The `index`-th depth image of `depth_topic`; InvalidRequest naming what is missing."""
    what = f"bag {str(bag)!r}"
    if not bag.exists():
        raise InvalidRequest(f"{what} does not exist")
    try:
        reader = AnyReader([bag], default_typestore=typestore())
        reader.open()
    except Exception as error:  # rosbags raises its own error types per storage
        raise InvalidRequest(f"{what} is not a readable bag: {error}") from None
    try:
        depth = _topic(reader, depth_topic, IMAGE, what)
        info = _topic(reader, info_topic, CAMERA_INFO, what)
        found = next(itertools.islice(reader.messages(connections=depth), index, None), None)
        if found is None:
            count = sum(c.msgcount for c in depth)
            raise InvalidRequest(f"{what}: {depth_topic} holds {count} images, no image {index}")
        connection, _, raw = found
        image = reader.deserialize(raw, connection.msgtype)
        stamp_ns = _stamp_ns(image.header)
        infos = [reader.deserialize(r, c.msgtype) for c, _, r in reader.messages(info)]
        if not infos:
            raise InvalidRequest(f"{what}: {info_topic} holds no CameraInfo")
        camera_info = min(infos, key=lambda m: abs(_stamp_ns(m.header) - stamp_ns))
        transforms = [c for c in reader.connections if c.topic in TF_TOPICS]
        links = [
            (stamped, c.topic == "/tf_static")
            for c, _, r in (reader.messages(transforms) if transforms else [])  # [] reads all
            for stamped in reader.deserialize(r, c.msgtype).transforms
        ]
    finally:
        reader.close()
    intrinsics, warnings = _intrinsics(camera_info, image, what)
    known = [t for t, static in links if static or _stamp_ns(t.header) <= stamp_ns]
    return BagFrame(
        depth=depth_metres(image, what),
        intrinsics=intrinsics,
        frame_id=image.header.frame_id,
        stamp_ns=stamp_ns,
        camera_pose=_pose_in(world_frame, image.header.frame_id, known),
        warnings=warnings,
    )


def _stamp_ns(header: RosMessage) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def depth_metres(image: RosMessage, what: str = "image") -> np.ndarray:
    """A depth image in metres (float32), NaN where it holds 0 or no finite value."""
    if image.encoding not in DEPTH_ENCODINGS:
        raise InvalidRequest(
            f"{what}: depth encoding {image.encoding!r} is not one of {sorted(DEPTH_ENCODINGS)}"
        )
    kind, scale = DEPTH_ENCODINGS[image.encoding]
    dtype = np.dtype(kind).newbyteorder(">" if image.is_bigendian else "<")
    row = image.width * dtype.itemsize
    if image.step < row or len(image.data) < image.step * image.height:
        raise InvalidRequest(
            f"{what}: {image.height} rows of step {image.step} do not hold {image.width} "
            f"{image.encoding} pixels in {len(image.data)} bytes"
        )
    rows = np.asarray(image.data, np.uint8)[: image.step * image.height]
    pixels = rows.reshape(image.height, image.step)[:, :row].copy().view(dtype)
    metres = pixels.astype(np.float32) * np.float32(scale)
    metres[~np.isfinite(metres) | (metres <= 0)] = np.nan
    return metres


def _topic(reader: AnyReader, topic: str, msgtype: str, what: str) -> list[Connection]:
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        topics = sorted({c.topic for c in reader.connections})
        raise InvalidRequest(f"{what} has no topic {topic!r}; it has {', '.join(topics)}")
    if any(c.msgtype != msgtype for c in found):
        raise InvalidRequest(f"{what}: {topic} carries {found[0].msgtype}, not {msgtype}")
    return found


def _field(info: RosMessage, name: str) -> object:
    """A CameraInfo field by its ROS 2 name, or by its ROS 1 one (`K`, `D`)."""
    return getattr(info, name) if hasattr(info, name) else getattr(info, name.upper())


def _intrinsics(
    info: RosMessage, image: RosMessage, what: str
) -> tuple[CameraIntrinsics, list[str]]:
    if (info.width, info.height) != (image.width, image.height):
        raise InvalidRequest(
            f"{what}: the camera info is for {info.width}×{info.height} pixels, the depth "
            f"image is {image.width}×{image.height}"
        )
    k = np.asarray(_field(info, "k"), dtype=float).reshape(3, 3)
    warnings = []
    if np.any(np.abs(np.asarray(_field(info, "d"), dtype=float)) > 1e-9):
        warnings.append(
            f"the camera's {info.distortion_model} distortion is ignored: give a rectified "
            "depth image for exact free space"
        )
    try:
        intrinsics = CameraIntrinsics(
            width=image.width, height=image.height, fx=k[0, 0], fy=k[1, 1], cx=k[0, 2], cy=k[1, 2]
        )
    except ValueError as error:
        raise InvalidRequest(f"{what}: the camera info's K is not a camera: {error}") from None
    return intrinsics, warnings


def _pose_in(world: str, frame: str, transforms: list[RosMessage]) -> Pose | None:
    """`frame` in `world` through the latest of `transforms` on each link (by header stamp),
    or None if unlinked. A single link is returned as recorded, not rounded through a matrix."""
    parents: dict[str, tuple[str, Pose]] = {}
    for stamped in sorted(transforms, key=lambda t: _stamp_ns(t.header)):
        t, q = stamped.transform.translation, stamped.transform.rotation
        pose = Pose(position=(t.x, t.y, t.z), orientation=(q.x, q.y, q.z, q.w))
        parents[stamped.child_frame_id.strip("/")] = (stamped.header.frame_id.strip("/"), pose)
    links: list[Pose] = []
    current = frame.strip("/")
    while current != world.strip("/"):
        if current not in parents or len(links) > len(parents):
            return None
        current, link = parents[current]
        links.append(link)
    if len(links) == 1:
        return links[0]
    chain = np.eye(4)
    for link in links:
        chain = link.matrix() @ chain
    return Pose.from_matrix(chain)
