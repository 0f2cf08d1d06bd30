"""Hostile payloads at every queryable and REST endpoint of a running cluster (hypothesis).

Every answer must be a typed error (or a valid reply to what happened to be a valid request),
no service may die of it, and a normal run right after must succeed.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from urllib.parse import quote

import httpx
import pytest
import zenoh
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from shapegrasp import schemas
from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services
from shapegrasp.platform import keys
from shapegrasp.platform.transport import Node
from shapegrasp.schemas import Empty, ErrorCode, ErrorReply, Message

from .conftest import SMALL, answers, finished, start_run, wait_until

pytestmark = pytest.mark.slow(seconds=21)  # every test here runs real service processes


FIELD_NAMES = sorted(
    {
        name
        for model in vars(schemas).values()
        if isinstance(model, type) and issubclass(model, Message)
        for name in model.model_fields
    }
)
"""every field name of every message: hostile objects look almost like real requests"""

scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats()
    | st.text(max_size=40)
    | st.sampled_from(["", "/", "..", "/etc/passwd", "robotiq_2f85"])
)
json_values = st.recursive(
    scalars,
    lambda inner: (
        st.lists(inner, max_size=5)
        | st.dictionaries(st.sampled_from(FIELD_NAMES) | st.text(max_size=8), inner, max_size=5)
    ),
    max_leaves=16,
)
payloads = (
    st.binary(max_size=300)
    | json_values.map(lambda v: json.dumps(v).encode())
    | st.dictionaries(st.sampled_from(FIELD_NAMES), json_values, max_size=8).map(
        lambda v: json.dumps(v).encode()
    )
)

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Cluster, Node]]:
    folder = tmp_path_factory.mktemp("fuzzed")
    cluster = Cluster.on_free_ports(folder / "runs", log_dir=folder / "logs")
    with running(cluster) as (node, _):
        wait_for_services(node, cluster.announced(), 120)
        yield cluster, node


@pytest.fixture(scope="module")
def operations(cluster: tuple[Cluster, Node]) -> list[str]:
    """Every queryable the services announce, their `info` keys included."""
    infos = cluster[1].call_all(keys.INFO, Empty(), timeout=2.0)
    served = {op for info in infos for op in info.operations}
    served |= {keys.INFO.at(service=i.service, instance_id=i.instance_id) for i in infos}
    assert {info.service for info in infos} == cluster[0].announced()
    return sorted(served)


@pytest.fixture(scope="module")
def api(cluster: tuple[Cluster, Node]) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=f"http://127.0.0.1:{cluster[0].api_port}", timeout=30) as client:
        wait_until(lambda: answers(client), 30, "API")
        yield client


def test_every_key_a_live_service_serves_is_an_operation_of_the_table(operations) -> None:
    patterns = [zenoh.KeyExpr(op.pattern) for op in keys.OPERATIONS]
    unlisted = [k for k in operations if not any(p.includes(zenoh.KeyExpr(k)) for p in patterns)]
    assert not unlisted, unlisted


def test_every_queryable_answers_hostile_payloads_with_typed_errors(cluster, operations) -> None:
    node = cluster[1]
    before = node.members()

    @FUZZ
    @given(key=st.sampled_from(operations), payload=payloads)
    def answers_typed(key: str, payload: bytes) -> None:
        replies = list(node.session.get(key, payload=payload, timeout=30.0))
        assert replies, f"{key} did not answer {payload[:80]!r}"
        for reply in replies:
            if reply.err is not None:
                error = ErrorReply.model_validate_json(reply.err.payload.to_bytes())
                assert error.code in set(ErrorCode) and error.message

    answers_typed()
    assert node.members() == before, "a service died or restarted"


run_ids = st.text(min_size=1, max_size=30).map(lambda t: quote(t, safe="").replace(".", "%2E"))
"""an id as one path segment: its dots encoded too, since a URL client resolves a literal
`.` or `..` segment before it sends (httpx turns `/runs/.` into `/runs`, the list)"""
rest_calls = st.one_of(
    st.tuples(st.just("POST"), st.just("/runs"), payloads),
    st.tuples(st.just("GET"), run_ids.map(lambda t: f"/runs/{t}"), st.just(b"")),
    st.tuples(st.just("POST"), run_ids.map(lambda t: f"/runs/{t}/cancel"), payloads),
    st.tuples(
        st.just("GET"),
        st.integers(-3, 10**12).map(lambda i: f"/runs/nope/iterations/{i}/mesh?format=stl"),
        st.just(b""),
    ),
)


def test_every_rest_endpoint_answers_hostile_requests_with_typed_errors(cluster, api, box) -> None:
    @FUZZ
    @given(call=rest_calls)
    @example(call=("GET", "/runs/%2F", b""))  # once answered 307, a redirect to /runs/
    @example(call=("GET", "/runs/%2E", b""))  # the id ".", not the list
    def answers_typed(call: tuple[str, str, bytes]) -> None:
        method, path, body = call
        response = api.request(
            method, path, content=body, headers={"content-type": "application/json"}
        )
        assert 400 <= response.status_code < 500, (path, response.status_code, response.text)
        reply = response.json()
        assert "detail" in reply or ErrorReply.model_validate(reply).code in set(ErrorCode)

    answers_typed()
    status = finished(api, start_run(api, {"object": str(box), **SMALL}), 180)
    assert status.state.value == "succeeded", status.error
