"""Algorithm 2 end to end: every service a real process on one Zenoh network, runs via REST,
and what runs leave for people: the bench's tables and plots, the viewer's page and recording."""

from __future__ import annotations

import itertools
import json
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import trimesh
import zenoh
from PIL import Image
from rosbags.highlevel import AnyReader

from shapegrasp.app.bench import BenchConfig, run_bench
from shapegrasp.evaluation.metrics import chamfer, surface_points
from shapegrasp.evaluation.tables import Result, write_summary
from shapegrasp.geometry.camera_file import read_camera
from shapegrasp.platform import keys
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.ros2.messages import cloud_points, from_cdr
from shapegrasp.ros2.names import (
    ADMIN_SPACE,
    CLOUD,
    EVENTS,
    ROS_TOPICS,
    SHAPE,
    gid,
    parse_attachment,
    parse_token,
)
from shapegrasp.schemas import ArmName, Empty, Pose, RunCheckpoint, RunStatus
from shapegrasp.services.orchestrator.choice import repeats
from shapegrasp.services.planner.robustness import most_robust

from .conftest import SMALL, event_messages, finished, start_run, wait_until

pytestmark = pytest.mark.slow(seconds=185)  # every test here runs real service processes


def test_run_on_a_box_holds_it_and_records_every_stage_file_and_metric(api, box):
    body = {"object": str(box), "object_yaw": 0.3, **SMALL, "planner_robust_trials": 2}
    run_id = start_run(api, body)
    status = finished(api, run_id)
    assert status.state == "succeeded", status.error
    assert status.success
    [attempt] = status.iterations
    assert attempt.grasp_success and attempt.contact
    assert attempt.grasp.quality > 0 and attempt.planned[0].quality >= attempt.grasp.quality
    # of the best feasible grasps (the arm-less robot refuses none of a box's best), the one
    # that held in the most trials from perturbed palm poses is executed
    shares = attempt.robustness
    assert 1 <= len(shares) <= 5 and all(0.0 <= s <= 1.0 for s in shares)
    assert all(s < 1.0 for s in shares[:-1])  # tried until one held in every trial
    assert shares[-1] == 1.0 and attempt.robust_search is None  # so no wider plan was searched
    good = [g for g in attempt.planned if g.quality > 0]
    assert attempt.grasp == good[most_robust(shares)]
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
        "verify",
        "grasp",
        "sense",
        "retrack",
        "lift",
        "complete",
    ]


def test_a_tall_box_the_first_approach_knocks_over_is_found_again_and_held(api, tmp_path_factory):
    tall = tmp_path_factory.mktemp("tall") / "tall.obj"
    trimesh.creation.box((0.045, 0.06, 0.18)).export(tall)
    body = {"object": str(tall), "object_yaw": 0.3, "toppling_grasps": 1, **SMALL}
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded" and status.success, status.error
    knocked, *later = status.iterations
    assert not knocked.grasp_success and knocked.grasp_shift_m > 0.1  # it fell over
    # found where it fell (by tracking from where the hand pushed it, relocation or a new
    # view): the shape of its next attempt lies on it
    assert later[0].metrics.chamfer_mm < 10
    assert later[-1].grasp_success
    # before it planned, the wrist camera looked at the fallen box's far side, and the box
    # was completed again with that view
    assert knocked.far_side_points == 0 and later[0].far_side_points > 100
    assert later[0].far_side_mesh not in (None, later[0].mesh)
    assert trimesh.load(later[0].far_side_mesh).is_watertight
    folder = Path(later[0].far_side_mesh).parent
    checkpoint = RunCheckpoint.model_validate_json((folder / "checkpoint.json").read_text())
    assert len(checkpoint.far_side) == len(checkpoint.far_side_cameras) >= 1
    assert (folder / "far_side_cloud_02.ply").is_file()
    events = event_messages(api, status.run_id)
    stages = [e["stage"] for e in events if e["kind"] == "stage_started" and e["iteration"] == 2]
    stages = [s for s in stages if s != "metrics"]
    assert stages[stages.index("wrist") - 1 : stages.index("plan") + 1] == [
        "track",
        "wrist",
        "complete",
        "plan",
    ], stages
    assert sum(e["kind"] == "shape" and e["iteration"] == 2 for e in events) == 2


def test_a_run_with_explore_sets_the_held_box_down_and_touches_where_it_is_least_certain(api, box):
    """`explore: 2`: once held, the box is set down, the wrist camera looks at its far side,
    and each touch closes where the shape is least certain, senses, opens without a lift, and
    completes the shape again; the run stays a success, the touches count as no attempt, and
    every shape is published."""
    body = {"object": str(box), "object_yaw": 0.3, **SMALL, "explore": 2}
    run_id = start_run(api, body)
    status = finished(api, run_id)
    assert status.state == "succeeded" and status.success, status.error
    held, *touches = status.iterations
    assert held.grasp_success and not held.touch
    assert [t.touch for t in touches] == [True, True]
    for touch in touches:
        assert touch.grasp is not None and touch.grasp_success is None
        assert touch.metrics is not None and touch.free_space_points > 0
    grasps = [np.array(it.grasp.pose.position) for it in status.iterations]
    assert min(np.linalg.norm(a - b) for a, b in itertools.combinations(grasps, 2)) > 0.005
    events = event_messages(api, run_id)
    infos = [e["message"] for e in events if e["kind"] == "info"]
    said = [m for m in infos if "is unobserved" in m]
    assert [m.split(" closes")[0] for m in said] == [f"touch {t.iteration}" for t in touches]
    stages = [(e["iteration"], e["stage"]) for e in events if e["kind"] == "stage_started"]
    first_touch = [s for i, s in stages if i == touches[0].iteration and s != "metrics"]
    assert first_touch[:6] == ["place", "capture", "track", "wrist", "complete", "plan"]
    assert first_touch[-4:] == ["sense", "retrack", "release", "complete"]
    assert "lift" not in first_touch
    assert touches[0].far_side_points > 0 and touches[1].far_side_points == 0
    assert sum(e["kind"] == "shape" for e in events) == 2 + len(status.iterations)


KEEP_EVIDENCE = {
    "min_fitness": 0.0,
    "min_fitness_closed": 0.0,
    "max_rmse_m": 0.1,
    "max_seen_through": 1.0,
}
"""evidence limits that trust every pose: a grasp's evidence is always used"""


WITHOUT_FAR_SIDE = ["visual", "camera_free_space", "gripper_free_space", "tactile"]
"""the default sources but the far-side look: attempt 2 plans on what attempt 1 sensed alone"""


@pytest.fixture(scope="module")
def failed_lift(box: Path) -> dict:
    """The request of a box run whose first lift loses the grip (`failed_lift_run` runs it;
    the reproducibility test runs it again)."""
    # at a yaw the camera sees two sides: a box seen face-on leaves tracking nothing to pin its
    # slide along the front edge by, and a run rightly sees it anew
    return {
        "object": str(box),
        "object_yaw": 0.9,
        "failing_lifts": 1,
        "seed": 1,
        "evidence": KEEP_EVIDENCE,
        "sources": WITHOUT_FAR_SIDE,
        **SMALL,
    }


SUBSCRIBER = """
import sys, threading
from shapegrasp.platform import keys
from shapegrasp.platform.transport import NetworkConfig, Node
out = open(sys.argv[2], "w", buffering=1)
with Node(NetworkConfig(connect=[sys.argv[1]])) as node:
    node.subscribe(keys.RUN_SHAPE, lambda u, _key: out.write(
        f"{u.run_id} {u.iteration} {u.restart} {len(u.mesh.vertices)} {','.join(u.sources)}\\n"))
    out.write("ready\\n")
    threading.Event().wait()
"""


@dataclass(frozen=True)
class Watched:
    """A finished run and the shape updates that a subscriber in another process received
    while it ran: `run_id iteration restart vertices sources` per line; and what a plain
    Zenoh session saw of it as ROS 2 would: (key, CDR payload, attachment) of every sample on
    rmw_zenoh's keys, and the liveliness tokens."""

    status: RunStatus
    updates: list[list[str]]
    ros_samples: list[tuple[str, bytes, bytes]]
    ros_tokens: list[str]


def plain_session(endpoint: str) -> zenoh.Session:
    config = zenoh.Config()
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


@pytest.fixture(scope="module")
def failed_lift_run(cluster, api, failed_lift: dict, tmp_path_factory) -> Watched:
    """The failed-lift run, watched: four tests check it."""
    received = tmp_path_factory.mktemp("subscriber") / "shapes.txt"
    listener = subprocess.Popen(
        [sys.executable, "-c", SUBSCRIBER, cluster.zenoh_endpoint, str(received)]
    )
    ros_samples: list[tuple[str, bytes, bytes]] = []
    session = plain_session(cluster.zenoh_endpoint)
    try:
        for key in ("0/shapegrasp/**", "0/tf/**"):
            session.declare_subscriber(
                key,
                lambda s: ros_samples.append(
                    (str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes())
                ),
            )
        wait_until(lambda: received.is_file() and "ready" in received.read_text(), 30, "ready")
        tokens = [
            str(reply.ok.key_expr)
            for reply in session.liveliness().get(f"{ADMIN_SPACE}/0/**", timeout=5)
            if reply.ok is not None
        ]
        status = finished(api, start_run(api, failed_lift))
        completed = published_shapes(status)
        restarts = sum(it.resegmented for it in status.iterations)
        wait_until(
            lambda: len(received.read_text().splitlines()) > len(completed) + restarts, 10, "shapes"
        )
    finally:
        listener.send_signal(signal.SIGTERM)
        listener.wait(10)
        session.close()
    updates = [line.split() for line in received.read_text().splitlines()[1:]]
    return Watched(status, updates, ros_samples, tokens)


def published_shapes(status: RunStatus) -> list[tuple[int, str]]:
    """(iteration, mesh path) of every shape a run published, in order: O_0, then per attempt
    its far-side completion (after a failed attempt) and O_r."""
    shapes = [(0, status.initial.mesh)]
    for it in status.iterations:
        shapes += [(it.iteration, m) for m in dict.fromkeys([it.far_side_mesh, it.mesh]) if m]
    return shapes


def test_a_failed_lift_is_retracked_recompleted_with_its_contacts_and_tried_again(failed_lift_run):
    status = failed_lift_run.status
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


def test_the_attempt_after_a_failed_grasp_passes_over_the_grasps_that_repeat_it(
    api, failed_lift_run
):
    status = failed_lift_run.status
    first, second = status.iterations[:2]
    checkpoint = RunCheckpoint.model_validate_json(
        (Path(second.mesh).parent / "checkpoint.json").read_text()
    )
    # attempt 1 fixed the canonical frame as the world, so its grasp is where it failed
    [failed] = checkpoint.failed_grasps
    assert np.allclose(failed.matrix(), first.grasp.pose.matrix(), atol=1e-6)
    messages = [e["message"] for e in event_messages(api, status.run_id)]
    assert any(m.startswith("attempt 2 passes over ") for m in messages), messages
    # the box barely moved when the grip was lost, so the world frame shows it too
    assert not repeats(second.grasp.pose, [failed])


def test_a_palm_pose_repeats_a_failed_one_only_when_near_it_and_approaching_alike():
    failed = Pose(position=(0.0, 0.0, 0.1))
    assert repeats(Pose(position=(0.02, 0.0, 0.1)), [failed])
    assert not repeats(Pose(position=(0.04, 0.0, 0.1)), [failed])
    tilted = Pose(position=(0.0, 0.0, 0.1), orientation=(0.0, 0.3827, 0.0, 0.9239))  # 45° about y
    assert not repeats(tilted, [failed])
    assert not repeats(failed, [])


@pytest.fixture(scope="module")
def wide_can(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A can 12 cm across: wider than the 2F-85 opens (85 mm), so no plan holds it."""
    path = tmp_path_factory.mktemp("objects") / "wide_can.obj"
    trimesh.creation.cylinder(radius=0.06, height=0.12, sections=48).export(path)
    return path


FEW_SAMPLES = {
    "arm": "none",
    "planner_samples": 6,
    "planner_min_candidates": 0,
    "planner_first_k": 2,
}


def test_a_plan_without_a_feasible_grasp_is_followed_by_a_different_one_that_says_why(
    api, wide_can
):
    body = {"object": str(wide_can), "max_iters": 3, **FEW_SAMPLES}
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded" and status.success is False, status.error
    first, second, third = status.iterations
    assert first.grasp is None and first.note.startswith("no feasible grasp")
    # the first plan found nothing: the wrist camera looked at the far side, and the attempt
    # planned anew on the shape completed with it, then with more samples
    assert first.far_side_points > 0 and first.far_side_mesh == first.mesh
    earlier = first.replanned.split("; then ")
    assert len(earlier) == 2 and all(n.startswith("no feasible grasp") for n in earlier)
    assert first.plan_change.startswith("1 try taught nothing (attempt 1, second plan: no")
    assert first.plan_change.endswith("planned on the latest completion with 18 surface samples")
    # nothing touched the can since: no look again, and the ladder goes on to the views' hull
    assert second.far_side_points == third.far_side_points == 0
    assert second.grasp is None and second.replanned is None
    assert second.plan_change.startswith("2 tries taught nothing (attempt 1, third plan: no")
    assert "convex hull of the views with 18 surface samples" in second.plan_change
    assert third.plan_change.startswith("3 tries taught nothing (attempt 2: no feasible")
    messages = [e["message"] for e in event_messages(api, status.run_id)]
    for r in (1, 2, 3):
        assert any(m.startswith(f"attempt {r} plans differently: ") for m in messages)


def test_a_plan_on_the_true_mesh_without_a_feasible_grasp_plans_once_more_wider(api, wide_can):
    body = {"object": str(wide_can), "max_iters": 1, **FEW_SAMPLES, "plan_on_ground_truth": True}
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded" and status.success is False, status.error
    [only] = status.iterations
    assert only.grasp is None and only.replanned.startswith("no feasible grasp")
    assert only.plan_change.startswith("1 try taught nothing (attempt 1: no feasible")
    assert only.plan_change.endswith("planned on the true mesh with 18 surface samples")


def tiny_plan(box: Path, samples: int, robust_trials: int) -> dict:
    """A request of one attempt on the box's true mesh whose plan samples `samples` surface
    points and waits for one good grasp (the hand alone)."""
    return {
        "object": str(box),
        "arm": "none",
        "max_iters": 1,
        "planner_samples": samples,
        "planner_min_candidates": 0,
        "planner_first_k": 1,
        "planner_robust_trials": robust_trials,
        "plan_on_ground_truth": True,
    }


def test_an_attempt_whose_second_plan_has_a_feasible_grasp_executes_it(api, box):
    # one surface point, one candidate: at seed 0 (as at 16 of 25 seeds) none holds
    status = finished(api, start_run(api, tiny_plan(box, samples=1, robust_trials=0)))
    assert status.state == "succeeded", status.error
    [only] = status.iterations
    assert only.replanned == "no feasible grasp: 0 of 1 simulated candidates held the object"
    assert only.plan_change.endswith("planned on the true mesh with 3 surface samples")
    assert only.grasp is not None and only.note is None and only.grasp_success


def test_an_attempt_whose_best_grasps_all_drop_in_some_trials_searches_a_wider_plan(api, box):
    # at seed 0, the one feasible grasp of a 2-point plan holds in 7 of 8 trials
    status = finished(api, start_run(api, tiny_plan(box, samples=2, robust_trials=8)))
    assert status.state == "succeeded", status.error
    [only] = status.iterations
    first = [g for g in only.planned if g.quality > 0]
    [share, *searched] = only.robustness  # the first plan's one grasp, then the wider plan's
    assert share < 1.0 and searched and all(s < 1.0 for s in searched[:-1])
    assert only.robust_search.startswith(
        f"the most robust of the plan's 1 best feasible grasps held in {share:.0%} of 8 "
        "perturbed trials: planned once more with 6 surface samples; its feasible grasps "
        f"tried held in {', '.join(f'{s:.0%}' for s in searched)}"
    )
    if max(searched) > share:  # the most robust of both plans is executed, the first at equal
        assert only.grasp not in first
    else:
        assert only.grasp == first[0]
    stages = [
        e["stage"] for e in event_messages(api, status.run_id) if e["kind"] == "stage_started"
    ]
    plan = stages.index("plan")
    assert stages[plan : plan + 7] == [
        "plan",
        "check",
        "verify",
        "plan",
        "check",
        "verify",
        "grasp",
    ]


def test_an_object_the_camera_cut_off_is_completed_whole_once_the_camera_turned_to_it(
    api, tmp_path
):
    long_box = tmp_path / "long_box.obj"
    trimesh.creation.box((0.06, 0.16, 0.05)).export(long_box)
    aside = {"object_position": [0.0, 0.26], "camera_aim": [0.0, -0.10]}  # 36 cm beside it
    body = {"object": str(long_box), **aside, **SMALL, "max_iters": 1}
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded", status.error
    messages = [e["message"] for e in event_messages(api, status.run_id)]
    assert any("the table camera turned to look at" in m for m in messages), messages
    view = trimesh.load(Path(status.initial.cloud).parent / "camera_cloud_00.ply").vertices
    assert np.ptp(view[:, 1]) == pytest.approx(0.16, abs=0.01)  # the whole length, end to end
    assert status.initial.metrics.chamfer_mm < 8.0


def test_the_same_request_twice_gives_the_same_shape_and_the_same_grasps(
    api, failed_lift, failed_lift_run
):
    first, again = failed_lift_run.status, finished(api, start_run(api, failed_lift))
    assert first.state == again.state == "succeeded", (first.error, again.error)
    o_0 = [trimesh.load(s.initial.mesh, force="mesh") for s in (first, again)]
    assert chamfer(surface_points(o_0[0]), surface_points(o_0[1])) < 1e-4  # 0.1 mm
    grasps = [[it.grasp.pose for it in s.iterations if it.grasp] for s in (first, again)]
    assert len(grasps[0]) >= 2 and len(grasps[0]) == len(grasps[1])
    for a, b in zip(*grasps, strict=True):
        assert np.allclose(a.matrix(), b.matrix(), atol=1e-9)


def test_evidence_placed_by_a_doubtful_pose_is_left_out_and_the_shape_stays_as_it_was(api, box):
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
    events = event_messages(api, status.run_id)
    [event] = [e for e in events if e["kind"] == "evidence_left_out"]
    assert event["iteration"] == 1 and "gripper_free_space, tactile left out" in event["message"]
    # nothing new to complete from: the shape stays what it was, to the vertex
    assert any(
        "added nothing to complete from: O_1 is the last shape" in e["message"] for e in events
    )
    assert Path(attempt.mesh).read_bytes() == Path(status.initial.mesh).read_bytes()
    assert attempt.metrics == status.initial.metrics


def test_a_grasp_that_adds_only_free_space_keeps_the_shape_exactly_when_none_lies_inside_it(
    api, box
):
    sources = ["visual", "camera_free_space", "gripper_free_space"]
    body = {**SMALL, "object": str(box), "failing_lifts": 1, "max_iters": 1, "sources": sources}
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded", status.error
    [attempt] = status.iterations
    assert attempt.left_out is None and attempt.free_space_points > 0
    folder = Path(attempt.mesh).parent
    o_0 = trimesh.load(status.initial.mesh, force="mesh")
    free = trimesh.load(folder / "gripper_free_space_01.ply").vertices  # canonical frame
    inside = int(o_0.contains(free).sum())
    kept = Path(attempt.mesh).read_bytes() == Path(status.initial.mesh).read_bytes()
    confirmed = [
        e for e in event_messages(api, status.run_id) if "only confirms O_0" in e["message"]
    ]
    assert kept == (inside == 0) == bool(confirmed), (inside, kept, confirmed)


def test_a_subscriber_in_another_process_receives_every_shape_update(failed_lift_run):
    status, lines = failed_lift_run.status, failed_lift_run.updates
    restarts = sum(it.resegmented for it in status.iterations)
    assert {run for run, *_ in lines} == {status.run_id}
    assert sum(restart == "True" for _, _, restart, _, _ in lines) == restarts
    updates = [
        (int(r), int(n), sources) for _, r, restart, n, sources in lines if restart == "False"
    ]
    shapes = published_shapes(status)
    assert [r for r, _, _ in updates] == [r for r, _ in shapes]
    assert [n for _, n, _ in updates] == [len(trimesh.load(m).vertices) for _, m in shapes]
    assert updates[0][2] == "visual,camera_free_space" and "tactile" in updates[1][2]


def test_a_zenoh_subscriber_decodes_every_ros2_topic_of_a_run_on_rmw_zenohs_keys(failed_lift_run):
    status, samples = failed_lift_run.status, failed_lift_run.ros_samples
    tokens = {key: parse_token(key) for key in failed_lift_run.ros_tokens}
    [node] = [t for t in tokens.values() if t.kind == "NN"]
    assert node.node_name == "shapegrasp" and node.domain_id == 0
    published = {t.topic: key for key, t in tokens.items() if t.kind == "MP" and t.zid == node.zid}
    assert set(published) == {topic.name for topic in ROS_TOPICS}
    shapes = len(failed_lift_run.updates)
    for topic in ROS_TOPICS:
        token = tokens[published[topic.name]]
        assert (token.dds_type, token.type_hash) == (topic.dds_type, topic.type_hash)
        received = [(payload, a) for key, payload, a in samples if key == topic.key(0)]
        decoded = [from_cdr(payload, topic.msgtype) for payload, _ in received]
        attachments = [parse_attachment(a) for _, a in received]
        sequences = [a.sequence for a in attachments]
        assert sequences == sorted(sequences) and len(set(sequences)) == len(sequences)
        assert {a.gid for a in attachments} == {gid(published[topic.name])}
        if topic is EVENTS:
            seqs = [
                e["seq"] for m in decoded if (e := json.loads(m.data))["run_id"] == status.run_id
            ]
            assert len(seqs) > 10 and seqs == sorted(seqs)
        else:
            assert len(decoded) == shapes, topic.name
    markers = [from_cdr(p, SHAPE.msgtype) for k, p, _ in samples if k == SHAPE.key(0)]
    assert all(m.type == m.TRIANGLE_LIST and m.header.frame_id == "world" for m in markers)
    if not any(it.resegmented for it in status.iterations):  # a marker per mesh, 3 corners a face
        meshes = [path for _, path in published_shapes(status)]
        assert [len(m.points) for m in markers] == [3 * len(trimesh.load(p).faces) for p in meshes]
    clouds = [from_cdr(p, CLOUD.msgtype) for k, p, _ in samples if k == CLOUD.key(0)]
    assert len(cloud_points(clouds[0])) == clouds[0].width > 100


def test_every_run_is_an_mcap_file_of_its_ros2_messages(failed_lift_run, api):
    status = failed_lift_run.status
    recording = Path(status.initial.mesh).parent / "run.mcap"
    served = api.get(f"/runs/{status.run_id}/recording")
    assert served.headers["content-type"] == "application/x-mcap"
    assert served.content == recording.read_bytes()
    with AnyReader([recording]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        events = [
            json.loads(reader.deserialize(raw, c.msgtype).data)
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == EVENTS.name]
            )
        ]
    shapes = len(failed_lift_run.updates)
    assert {t: n for t, n in counts.items() if t != EVENTS.name} == {
        t.name: shapes for t in ROS_TOPICS if t is not EVENTS
    }
    streamed = event_messages(api, status.run_id)  # from the run's start: the loop's recording
    start = next(i for i, e in enumerate(streamed) if e.get("state") == "running")
    assert [e["seq"] for e in events] == [e["seq"] for e in streamed[start:]]


def test_bench_writes_its_tables_and_plots_and_resumes_without_rerunning(
    cluster, api, box, tmp_path
):
    config = BenchConfig(
        [box],
        "robotiq_2f85",
        runs=1,
        max_iters=1,
        out=tmp_path / "bench",
        planner_samples=30,
        arm=ArmName.none,
    )
    base = f"http://127.0.0.1:{cluster.api_port}"
    done = run_bench(config, base)
    [(_, run), (_, bound)] = done
    assert run.state == "succeeded" and bound.state == "succeeded", (run.error, bound.error)
    variants = run.iterations[0].variants if run.iterations[0].mesh else run.initial.variants
    assert {"visual_only", "tactile", "visuo_haptic", "convex_hull", "mirror"} <= set(variants)
    assert run.iterations[0].contact  # the grasp added evidence to all variants but these:
    said = "variants visual_only, camera_free_space, convex_hull, mirror: their evidence is"
    assert any(e["message"].startswith(said) for e in event_messages(api, run.run_id))
    assert variants["visual_only"] == run.initial.variants["visual_only"]
    assert bound.request.plan_on_ground_truth and len(bound.iterations) == 1
    results = [Result("box", 0, False, run), Result("box", 0, True, bound)]
    written = write_summary(
        results, config.out, "shapegrasp bench --objects box.obj", "a CPU", (config.out, results)
    )
    summary = (config.out / "summary.md").read_text()
    assert "Ran on a CPU." in summary and f"## Run for run against `{config.out}`" in summary
    assert "0 later or never, 2 at the same attempt; 2 came out exactly alike" in summary
    assert (
        "| visuo_haptic |" in summary and "| box | 1 |" in summary and "| **all** | 1 |" in summary
    )
    held = sum(bool(it.grasp_success) for it in run.iterations)  # every attempt by its outcome
    twice = sum(it.replanned is not None for it in run.iterations)  # and those that replanned
    searched = sum(it.robust_search is not None for it in run.iterations)  # or searched
    row = f"| the completed shape | {len(run.iterations)} | {held} |"
    [line] = [line for line in summary.splitlines() if line.startswith(row)]
    assert line.endswith(f" | {twice} | {searched} |"), line
    o_0 = run.initial.metrics.chamfer_mm
    assert f"| box | 0 | {o_0:.2f} |" in summary  # O_0 to the final shape, per run
    for png in written[1:]:
        assert png.read_bytes().startswith(b"\x89PNG") and png.stat().st_size > 10_000
    runs_before = len(api.get("/runs").json())
    again = run_bench(config, base)
    assert [s.run_id for _, s in again] == [s.run_id for _, s in done]
    assert len(api.get("/runs").json()) == runs_before


def test_the_viewer_page_draws_the_last_run_and_its_snapshot_and_recording_are_kept(
    cluster, api, failed_lift_run, tmp_path
):
    assert shutil.which("chromium") and shutil.which("chromedriver"), "`make browser` first"
    from selenium import webdriver
    from selenium.webdriver.common.by import By

    status = failed_lift_run.status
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
    screenshot = tmp_path / "viewer.png"

    def drawn() -> bool:
        """The scene arrived over the viewer's websocket and is rendered in the 3D view."""
        driver.save_screenshot(str(screenshot))
        pixels = np.asarray(Image.open(screenshot).convert("RGB"), dtype=float)
        height, width, _ = pixels.shape
        centre = pixels[height // 4 : 3 * height // 4, width // 4 : 3 * width // 4]
        return centre.std() > 10 and len(np.unique(centre.reshape(-1, 3), axis=0)) > 100

    try:
        driver.get(url)
        wait_until(lambda: driver.find_elements(By.TAG_NAME, "canvas"), 60, "the 3D canvas")
        wait_until(drawn, 60, "the run's scene drawn in the 3D view")
    finally:
        driver.quit()
    folder = cluster.data_dir / status.run_id
    wait_until(lambda: (folder / "recording.viser").is_file(), 20, "the recording")
    assert (folder / "snapshot.png").read_bytes().startswith(b"\x89PNG")
