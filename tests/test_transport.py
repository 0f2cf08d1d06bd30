"""Typed messaging over real Zenoh sessions, in one process and across processes."""

import json
import signal
import time

import numpy as np
import pytest

from shapegrasp.platform import keys
from shapegrasp.platform.errors import Infeasible, InvalidRequest, ShapeGraspError, Unreachable
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import Empty, ErrorCode, ErrorReply, PointCloud
from shapegrasp.schemas.arrays import encode_array

from .conftest import wait_until

ECHO = "shapegrasp/test/double"


def double(cloud: PointCloud) -> PointCloud:
    return PointCloud(points=cloud.points * 2)


def cloud(n: int = 10) -> PointCloud:
    return PointCloud(points=np.ones((n, 3), dtype=np.float32))


def test_query_returns_the_typed_reply_of_a_queryable_on_another_node(hub, node, endpoint):
    with Node(NetworkConfig(connect=[endpoint])) as caller:
        node.serve_key(ECHO, PointCloud, double)
        assert caller.wait_for_key(ECHO, 5.0)
        reply = caller.request_key(ECHO, cloud(), PointCloud, 2.0)
    assert reply.points.dtype == np.float32
    assert float(reply.points.sum()) == 60.0


def test_a_query_is_answered_by_one_of_two_instances_serving_the_key_not_both(hub, node, endpoint):
    handled: list[tuple[str, int]] = []
    with Node(NetworkConfig(connect=[endpoint])) as twin:
        for instance, serving in (("first", node), ("second", twin)):
            serving.serve_key(
                ECHO, PointCloud, lambda c, i=instance: (handled.append((i, len(c.points))), c)[1]
            )

        def both_answer(size: int) -> bool:
            return len(hub.request_all_key(ECHO, cloud(size), PointCloud, 2.0)) == 2

        wait_until(lambda: both_answer(1), 10, "both instances to be reachable")
        for _ in range(5):
            hub.request_key(ECHO, cloud(), PointCloud, 2.0)
        assert both_answer(2)  # answered after any query sent before it, on either instance
    asked_once = [instance for instance, size in handled if size == 10]
    assert len(asked_once) == 5, f"handled by {asked_once}"


def test_malformed_payload_gets_a_typed_error_naming_the_field_and_service_goes_on(hub, node):
    node.serve_key(ECHO, PointCloud, double)
    assert hub.wait_for_key(ECHO, 5.0)
    replies = list(hub.session.get(ECHO, payload=b'{"points": {"dtype": "float32"}}', timeout=2))
    assert replies[0].err is not None
    assert b'"code":"invalid_request"' in replies[0].err.payload.to_bytes()
    with pytest.raises(InvalidRequest, match="points") as error:
        hub.request_key(ECHO, Empty(), PointCloud, 2.0)
    assert error.value.fields == ["points"]
    assert hub.request_key(ECHO, cloud(), PointCloud, 2.0).points.shape == (10, 3)


def test_nan_and_wrong_types_over_the_wire_are_typed_errors(hub, node):
    node.serve_key(ECHO, PointCloud, double)
    assert hub.wait_for_key(ECHO, 5.0)
    nan = json.dumps({"points": encode_array(np.array([[np.nan, 0.0, 0.0]]))}).encode()
    wrong_type = cloud().model_dump_json().replace('"frame":"world"', '"frame":7').encode()
    huge = json.dumps({"points": {"dtype": "float32", "shape": [10**9, 3], "data": ""}}).encode()
    cases = (
        (nan, "points", "NaN"),
        (huge, "points", "exceeds the limit"),
        (wrong_type, "frame", "string"),
        (b"{", "(body)", "JSON"),
    )
    for payload, field, words in cases:
        reply = next(iter(hub.session.get(ECHO, payload=payload, timeout=2)))
        error = ErrorReply.model_validate_json(reply.err.payload.to_bytes())
        assert error.code == ErrorCode.invalid_request
        assert error.fields == [field]
        assert words in error.message


def test_handler_errors_arrive_as_the_same_error_class(hub, node):
    def refuse(_: PointCloud) -> PointCloud:
        raise Infeasible("grasp below the table")

    def crash(_: PointCloud) -> PointCloud:
        raise ZeroDivisionError("division by zero")

    node.serve_key("shapegrasp/test/refuse", PointCloud, refuse)
    node.serve_key("shapegrasp/test/crash", PointCloud, crash)
    assert hub.wait_for_key("shapegrasp/test/crash", 5.0)
    with pytest.raises(Infeasible, match="grasp below the table"):
        hub.request_key("shapegrasp/test/refuse", cloud(), PointCloud, 2.0)
    with pytest.raises(ShapeGraspError, match="ZeroDivisionError") as error:
        hub.request_key("shapegrasp/test/crash", cloud(), PointCloud, 2.0)
    assert error.value.code == ErrorCode.internal


def test_query_with_nobody_serving_fails_fast_as_unreachable(node):
    start = time.monotonic()
    with pytest.raises(Unreachable, match="no service answers shapegrasp/test/nobody"):
        node.request_key("shapegrasp/test/nobody", cloud(), PointCloud, 5.0)
    assert time.monotonic() - start < 5.0
    assert not node.wait_for_key("shapegrasp/test/nobody", 0.2)


def test_subscriber_receives_typed_messages_and_drops_invalid_ones(hub, node):
    received: list[tuple[PointCloud, str]] = []
    node.subscribe_key("shapegrasp/test/clouds/*", PointCloud, lambda m, k: received.append((m, k)))

    def subscribed() -> bool:
        hub.publish_key("shapegrasp/test/clouds/probe", cloud(1))
        return bool(received)

    wait_until(subscribed, 10, "the subscription to reach the publisher")
    hub.session.put("shapegrasp/test/clouds/bad", b'{"points": 1}')
    hub.publish_key("shapegrasp/test/clouds/good", cloud(4))
    wait_until(lambda: received[-1][1].endswith("good"), 5, "the good sample")
    after_probes = [(m, k) for m, k in received if not k.endswith("probe")]
    assert [k for _, k in after_probes] == ["shapegrasp/test/clouds/good"]
    assert after_probes[0][0].points.shape == (4, 3)


def test_liveliness_lists_members_and_drops_them_when_their_node_closes(hub, endpoint):
    member = Node(NetworkConfig(connect=[endpoint]))
    member.declare_alive("planner", "w1")
    wait_until(lambda: ("planner", "w1") in hub.members(), 5, "member to appear")
    member.close()
    wait_until(lambda: ("planner", "w1") not in hub.members(), 5, "member to leave")


def test_worker_process_joins_answers_and_stops_cleanly_on_sigterm(hub, endpoint, spawn, tmp_path):
    child = spawn(
        "worker",
        "planner",
        "--connect",
        endpoint,
        "--instance-id",
        "p1",
        "--data-dir",
        str(tmp_path),
    )
    wait_until(lambda: ("planner", "p1") in hub.members(), 20, "worker to join")
    info = hub.call(keys.INFO, Empty(), service="planner", instance_id="p1")
    assert (info.service, info.pid) == ("planner", child.pid)
    child.send_signal(signal.SIGTERM)
    assert child.wait(10) == 0
    wait_until(lambda: ("planner", "p1") not in hub.members(), 5, "token to go")
