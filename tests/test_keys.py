"""The operations table is the one place that names keys, messages and roles."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from shapegrasp.cluster.security import access_control
from shapegrasp.platform import keys
from shapegrasp.platform.keys import Operation, Topic
from shapegrasp.platform.transport import Node
from shapegrasp.schemas import Empty, SegmentRequest, SegmentResult, ServiceInfo

ROOT = Path(__file__).parents[1]
KEY_LEVEL = {
    "serve_key",
    "request_key",
    "request_all_key",
    "publish_key",
    "subscribe_key",
    "wait_for_key",
}


def source_files() -> list[Path]:
    return [
        p for d in ("shapegrasp", "services", "schemas", "bench") for p in (ROOT / d).rglob("*.py")
    ]


def test_an_operation_not_in_the_table_is_neither_served_nor_called():
    segment = keys.PERCEPTION_SEGMENT
    lookalike = Operation(
        segment.key, "a copy", SegmentRequest, SegmentResult, "perception", segment.callers, 1.0
    )
    refused = r"not an operation or topic of shapegrasp\.platform\.keys"
    with Node() as node:
        with pytest.raises(ValueError, match=refused):
            node.serve(lookalike, lambda request: SegmentResult)
        with pytest.raises(ValueError, match=refused):
            node.call(lookalike, SegmentRequest.model_construct())
        node.serve(keys.INFO, lambda _: ServiceInfo.model_construct(), service="t", instance_id="1")


def test_no_code_outside_the_transport_names_keys_or_defines_operations():
    offenders = []
    for path in source_files():
        if path.name in ("transport.py", "keys.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                called = (
                    node.func.attr
                    if isinstance(node.func, ast.Attribute)
                    else getattr(node.func, "id", "")
                )
                if called in KEY_LEVEL | {"Operation", "Topic"}:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} {called}")
            literal = isinstance(node, ast.Constant) and isinstance(node.value, str)
            if literal and node.value.startswith(f"{keys.PREFIX}/"):
                offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.value!r}")
    assert not offenders, offenders


def test_keys_fill_their_fields_and_put_a_wildcard_where_none_is_given():
    assert keys.ROBOT_CAPTURE.at(robot_id="ur5") == "shapegrasp/robot/ur5/capture"
    assert keys.ROBOT_CAPTURE.pattern == "shapegrasp/robot/*/capture"
    assert keys.INFO.at(service="planner") == "shapegrasp/info/planner/*"
    with pytest.raises(ValueError, match="no field"):
        keys.PLANNER_PREPARE.at(job_id="x")


def test_every_role_may_do_exactly_what_the_table_gives_it():
    acl = access_control()
    rules = {rule["id"]: rule for rule in acl["rules"]}

    def allowed(role: str, flow: str, message: str) -> set[str]:
        policy = next(p for p in acl["policies"] if p["subjects"] == [role])
        return {
            key
            for rule_id in policy["rules"]
            for key in rules[rule_id]["key_exprs"]
            if rules[rule_id]["flows"] == [flow] and message in rules[rule_id]["messages"]
        }

    for op in keys.OPERATIONS:
        if op is keys.INFO:
            continue
        for role in keys.ROLES:
            assert (op.pattern in allowed(role, "ingress", "query")) == (role in op.callers)
            assert (op.pattern in allowed(role, "ingress", "reply")) == (role in op.servers)
    for topic in keys.TOPICS:
        for role in keys.ROLES:
            assert (topic.pattern in allowed(role, "ingress", "put")) == (role == topic.publisher)
            subscribed = allowed(role, "ingress", "declare_subscriber")
            assert (topic.pattern in subscribed) == (role in topic.subscribers)
    for role in keys.ROLES:
        assert allowed(role, "ingress", "query") >= {keys.INFO.pattern}


def test_every_topic_and_operation_names_real_messages_and_roles():
    roles = {*keys.ROLES, "*"}
    for op in keys.OPERATIONS:
        assert set(op.servers) <= roles and set(op.callers) <= roles, op.key
        assert op.request is Empty or op.request.model_fields, op.key
    for topic in keys.TOPICS:
        assert isinstance(topic, Topic)
        assert topic.publisher in roles and set(topic.subscribers) <= roles, topic.key
