"""rmw_zenoh's names as its design document gives them, and the orchestrator's ROS 2 domain."""

from __future__ import annotations

import pytest

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.ros2.names import (
    EVENTS,
    SHAPE,
    attachment,
    gid,
    node_token,
    parse_attachment,
    parse_token,
    publisher_token,
)
from shapegrasp.services.orchestrator.service import RosSettings

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
"""std_msgs/msg/String's type hash, as rmw_zenoh's design document quotes it"""


def test_a_topics_key_expression_is_domain_name_dds_type_and_type_hash():
    assert EVENTS.key(0) == f"0/shapegrasp/events/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert SHAPE.key(7).startswith("7/shapegrasp/shape/visualization_msgs::msg::dds_::Marker_/")
    assert EVENTS.key("*").startswith("*/shapegrasp/events/")


def test_node_and_publisher_tokens_read_back_in_rmw_zenohs_format():
    zid = "8b20917502ee955ac4476e0266340d5c"
    node = node_token(2, zid, 0, "talker")
    assert node == f"@ros2_lv/2/{zid}/0/0/NN/%/%/talker"
    publisher = publisher_token(2, zid, 0, 10, "talker", EVENTS)
    assert publisher == (
        f"@ros2_lv/2/{zid}/0/10/MP/%/%/talker/%shapegrasp%events/std_msgs::msg::dds_::String_/"
        f"{STRING_HASH}/::,10:,:,:,,"
    )
    parsed = parse_token(publisher)
    assert (parsed.domain_id, parsed.kind, parsed.node_name) == (2, "MP", "talker")
    assert (parsed.topic, parsed.namespace, parsed.qos) == (
        "/shapegrasp/events",
        "/",
        "::,10:,:,:,,",
    )
    assert parse_token(node).topic is None
    with pytest.raises(ValueError, match="not an rmw_zenoh liveliness token"):
        parse_token("shapegrasp/alive/planner/x")


def test_an_attachment_holds_sequence_stamp_and_the_16_byte_gid_of_the_token():
    token = publisher_token(0, "ab" * 16, 0, 1, "shapegrasp", SHAPE)
    publisher_gid = gid(token)
    assert len(publisher_gid) == 16 and publisher_gid != gid(token + "x")
    data = attachment(7, 1_700_000_000_123_456_789, publisher_gid)
    assert len(data) == 8 + 8 + 1 + 16
    read = parse_attachment(data)
    assert (read.sequence, read.stamp_ns, read.gid) == (7, 1_700_000_000_123_456_789, publisher_gid)


def test_the_ros_domain_is_the_setting_else_ros_domain_id_else_0(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert RosSettings().domain() == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    assert RosSettings().domain() == 12
    assert RosSettings(domain_id=3).domain() == 3
    monkeypatch.setenv("ROS_DOMAIN_ID", "lab")
    with pytest.raises(InvalidRequest, match="ROS_DOMAIN_ID='lab'"):
        RosSettings().domain()
