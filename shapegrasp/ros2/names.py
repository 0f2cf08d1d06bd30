"""ROS 2 names on Zenoh, laid out as rmw_zenoh lays them (ros2/rmw_zenoh, `docs/design.md`).

A topic's samples go on `<domain_id>/<fully qualified name>/<DDS type name>/<RIHS01 hash>`;
each node and each publisher declares a liveliness token under `@ros2_lv/<domain_id>/...`
(what `ros2 topic list` and RViz discover), and every sample carries the rmw attachment
(sequence number, source time, the publisher's GID)::

    topic = SHAPE
    topic.key(0)  # 0/shapegrasp/shape/visualization_msgs::msg::dds_::Marker_/RIHS01_45b1...

`ROS_TOPICS` is the table of what a run publishes; `parse_token` reads any rmw_zenoh token.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cache

import xxhash
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

ADMIN_SPACE = "@ros2_lv"
"""the hermetic prefix of rmw_zenoh's liveliness tokens"""
DEFAULT_QOS = "::,10:,:,:,,"
"""rmw_zenoh's compact form of the default QoS (reliable, volatile, keep last 10)"""
GID_BYTES = 16
ENTITY_KINDS = {
    "NN": "node",
    "MP": "publisher",
    "MS": "subscription",
    "SS": "service",
    "SC": "client",
}
WORLD = "world"
"""the fixed frame every run's messages are in (the table's frame, z up)"""
OBJECT_FRAME = "shapegrasp_object"
"""the object's canonical frame (the world at its first view), on /tf"""


@cache
def typestore() -> Typestore:
    """The ROS 2 Jazzy message definitions, with their CDR codecs and type hashes."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class RosTopic:
    """One ROS 2 topic a run publishes: its name, message type and what it holds."""

    name: str
    msgtype: str
    """`package/msg/Name`"""
    summary: str

    @property
    def dds_type(self) -> str:
        """The type name as DDS declares it: `std_msgs::msg::dds_::String_`."""
        package, kind, name = self.msgtype.split("/")
        return f"{package}::{kind}::dds_::{name}_"

    @property
    def type_hash(self) -> str:
        """REP-2016's RIHS01 hash of the message definition."""
        return typestore().hash_rihs01(self.msgtype)

    def key(self, domain_id: int | str) -> str:
        """The key expression its samples are put on (`*` for the domain: in any domain)."""
        return f"{domain_id}/{self.name.strip('/')}/{self.dds_type}/{self.type_hash}"


SHAPE = RosTopic(
    "/shapegrasp/shape",
    "visualization_msgs/msg/Marker",
    "the completed shape O_r, a TRIANGLE_LIST placed by the object's pose",
)
CLOUD = RosTopic(
    "/shapegrasp/cloud",
    "sensor_msgs/msg/PointCloud2",
    "the object's cloud as the camera saw it (x, y, z float32)",
)
GRASPS = RosTopic(
    "/shapegrasp/grasps",
    "geometry_msgs/msg/PoseArray",
    "the planned palm poses, best first",
)
EVENTS = RosTopic(
    "/shapegrasp/events",
    "std_msgs/msg/String",
    "every run event, as the JSON of `RunEvent`",
)
TF = RosTopic("/tf", "tf2_msgs/msg/TFMessage", f"`{WORLD}` → `{OBJECT_FRAME}`, the object's pose")
ROS_TOPICS: tuple[RosTopic, ...] = (SHAPE, CLOUD, GRASPS, EVENTS, TF)


def ros_topic_table() -> str:
    """The ROS 2 topics table of README.md and docs/design.md, in Markdown (`app.contract`)."""
    lines = ["| topic | message type | holds | key expression (domain 0) |", "|---|---|---|---|"]
    for topic in ROS_TOPICS:
        key = topic.key(0).replace(topic.type_hash, "RIHS01_…")
        lines.append(f"| `{topic.name}` | `{topic.msgtype}` | {topic.summary} | `{key}` |")
    return "\n".join(lines) + "\n"


def mangle(name: str) -> str:
    """A name as a single key chunk: every `/` becomes `%` (an empty name is `%`)."""
    return name.replace("/", "%") or "%"


def node_token(domain_id: int, zid: str, node_id: int, name: str, namespace: str = "/") -> str:
    """The liveliness token of a node."""
    return f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{node_id}/NN/%/{mangle(namespace)}/{name}"


def publisher_token(
    domain_id: int,
    zid: str,
    node_id: int,
    entity_id: int,
    node_name: str,
    topic: RosTopic,
    namespace: str = "/",
    qos: str = DEFAULT_QOS,
) -> str:
    """The liveliness token of a publisher of `topic` in the node `node_id`."""
    return (
        f"{ADMIN_SPACE}/{domain_id}/{zid}/{node_id}/{entity_id}/MP/%/{mangle(namespace)}/"
        f"{node_name}/{mangle(topic.name)}/{topic.dds_type}/{topic.type_hash}/{qos}"
    )


def gid(token: str) -> bytes:
    """The entity's GID as rmw_zenoh derives it: XXH3-128 of its liveliness token, the low
    64 bits then the high 64, each little-endian."""
    digest = xxhash.xxh3_128_intdigest(token.encode())
    return struct.pack("<QQ", digest & (2**64 - 1), digest >> 64)


def attachment(sequence: int, stamp_ns: int, publisher_gid: bytes) -> bytes:
    """The rmw attachment of a sample: sequence number, source time (ns since the epoch),
    the GID's length and the GID."""
    return struct.pack("<qqB", sequence, stamp_ns, len(publisher_gid)) + publisher_gid


@dataclass(frozen=True)
class Attachment:
    sequence: int
    stamp_ns: int
    gid: bytes


def parse_attachment(data: bytes) -> Attachment:
    sequence, stamp_ns, length = struct.unpack_from("<qqB", data)
    if length != GID_BYTES or len(data) != 17 + length:
        raise ValueError(f"not an rmw_zenoh attachment: {len(data)} bytes, GID length {length}")
    return Attachment(sequence, stamp_ns, bytes(data[17:]))


@dataclass(frozen=True)
class Token:
    """The parts of an rmw_zenoh liveliness token (names unmangled)."""

    domain_id: int
    zid: str
    node_id: int
    entity_id: int
    kind: str
    """NN, MP, MS, SS or SC"""
    enclave: str
    namespace: str
    node_name: str
    topic: str | None = None
    dds_type: str | None = None
    type_hash: str | None = None
    qos: str | None = None


def parse_token(key: str) -> Token:
    """The token's parts; ValueError naming what does not fit rmw_zenoh's format."""
    parts = key.split("/")
    if parts[0] != ADMIN_SPACE or len(parts) not in (9, 13):
        raise ValueError(f"{key!r} is not an rmw_zenoh liveliness token (9 or 13 chunks)")
    kind = parts[5]
    if kind not in ENTITY_KINDS:
        raise ValueError(f"{key!r}: unknown entity kind {kind!r}")
    if (kind == "NN") != (len(parts) == 9):
        raise ValueError(f"{key!r}: a {ENTITY_KINDS[kind]} token has the wrong number of chunks")
    topic = None if kind == "NN" else parts[9:13]
    return Token(
        domain_id=int(parts[1]),
        zid=parts[2],
        node_id=int(parts[3]),
        entity_id=int(parts[4]),
        kind=kind,
        enclave=_unmangle(parts[6]),
        namespace=_unmangle(parts[7]),
        node_name=parts[8],
        topic=_unmangle(topic[0]) if topic else None,
        dds_type=topic[1] if topic else None,
        type_hash=topic[2] if topic else None,
        qos=topic[3] if topic else None,
    )


def _unmangle(chunk: str) -> str:
    return chunk.replace("%", "/")
