"""Algorithm 2 end to end: every service a real process on one Zenoh network, runs via REST."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest
import trimesh
from PIL import Image

from shapegrasp import keys
from shapegrasp.bench import BenchConfig, run_bench
from shapegrasp.camera_file import read_camera
from shapegrasp.metrics import chamfer, surface_points
from shapegrasp.runtime import SERVICES
from shapegrasp.schemas import Empty, RunCheckpoint, RunStatus
from shapegrasp.services.orchestrator.store import RunStore
from shapegrasp.supervisor import Cluster, running, wait_for_services
from shapegrasp.tables import Result, write_summary
from shapegrasp.transport import NetworkConfig, Node

from .conftest import wait_until

pytestmark = pytest.mark.slow  # every test here runs real service processes


SMALL = {"max_iters": 3, "planner_samples": 30, "planner_first_k": 4}
"""small settings: a box is held within a few seconds of planning"""


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    folder = tmp_path_factory.mktemp("cluster")
    cluster = Cluster.on_free_ports(folder / "runs", log_dir=folder / "logs")
    with running(cluster) as (node, _):
        wait_for_services(node, set(SERVICES), 120)
        yield cluster


@pytest.fixture(scope="module")
def api(cluster: Cluster) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=f"http://127.0.0.1:{cluster.api_port}", timeout=30) as client:
        wait_until(lambda: client.get("/health").status_code == 200, 30, "API")
        yield client


def start_run(api: httpx.Client, body: dict) -> str:
    response = api.post("/runs", json=body)
    assert response.status_code == 202, response.text
    return response.json()["run_id"]


def finished(api: httpx.Client, run_id: str, timeout: float = 300) -> RunStatus:
    def terminal() -> RunStatus | None:
        status = RunStatus.model_validate(api.get(f"/runs/{run_id}").json())
        return status if status.state.terminal else None

    return wait_until(terminal, timeout, f"run {run_id} to end")


def event_messages(api: httpx.Client, run_id: str) -> list[dict]:
    """The events of a finished run, as the API streams them."""
    with api.stream("GET", f"/runs/{run_id}/events") as stream:
        return [json.loads(line[6:]) for line in stream.iter_lines() if line.startswith("data: ")]


def test_run_on_a_box_holds_it_and_records_every_stage_file_and_metric(api, box):
    run_id = start_run(api, {"object": str(box), "object_yaw": 0.3, **SMALL})
    status = finished(api, run_id)
    assert status.state == "succeeded", status.error
    assert status.success
    [attempt] = status.iterations
    assert attempt.grasp_success and attempt.contact
    assert attempt.grasp.quality > 0 and attempt.planned[0].quality >= attempt.grasp.quality
    assert attempt.free_space_points > 0 and attempt.tactile_points > 0
    placed = attempt.grasp_shift_m is not None  # by the pose tracked with the hand closed
    assert placed != (attempt.left_out is not None), (attempt.grasp_shift_m, attempt.left_out)
    assert attempt.metrics.chamfer_mm < 30 and status.initial.metrics.jaccard > 0.3
    folder = Path(attempt.mesh).parent
    checkpoint = RunCheckpoint.model_validate_json((folder / "checkpoint.json").read_text())
    assert checkpoint.camera is not None
    saved = read_camera(folder / "camera_00.json")  # beside camera_cloud_00.ply
    assert saved.intrinsics == checkpoint.camera.intrinsics
    assert np.allclose(saved.pose.matrix(), checkpoint.camera.pose.matrix(), atol=1e-9)
    assert {"plan_s", "grasp_s", "lift_s", "complete_s"} <= set(attempt.timing.model_dump())
    for path in (status.initial.mesh, attempt.mesh):
        assert trimesh.load(path).is_watertight
    obj = api.get(f"/runs/{run_id}/iterations/1/mesh")
    assert obj.status_code == 200 and "\nf " in obj.text
    stages = [e["stage"] for e in event_messages(api, run_id) if e["kind"] == "stage_started"]
    assert stages[:4] == ["scene", "capture", "segment", "complete"]
    assert [s for s in stages[stages.index("plan") :] if s != "metrics"] == [
        "plan",
        "check",
        "grasp",
        "sense",
        "retrack",
        "lift",
        "complete",
    ]


KEEP_EVIDENCE = {
    "min_fitness": 0.0,
    "min_fitness_closed": 0.0,
    "max_rmse_m": 0.1,
    "max_seen_through": 1.0,
}
"""evidence limits that trust every pose: a grasp's evidence is always used"""


def test_a_failed_lift_is_retracked_recompleted_with_its_contacts_and_tried_again(api, box):
    # at a yaw the camera sees two sides: a box seen face-on leaves tracking nothing to pin its
    # slide along the front edge by, and a run rightly sees it anew
    body = {
        "object": str(box),
        "object_yaw": 0.9,
        "failing_lifts": 1,
        "seed": 1,
        "evidence": KEEP_EVIDENCE,
        **SMALL,
    }
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded", status.error
    first, second = status.iterations[:2]
    assert first.grasp_success is False and first.contact and first.tactile_points > 0
    assert first.left_out is None and second.left_out is None, (first.left_out, second.left_out)
    assert second.track_fitness is not None and second.track_fitness > 0.6
    assert second.grasp is not None and second.contact is not None
    assert not second.resegmented
    assert second.input_points == first.input_points + second.tactile_points
    checkpoint = RunCheckpoint.model_validate_json(
        (Path(first.mesh).parent / "checkpoint.json").read_text()
    )
    assert len(checkpoint.gripper_free_space) >= 2  # one per attempt, both in the last O_r
    assert Path(first.mesh).read_bytes() != Path(second.mesh).read_bytes()


def test_an_attempt_after_one_with_no_feasible_grasp_plans_differently_and_says_why(api, tmp_path):
    can = tmp_path / "wide_can.obj"  # 12 cm across: wider than the 2F-85 opens (85 mm)
    trimesh.creation.cylinder(radius=0.06, height=0.12, sections=48).export(can)
    body = {
        "object": str(can),
        "max_iters": 3,
        "planner_samples": 6,
        "planner_min_candidates": 0,
        "planner_first_k": 2,
    }
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded" and status.success is False, status.error
    first, second, third = status.iterations
    assert first.grasp is None and first.note.startswith("no feasible grasp")
    assert first.plan_change is None
    assert second.grasp is None
    assert second.plan_change.startswith("1 attempt(s) taught nothing (attempt 1: no feasible")
    assert "the latest completion with 18 surface samples" in second.plan_change
    assert "convex hull of the view with 18 surface samples" in third.plan_change
    messages = [e["message"] for e in event_messages(api, status.run_id)]
    assert any(m.startswith("attempt 2 plans differently: ") for m in messages)


def test_the_same_request_twice_gives_the_same_shape_and_the_same_grasps(api, box):
    body = {"object": str(box), "object_yaw": 0.7, "failing_lifts": 1, "seed": 3, **SMALL}
    first, again = (finished(api, start_run(api, body)) for _ in range(2))
    assert first.state == again.state == "succeeded", (first.error, again.error)
    o_0 = [trimesh.load(s.initial.mesh, force="mesh") for s in (first, again)]
    assert chamfer(surface_points(o_0[0]), surface_points(o_0[1])) < 1e-4  # 0.1 mm
    grasps = [[it.grasp.pose for it in s.iterations if it.grasp] for s in (first, again)]
    assert len(grasps[0]) >= 2 and len(grasps[0]) == len(grasps[1])
    for a, b in zip(*grasps, strict=True):
        assert np.allclose(a.matrix(), b.matrix(), atol=1e-9)


def test_evidence_placed_by_a_doubtful_pose_is_left_out_and_the_run_says_why(api, box):
    body = {
        **SMALL,
        "object": str(box),
        "failing_lifts": 1,
        "max_iters": 1,
        "seed": 1,
        "evidence": {"max_rmse_m": 1e-6},
    }
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded", status.error
    [attempt] = status.iterations
    assert attempt.grasp_success is False and attempt.contact
    assert attempt.left_out.sources == ["gripper_free_space", "tactile"]
    assert attempt.left_out.reasons[0].startswith("the pose with the hand closed fits poorly")
    checkpoint = RunCheckpoint.model_validate_json(
        (Path(attempt.mesh).parent / "checkpoint.json").read_text()
    )
    assert checkpoint.gripper_free_space == [] and checkpoint.tactile.patches == []
    assert attempt.input_points == len(checkpoint.visual.points), "O_1: the camera's view alone"
    [event] = [e for e in event_messages(api, status.run_id) if e["kind"] == "evidence_left_out"]
    assert event["iteration"] == 1 and "gripper_free_space, tactile left out" in event["message"]


SUBSCRIBER = """
import sys, time
from shapegrasp import keys
from shapegrasp.transport import NetworkConfig, Node
out = open(sys.argv[2], "w", buffering=1)
with Node(NetworkConfig(connect=[sys.argv[1]])) as node:
    node.subscribe(keys.RUN_SHAPE, lambda u, _key: out.write(
        f"{u.run_id} {u.iteration} {u.restart} {len(u.mesh.vertices)} {','.join(u.sources)}\\n"))
    out.write("ready\\n")
    time.sleep(600)
"""


def test_a_subscriber_in_another_process_receives_every_shape_update(cluster, api, box, tmp_path):
    received = tmp_path / "shapes.txt"
    listener = subprocess.Popen(
        [sys.executable, "-c", SUBSCRIBER, cluster.zenoh_endpoint, str(received)]
    )
    try:
        wait_until(lambda: received.is_file() and "ready" in received.read_text(), 30, "ready")
        body = {"object": str(box), "failing_lifts": 1, "seed": 2, **SMALL}
        status = finished(api, start_run(api, body))
        completed = [status.initial, *(it for it in status.iterations if it.mesh)]
        restarts = sum(it.resegmented for it in status.iterations)
        wait_until(
            lambda: len(received.read_text().splitlines()) > len(completed) + restarts, 10, "shapes"
        )
    finally:
        listener.send_signal(signal.SIGTERM)
        listener.wait(10)
    lines = [line.split() for line in received.read_text().splitlines()[1:]]
    assert {run for run, *_ in lines} == {status.run_id}
    assert sum(restart == "True" for _, _, restart, _, _ in lines) == restarts
    updates = [
        (int(r), int(n), sources) for _, r, restart, n, sources in lines if restart == "False"
    ]
    assert [r for r, _, _ in updates] == [0, *(it.iteration for it in status.iterations if it.mesh)]
    meshes = [status.initial.mesh, *(it.mesh for it in status.iterations if it.mesh)]
    assert [n for _, n, _ in updates] == [len(trimesh.load(m).vertices) for m in meshes]
    assert updates[0][2] == "visual,camera_free_space" and "tactile" in updates[1][2]


def test_a_killed_orchestrator_is_replaced_and_the_run_resumes_after_its_last_iteration(
    cluster, api, box
):
    body = {"object": str(box), "failing_lifts": 2, "seed": 3, **SMALL}
    run_id = start_run(api, body)
    wait_until(lambda: len(api.get(f"/runs/{run_id}").json()["iterations"]) >= 1, 180, "iter 1")
    kill(cluster, api, "orchestrator")
    cluster.restart("orchestrator")
    status = finished(api, run_id)
    assert status.state == "succeeded", status.error
    assert [it.iteration for it in status.iterations] == list(range(1, len(status.iterations) + 1))
    assert len(status.iterations) >= 2
    messages = [e["message"] for e in event_messages(api, run_id)]
    assert any("which is gone" in m for m in messages)
    assert any(m.startswith("resuming after iteration") for m in messages)


def test_cancel_stops_a_running_run_at_the_next_stage_and_the_next_run_works(cluster, api, box):
    run_id = start_run(api, {"object": str(box), **SMALL})
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    assert api.post(f"/runs/{run_id}/cancel").status_code == 200
    status = finished(api, run_id, timeout=60)
    assert status.state == "cancelled"
    assert len(status.iterations) <= 1
    following = finished(api, start_run(api, {"object": str(box), "seed": 4, **SMALL}))
    assert following.state == "succeeded", following.error


def alive(api: httpx.Client, service: str) -> bool:
    return any(w["service"] == service for w in api.get("/workers").json()["workers"])


def kill(cluster: Cluster, api: httpx.Client, service: str) -> None:
    """SIGKILL the service's process and wait until the network no longer lists it."""
    cluster.children[service].kill()
    cluster.children[service].wait(10)
    wait_until(lambda: not alive(api, service), 30, f"{service} to leave the network")


def test_with_the_completion_service_stopped_a_run_waits_its_bound_then_fails_naming_it(
    cluster, api, box
):
    kill(cluster, api, "completion")
    try:
        health = api.get("/health").json()
        assert not health["ready"] and health["missing"] == ["completion"]
        started = time.monotonic()
        run_id = start_run(api, {"object": str(box), "ready_wait_s": 3, **SMALL})
        status = finished(api, run_id, 60)
        assert time.monotonic() - started >= 3
        assert status.state == "failed"
        assert "completion not ready" in status.error, status.error
        messages = [e["message"] for e in event_messages(api, run_id)]
        assert any("completion not ready yet: waiting up to 3 s" in m for m in messages)
    finally:
        cluster.restart("completion")


def test_a_run_waits_for_a_completion_service_killed_mid_run_and_continues_when_it_is_back(
    cluster, api, box
):
    wait_until(lambda: alive(api, "completion"), 120, "completion up")
    body = {"object": str(box), "service_wait_s": 240, "failing_lifts": 1, **SMALL}
    run_id = start_run(api, body)
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    kill(cluster, api, "completion")
    waiting = wait_until(
        lambda: [e for e in store.events(run_id) if "waiting up to 240 s" in e.message],
        120,
        "the run to wait for completion",
    )
    assert "completion" in waiting[0].message
    cluster.restart("completion")
    status = finished(api, run_id, 300)
    assert status.state == "succeeded", status.error
    assert len(status.iterations) >= 2, "the failed lift's iteration was completed after all"
    assert status.iterations[0].mesh is not None


def test_restarting_the_api_during_a_run_loses_nothing(cluster, api, box):
    run_id = start_run(api, {"object": str(box), "seed": 5, **SMALL})
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    cluster.children["api"].kill()
    cluster.children["api"].wait(10)
    cluster.restart("api")
    wait_until(lambda: _answers(api), 30, "the restarted API")
    status = finished(api, run_id, 300)
    assert status.state == "succeeded", status.error
    assert run_id in [r["run_id"] for r in api.get("/runs").json()]


def _answers(api: httpx.Client) -> bool:
    try:
        return api.get("/health").status_code == 200
    except httpx.TransportError:
        return False


def test_cli_run_with_a_missing_object_says_so_without_a_traceback(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "run",
            "--object",
            str(tmp_path / "nope.obj"),
            "--data-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "does not exist" in result.stderr
    assert "Traceback" not in result.stderr


def test_bench_writes_its_tables_and_plots_and_resumes_without_rerunning(
    cluster, api, box, tmp_path
):
    config = BenchConfig(
        [box], "robotiq_2f85", runs=1, max_iters=1, out=tmp_path / "bench", planner_samples=30
    )
    base = f"http://127.0.0.1:{cluster.api_port}"
    done = run_bench(config, base)
    [(_, run), (_, bound)] = done
    assert run.state == "succeeded" and bound.state == "succeeded", (run.error, bound.error)
    variants = run.iterations[0].variants if run.iterations[0].mesh else run.initial.variants
    assert {"visual_only", "tactile", "visuo_haptic", "convex_hull", "mirror"} <= set(variants)
    assert bound.request.plan_on_ground_truth and len(bound.iterations) == 1
    results = [Result("box", 0, False, run), Result("box", 0, True, bound)]
    written = write_summary(results, config.out, "shapegrasp bench --objects box.obj")
    summary = (config.out / "summary.md").read_text()
    assert "| visuo_haptic |" in summary and "| box | 1 |" in summary
    o_0 = run.initial.metrics.chamfer_mm
    assert f"| box | 0 | {o_0:.2f} |" in summary  # O_0 to the final shape, per run
    for png in written[1:]:
        assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 10_000
    runs_before = len(api.get("/runs").json())
    again = run_bench(config, base)
    assert [s.run_id for _, s in again] == [s.run_id for _, s in done]
    assert len(api.get("/runs").json()) == runs_before


def test_the_viewer_page_draws_the_last_run_and_its_snapshot_and_recording_are_kept(
    cluster, api, box, tmp_path
):
    assert shutil.which("chromium") and shutil.which("chromedriver"), "`make browser` first"
    from selenium import webdriver
    from selenium.webdriver.common.by import By

    status = finished(api, start_run(api, {"object": str(box), **SMALL}))
    url = api.get(f"/runs/{status.run_id}").json()["viewer"]
    assert url == f"http://127.0.0.1:{cluster.viewer_port}"
    with Node(NetworkConfig(connect=[cluster.zenoh_endpoint])) as node:
        assert node.reachable(keys.VIEWER_STATE, 10.0)  # a new session learns the routes first
        state = node.call(keys.VIEWER_STATE, Empty(), 10.0)
    last = status.iterations[-1].iteration
    assert f"/runs/{status.run_id}/iteration_{last}/mesh" in state.nodes
    assert f"/runs/{status.run_id}/iteration_{last}/executed" in state.nodes

    options = webdriver.ChromeOptions()
    for argument in (
        "--headless=new",
        "--no-sandbox",
        "--window-size=1200,800",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
    ):
        options.add_argument(argument)
    service = webdriver.ChromeService(executable_path=shutil.which("chromedriver"))
    driver = webdriver.Chrome(options=options, service=service)
    try:
        driver.get(url)
        wait_until(lambda: driver.find_elements(By.TAG_NAME, "canvas"), 60, "the 3D canvas")
        time.sleep(5)  # the scene arrives over the viewer's websocket, then renders
        screenshot = tmp_path / "viewer.png"
        driver.save_screenshot(str(screenshot))
    finally:
        driver.quit()
    pixels = np.asarray(Image.open(screenshot).convert("RGB"), dtype=float)
    height, width, _ = pixels.shape
    centre = pixels[height // 4 : 3 * height // 4, width // 4 : 3 * width // 4]  # the 3D view
    assert centre.std() > 10 and len(np.unique(centre.reshape(-1, 3), axis=0)) > 100
    folder = cluster.data_dir / status.run_id
    wait_until(lambda: (folder / "recording.viser").is_file(), 20, "the recording")
    assert (folder / "snapshot.png").read_bytes().startswith(b"\x89PNG")
