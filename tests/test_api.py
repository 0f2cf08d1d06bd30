"""The real FastAPI app through httpx, with a real orchestrator process and a real SQLite file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import trimesh
from fastapi.testclient import TestClient

from shapegrasp.platform.transport import NetworkConfig
from shapegrasp.schemas import CompletionRecord, EventKind, Source
from shapegrasp.services.orchestrator.api import ApiSettings, create_app
from shapegrasp.services.orchestrator.store import RunStore

from .conftest import free_port, wait_until


@pytest.fixture
def box(tmp_path: Path) -> Path:
    path = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.05, 0.1)).export(path)
    return path


@pytest.fixture
def orchestrator(hub, endpoint, spawn, tmp_path):
    spawn("worker", "orchestrator", "--connect", endpoint, "--data-dir", str(tmp_path / "runs"))
    wait_until(lambda: [m for m in hub.members() if m[0] == "orchestrator"], 20, "orchestrator")


@pytest.fixture
def client(hub, endpoint, tmp_path) -> Iterator[TestClient]:
    settings = ApiSettings(data_dir=tmp_path / "runs", network=NetworkConfig(connect=[endpoint]))
    with TestClient(create_app(settings)) as client:
        yield client


def events(client: TestClient, run_id: str) -> list[dict]:
    with client.stream("GET", f"/runs/{run_id}/events") as response:
        assert response.headers["content-type"].startswith("text/event-stream")
        lines = [line for line in response.iter_lines() if line.startswith("data: ")]
    return [json.loads(line.removeprefix("data: ")) for line in lines]


def test_post_run_stores_it_and_hands_it_to_the_orchestrator(orchestrator, client, box):
    response = client.post("/runs", json={"object": str(box), "gripper": "barrett", "seed": 3})
    assert response.status_code == 202
    run_id = response.json()["run_id"]
    status = client.get(f"/runs/{run_id}").json()
    assert status["request"]["gripper"] == "barrett"
    assert status["request"]["sources"] == [
        "visual",
        "camera_free_space",
        "gripper_free_space",
        "tactile",
        "far_side",
    ]
    store = RunStore(client.app.state.store.data_dir)
    accepted = wait_until(
        lambda: [e for e in store.events(run_id) if e.kind == EventKind.accepted], 10, "accepted"
    )
    assert accepted[0].message.startswith("accepted by orchestrator-")
    assert [r["run_id"] for r in client.get("/runs").json()] == [run_id]


def test_a_run_without_the_other_services_waits_its_bound_then_fails_naming_them(
    orchestrator, client, box
):
    health = client.get("/health").json()
    assert not health["ready"]
    assert health["missing"] == ["completion", "perception", "planner", "robot_bridge"]
    run_id = client.post("/runs", json={"object": str(box), "ready_wait_s": 1}).json()["run_id"]
    status = wait_until(
        lambda: (s := client.get(f"/runs/{run_id}").json())["state"] == "failed" and s, 20, "fail"
    )
    assert "not ready" in status["error"]
    for service in ("perception", "completion", "planner", "robot_bridge"):
        assert service in status["error"]
    assert events(client, run_id)[-1]["kind"] == "error"


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        ({"object": "/no/such/box.obj"}, "object", "does not exist"),
        ({"object": "box.obj", "gripper": "shovel"}, "gripper", "unknown gripper"),
        ({"object": "box.obj", "max_iters": "three"}, "max_iters", "valid integer"),
        ({"object": "box.obj", "max_iters": 99}, "max_iters", "less than or equal to 20"),
        ({"object": "box.obj", "sources": []}, "sources", "at least 1"),
        ({"object": "box.obj", "sources": ["smell"]}, "sources", "visual"),
        ({"object": "box.obj", "sources": ["tactile"]}, "sources", "must include 'visual'"),
        ({"object": "box.obj", "failing_lifts": 50}, "failing_lifts", "less than or equal"),
        ({"object": "x" * 5000 + ".obj"}, "object", "at most 4096"),
        ({"object": "box.obj", "colour": "red"}, "colour", "Extra inputs"),
    ],
)
def test_bad_run_requests_get_422_naming_the_field(client, body, field, words):
    response = client.post("/runs", json=body)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert any(field in d["loc"] and words in d["msg"] for d in detail), detail
    assert client.get("/runs").json() == []


LOOK_AT = {"eye": [-0.5, 0.0, 0.3], "target": [0.0, 0.0, 0.05], "fov_deg": 42}
SIZE = {"width": 640, "height": 480}


@pytest.mark.parametrize(
    ("extra", "field", "words"),
    [
        ({"camera": {**LOOK_AT, **SIZE, "target": [-0.5, 0.0, 0.3]}}, "camera", "same point"),
        ({"camera": {**LOOK_AT, **SIZE}, "camera_aim": [0.1, 0.0]}, "camera_aim", "not both"),
        ({"camera": {**LOOK_AT, "width": 640}}, "height", "required"),
        ({"depth": "lidar"}, "depth", "perfect"),
    ],
)
def test_a_run_with_a_camera_that_is_not_one_gets_422_naming_it(client, box, extra, field, words):
    response = client.post("/runs", json={"object": str(box), **extra})
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert any((field in d["loc"] or field in d["msg"]) and words in d["msg"] for d in detail), (
        detail
    )
    assert client.get("/runs").json() == []


def test_nan_in_the_body_is_a_422(client, box):
    body = f'{{"object": "{box}", "object_position": [NaN, 0.0]}}'
    response = client.post("/runs", content=body, headers={"content-type": "application/json"})
    assert response.status_code == 422
    assert "object_position" in response.json()["detail"][0]["loc"]


def test_unknown_run_is_a_typed_404(client):
    response = client.get("/runs/nope")
    assert response.status_code == 404
    assert response.json() == {"code": "not_found", "message": "no run 'nope'", "fields": []}


def test_cancel_of_a_queued_run_ends_it_and_the_event_stream_shows_why(client, box):
    run_id = client.post("/runs", json={"object": str(box)}).json()["run_id"]
    store = RunStore(client.app.state.store.data_dir)
    wait_until(lambda: len(store.events(run_id)) >= 2, 10, "failed hand-over")
    cancelled = client.post(f"/runs/{run_id}/cancel")
    assert cancelled.status_code == 200
    assert cancelled.json()["state"] == "cancelled"
    stream = events(client, run_id)
    assert [e["kind"] for e in stream] == ["created", "info", "state"]
    assert stream[-1]["state"] == "cancelled"
    assert "cancelled while queued" in stream[-1]["message"]
    assert [e["seq"] for e in stream] == [1, 2, 3]


def test_a_run_submitted_while_no_orchestrator_runs_is_taken_when_one_starts(
    client, box, hub, endpoint, spawn, tmp_path
):
    run_id = client.post("/runs", json={"object": str(box)}).json()["run_id"]
    store = RunStore(tmp_path / "runs")
    wait_until(lambda: len(store.events(run_id)) >= 2, 10, "failed hand-over")
    assert "waits in the queue" in store.events(run_id)[1].message
    spawn("worker", "orchestrator", "--connect", endpoint, "--data-dir", str(tmp_path / "runs"))
    wait_until(
        lambda: [e for e in store.events(run_id) if e.kind == EventKind.accepted], 20, "pick-up"
    )


def test_iteration_mesh_is_served_as_obj_or_ply(client, box):
    run_id = client.post("/runs", json={"object": str(box)}).json()["run_id"]
    store = client.app.state.store
    status = store.get(run_id)
    record = CompletionRecord(mesh=str(box), sources=[Source.visual])
    store.save(status.model_copy(update={"initial": record}))
    obj = client.get(f"/runs/{run_id}/iterations/0/mesh")
    assert obj.status_code == 200
    assert obj.text.startswith(("#", "v ", "o "))
    ply = client.get(f"/runs/{run_id}/iterations/0/mesh", params={"format": "ply"})
    assert ply.content.startswith(b"ply")
    assert client.get(f"/runs/{run_id}/iterations/1/mesh").status_code == 404
    assert client.get(f"/runs/{run_id}/iterations/0/mesh?format=stl").status_code == 422


def test_workers_and_health_list_live_members(orchestrator, client):
    workers = client.get("/workers").json()["workers"]
    assert [w["service"] for w in workers] == ["orchestrator"]
    assert workers[0]["info"]["operations"] == [
        "shapegrasp/orchestrator/cancel",
        "shapegrasp/orchestrator/submit",
    ]
    assert client.get("/health").json()["members"] == 1


def test_restarting_the_api_process_keeps_every_stored_run(hub, endpoint, spawn, tmp_path, box):
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    args = ("api", "--port", str(port), "--connect", endpoint, "--data-dir", str(tmp_path / "r"))

    def up() -> bool:
        try:
            return httpx.get(f"{url}/health", timeout=1).status_code == 200
        except httpx.TransportError:
            return False

    api = spawn(*args)
    wait_until(up, 30, "API")
    ids = [
        httpx.post(f"{url}/runs", json={"object": str(box), "seed": s}).json()["run_id"]
        for s in range(3)
    ]
    api.send_signal(signal.SIGTERM)
    assert api.wait(10) == 0
    spawn(*args)
    wait_until(up, 30, "API after restart")
    runs = httpx.get(f"{url}/runs").json()
    assert [r["run_id"] for r in runs] == ids
    assert [r["request"]["seed"] for r in runs] == [0, 1, 2]


STOPPED_WHILE_STARTING = """
import os, signal, sys
import uvicorn
from shapegrasp.services.orchestrator import api

real_config = uvicorn.Config

def config_after_a_stop(*args, **kwargs):
    os.kill(os.getpid(), signal.SIGTERM)  # lands before uvicorn takes over the signals
    return real_config(*args, **kwargs)

api.uvicorn.Config = config_after_a_stop
sys.exit(api.serve(api.ApiSettings(data_dir=sys.argv[1]), "127.0.0.1", int(sys.argv[2])))
"""


def test_an_api_stopped_while_it_starts_exits_0_instead_of_serving_on(tmp_path):
    """`shapegrasp up` killed outright stops its children as they start: none may swallow it."""
    stopped = subprocess.run(
        [sys.executable, "-c", STOPPED_WHILE_STARTING, str(tmp_path), str(free_port())],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert stopped.returncode == 0, stopped.stderr


@pytest.fixture
def guarded(hub, endpoint, tmp_path) -> Iterator[TestClient]:
    """An API with a token, a 2 kB body limit and room for one waiting run."""
    settings = ApiSettings(
        data_dir=tmp_path / "guarded",
        network=NetworkConfig(connect=[endpoint]),
        token="s3cret",
        max_body_bytes=2000,
        max_queued=1,
    )
    with TestClient(create_app(settings)) as client:
        yield client


def test_mutating_requests_without_the_bearer_token_get_401(guarded, box):
    body = {"object": str(box)}
    for headers in (
        {},
        {"Authorization": "Token s3cret"},
        {"X-Token": "s3cret"},
        {"Authorization": "Bearer wrong"},
    ):
        response = guarded.post("/runs", json=body, headers=headers)
        assert response.status_code == 401, headers
        assert response.json()["code"] == "unauthorized"
    assert guarded.get("/runs").json() == []  # reading needs no token; nothing was stored
    created = guarded.post("/runs", json=body, headers={"Authorization": "Bearer s3cret"})
    assert created.status_code == 202
    run_id = created.json()["run_id"]
    assert guarded.post(f"/runs/{run_id}/cancel").status_code == 401


def test_a_body_over_the_limit_gets_413_and_a_full_queue_429(guarded, box):
    auth = {"Authorization": "Bearer s3cret"}
    huge = guarded.post("/runs", json={"object": "x" * 5000}, headers=auth)
    assert huge.status_code == 413 and huge.json()["code"] == "payload_too_large"
    assert guarded.post("/runs", json={"object": str(box)}, headers=auth).status_code == 202
    full = guarded.post("/runs", json={"object": str(box)}, headers=auth)
    assert full.status_code == 429 and "1 runs are waiting" in full.json()["message"]


def test_the_api_refuses_to_listen_beyond_loopback_without_a_token(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "api",
            "--host",
            "0.0.0.0",
            "--port",
            str(free_port()),
            "--data-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=os.environ | {"SHAPEGRASP_API_TOKEN": ""},
    )
    assert result.returncode == 2
    assert "beyond loopback, without a token" in result.stderr
