"""Several objects on the table: each segmented, planned around its neighbours and grasped in
turn, every service a real process on one Zenoh network."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh

from shapegrasp.platform import keys
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import (
    CameraIntrinsics,
    CameraView,
    CaptureRequest,
    GraspRequest,
    GroundTruthRequest,
    Obstacle,
    PlacedObject,
    PlanJob,
    PlannerParams,
    PointCloud,
    Pose,
    SceneRequest,
    SegmentedObject,
    SegmentRequest,
    SegmentResult,
    Timing,
    TriangleMesh,
)
from shapegrasp.services.completion.camera_space import CameraSpace
from shapegrasp.services.orchestrator.scene import Table

from .conftest import SMALL, finished, start_run

BOX = (0.05, 0.06, 0.10)


@pytest.fixture(scope="module")
def boxes(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three 5 × 6 × 10 cm boxes, each its own file (a refusal names the file)."""
    folder = tmp_path_factory.mktemp("boxes")
    paths = [folder / f"box_{name}.obj" for name in "abc"]
    for path in paths:
        trimesh.creation.box(BOX).export(path)
    return paths


@pytest.fixture(scope="module")
def member(cluster) -> Iterator[Node]:
    """A node on the cluster's network, to call the robot, perception and the planner."""
    with Node(NetworkConfig(connect=[cluster.zenoh_endpoint])) as node:
        yield node


def robot(node: Node, op: keys.Operation, request, timeout: float = 30.0):
    return node.call(op, request, timeout, robot_id="sim")


def test_two_touching_boxes_of_different_colours_are_segmented_as_two_objects(member, boxes):
    scene = SceneRequest(
        object=str(boxes[0]),
        position=(0.0, -0.03),
        others=[PlacedObject(object=str(boxes[1]), position=(0.0, 0.03), yaw=0.0)],
        depth="active_stereo",
    )
    robot(member, keys.ROBOT_SCENE, scene)
    frame = robot(member, keys.ROBOT_CAPTURE, CaptureRequest())
    found = member.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame, all_objects=True))
    assert len(found.objects) == 2
    truth = robot(member, keys.ROBOT_GROUND_TRUTH, GroundTruthRequest())
    gap = (truth.poses[0].position[1] + truth.poses[1].position[1]) / 2  # where they touch
    sides = [np.sign(o.cloud.points[:, 1] - gap) for o in found.objects]
    for side in sides:  # each object's points lie on one side of the faces they share
        assert abs(side.mean()) > 0.99
    assert sides[0].mean() * sides[1].mean() < 0
    assert abs(truth.poses[0].position[1] - truth.poses[1].position[1]) < BOX[1] + 0.005


@pytest.mark.parametrize("depth", ["perfect", "active_stereo"])
def test_a_bar_that_a_nearer_box_cuts_in_two_is_segmented_as_one_object(member, tmp_path, depth):
    tall, bar = tmp_path / "tall.obj", tmp_path / "bar.obj"
    trimesh.creation.box((0.05, 0.05, 0.15)).export(tall)
    trimesh.creation.box((0.04, 0.20, 0.04)).export(bar)
    scene = SceneRequest(  # the table camera looks along +x: the box hides the bar's middle
        object=str(tall),
        position=(0.0, 0.0),
        others=[PlacedObject(object=str(bar), position=(0.08, 0.0), yaw=0.0)],
        depth=depth,
    )
    robot(member, keys.ROBOT_SCENE, scene)
    frame = robot(member, keys.ROBOT_CAPTURE, CaptureRequest())
    found = member.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame, all_objects=True))
    assert len(found.objects) == 2
    behind = max(found.objects, key=lambda o: o.cloud.points[:, 0].mean()).cloud.points
    assert behind[:, 1].min() < -0.07 and behind[:, 1].max() > 0.07  # both of its ends


def test_a_grasp_between_two_neighbours_that_would_hit_one_is_rejected_naming_it(member, boxes):
    middle = trimesh.creation.box(BOX).apply_translation((0.0, 0.0, BOX[2] / 2))
    beside = {
        name: trimesh.creation.box(BOX).apply_translation((0.0, y, BOX[2] / 2))
        for name, y in (("object 2", 0.075), ("object 3", -0.075))
    }
    job = PlanJob(
        job_id="between-neighbours",
        mesh=TriangleMesh(vertices=middle.vertices, faces=middle.faces),
        gripper="robotiq_2f85",
        params=PlannerParams(samples=40, rotations=4),
        obstacles=[
            Obstacle(name=name, mesh=TriangleMesh(vertices=m.vertices, faces=m.faces))
            for name, m in beside.items()
        ],
    )
    prepared = member.call(keys.PLANNER_PREPARE, job, 60.0)
    for name in beside:
        assert prepared.rejected_by_reason[f"hand hits the neighbour {name}"] > 0
    assert prepared.poses  # grasps that keep clear of both are left
    scene = SceneRequest(
        object=str(boxes[0]),
        others=[
            PlacedObject(object=str(boxes[1]), position=(0.0, 0.075), yaw=0.0),
            PlacedObject(object=str(boxes[2]), position=(0.0, -0.075), yaw=0.0),
        ],
    )
    robot(member, keys.ROBOT_SCENE, scene)
    across = np.eye(4)  # a side grasp from −x, closing along y: its fingers reach the others
    across[:3, :3] = [[0, 0, 1], [0, 1, 0], [-1, 0, 0]]
    across[:3, 3] = (-0.12, 0.0, 0.05)
    check = robot(member, keys.ROBOT_CHECK_GRASP, GraspRequest(pose=Pose.from_matrix(across)))
    assert not check.feasible
    assert "box_b" in check.reason or "box_c" in check.reason, check.reason


@pytest.mark.slow(seconds=90)
def test_a_run_with_target_all_clears_three_objects_one_dropped_on_the_way_grasped_again(
    api, member, boxes
):
    body = {
        "object": str(boxes[0]),
        "others": [{"object": str(path)} for path in boxes[1:]],
        "target": "all",
        "depth": "active_stereo",
        "dropping_carries": 1,
        **SMALL,
    }
    status = finished(api, start_run(api, body))
    notes = [(o.object_id, o.success, o.note, o.centre) for o in status.objects]
    assert status.state == "succeeded" and status.success, (status.error, notes)
    assert [o.object_id for o in status.objects] == [1, 2, 3]  # the dropped one keeps its id
    for record in status.objects:
        assert record.success and record.placed and 1 <= record.attempts <= SMALL["max_iters"]
        assert record.metrics is not None and record.hull is not None
        assert record.metrics.chamfer_mm < 2 * record.hull.chamfer_mm
    assert {it.object_id for it in status.iterations} == {1, 2, 3}
    first = [it for it in status.iterations if it.object_id == 1]
    assert first[0].grasp_success and first[0].note == "dropped on the way to the drop zone"
    assert first[-1].grasp_success and first[-1].note is None
    assert status.objects[0].attempts == len(first) >= 2  # grasped again where it fell
    truth = robot(member, keys.ROBOT_GROUND_TRUTH, GroundTruthRequest())
    in_bin = [pose.position[2] < -0.5 for pose in truth.poses]  # in the bin beside the table
    assert all(in_bin), (truth.poses, status.objects, status.iterations[-1])
    listed = api.get(f"/runs/{status.run_id}/objects").json()
    assert [o["success"] for o in listed] == [True, True, True]
    mesh = api.get(f"/runs/{status.run_id}/objects/2/mesh")
    assert mesh.status_code == 200 and mesh.text.startswith(("v ", "#"))
    assert api.get(f"/runs/{status.run_id}/objects/9/mesh").status_code == 404


def test_an_object_hidden_from_the_table_camera_is_found_from_above_and_cleared(
    api, member, tmp_path
):
    """A block wider than the hand opens stands between the table camera (0.58 m along −x)
    and a small box: once the block has had its attempts, the wrist camera surveys the table
    from above, finds the box and it is cleared."""
    block, small = tmp_path / "block.obj", tmp_path / "small_box.obj"
    trimesh.creation.box((0.12, 0.12, 0.20)).export(block)
    trimesh.creation.box((0.04, 0.04, 0.04)).export(small)
    others = [PlacedObject(object=str(small), position=(0.06, 0.0), yaw=0.0)]
    robot(
        member,
        keys.ROBOT_SCENE,
        SceneRequest(object=str(block), position=(-0.08, 0.0), others=others),
    )
    frame = robot(member, keys.ROBOT_CAPTURE, CaptureRequest())
    seen = member.call(keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame, all_objects=True))
    assert len(seen.objects) == 1  # the table camera sees the block alone
    body = {
        "object": str(block),
        "object_position": [-0.08, 0.0],
        "others": [{"object": str(small), "position": [0.06, 0.0], "yaw": 0.0}],
        "target": "all",
        **SMALL,
        "max_iters": 1,
        "planner_samples": 20,
        "planner_min_candidates": 20,
    }
    status = finished(api, start_run(api, body))
    assert status.state == "succeeded" and not status.success, status.error
    block_record, box_record = status.objects
    assert not block_record.success and box_record.success and box_record.placed
    assert box_record.truth_index == 1
    truth = robot(member, keys.ROBOT_GROUND_TRUTH, GroundTruthRequest())
    assert truth.poses[1].position[2] < -0.5 and truth.poses[0].position[2] > -0.01


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ({"target": 0}, "object id from 1"),
        ({"target": "none"}, "all"),
        ({"target": "all", "explore": 2}, "explore touches a lone object"),
        ({"others": [{"object": "/no/such/box.obj"}]}, "does not exist"),
    ],
)
def test_a_scene_request_that_cannot_be_gets_422_saying_why(api, boxes, extra, words):
    response = api.post("/runs", json={"object": str(boxes[0]), **extra})
    assert response.status_code == 422
    assert any(words in d["msg"] for d in response.json()["detail"]), response.json()


def test_a_run_that_clears_the_table_may_take_its_time_limit_once_for_each_object(api, boxes):
    body = {
        "object": str(boxes[0]),
        "others": [{"object": str(path)} for path in boxes[1:]],
        "target": "all",
        "time_limit_s": 1.5,
        **SMALL,
    }
    status = finished(api, start_run(api, body))
    assert status.state == "failed"
    assert status.error.endswith("the run's time limit of 4.5 s (1.5 s for each object) is spent")
    assert 4.5 <= status.timing.total_s < 30, status.timing


def seen_at(*centres: tuple[float, float]) -> SegmentResult:
    """A view of small square patches standing at `centres` (x, y), 5 cm up."""
    grid = np.stack(np.meshgrid(np.linspace(-0.02, 0.02, 5), np.linspace(-0.02, 0.02, 5)), -1)
    patches = [np.column_stack([grid.reshape(-1, 2) + c, np.full(25, 0.05)]) for c in centres]
    objects = [SegmentedObject(cloud=PointCloud(points=p), object_pixels=len(p)) for p in patches]
    empty = PointCloud(points=np.zeros((0, 3)))
    return SegmentResult(cloud=empty, object_pixels=0, objects=objects, timing=Timing(total_s=0))


def test_objects_keep_their_ids_where_they_stand_when_pushed_and_not_in_the_drop_zone():
    camera = CameraView(
        intrinsics=CameraIntrinsics(width=640, height=480, fx=600, fy=600, cx=319.5, cy=239.5),
        pose=Pose(),
    )
    table = Table(drop_zone=(0.15, -0.5))
    table.look(seen_at((0.0, 0.0), (0.1, 0.0), (0.0, 0.15)), camera)
    assert list(table.objects) == [1, 2, 3]
    # object 1 was cleared, object 2 pushed 10 cm, object 1 lies in the drop zone
    table.look(seen_at((0.0, 0.15), (0.2, 0.0), (0.15, -0.5)), camera)
    assert list(table.objects) == [2, 3]
    assert table.objects[2].centre[0] == pytest.approx(0.2)
    # object 3, being grasped, was knocked 40 cm away: still object 3; a new one is 4
    table.look(seen_at((0.2, 0.0), (0.0, -0.25), (-0.3, -0.3)), camera, target=3)
    assert list(table.objects) == [2, 3, 4]
    assert table.objects[3].centre[1] == pytest.approx(-0.25)
    # a wrist camera's view of object 3 with object 2 at its centre: object 3 is the nearer one
    wrist = seen_at((0.19, 0.0), (0.01, -0.24))
    assert table.nearest(wrist, 3).points.mean(axis=0)[:2] == pytest.approx((0.01, -0.24))
    assert table.nearest(seen_at(), 3) is None


def test_a_view_of_part_of_the_table_forgets_no_object_and_adds_none():
    camera = CameraView(
        intrinsics=CameraIntrinsics(width=640, height=480, fx=600, fy=600, cx=319.5, cy=239.5),
        pose=Pose(),
    )
    table = Table(drop_zone=(0.15, -0.5))
    table.look(seen_at((0.0, 0.0), (0.2, 0.1), (-0.2, -0.15)), camera)
    # the camera turned to object 3: objects 1 and 2 are out of view, a speck in view is new
    table.look(seen_at((-0.21, -0.15), (-0.3, -0.3)), camera, target=3, whole=False)
    assert list(table.objects) == [1, 2, 3]
    assert table.objects[2].centre[:2] == pytest.approx((0.2, 0.1))
    assert table.objects[3].centre[0] == pytest.approx(-0.21)
    # back home, the whole table: object 2 keeps its id where it stands
    table.look(seen_at((0.0, 0.0), (0.2, 0.1)), camera)
    assert list(table.objects) == [1, 2]


def test_what_a_neighbour_hides_from_the_camera_is_unknown_not_empty():
    camera = CameraView(  # at the origin, looking along +z
        intrinsics=CameraIntrinsics(width=640, height=480, fx=600, fy=600, cx=319.5, cy=239.5),
        pose=Pose(),
    )
    square = np.stack(np.meshgrid(np.linspace(-1, 1, 41), np.linspace(-1, 1, 41)), -1)
    square = square.reshape(-1, 2)
    target = np.column_stack([0.1 * square, np.full(len(square), 1.0)])  # 1 m away
    neighbour = np.column_stack([0.1 * square + (0.2, 0.0), np.full(len(square), 0.5)])
    hidden = np.array([[0.32, 0.0, 0.8]])  # behind the neighbour, beside the target
    before = np.array([[0.2, 0.0, 0.4]])  # in front of the neighbour
    alone = CameraSpace(target, camera)
    beside = CameraSpace(target, camera, occluders=neighbour)
    assert alone.free(hidden)[0] > 0  # seen empty, were the neighbour not there
    assert beside.free(hidden)[0] <= 0
    assert alone.free(before)[0] > 0 and beside.free(before)[0] > 0
