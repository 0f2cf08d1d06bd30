"""Shape completion: the shipped prior, the baselines, the metrics, training, the service."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet_data
import pytest
import torch
import trimesh
from pydantic import ValidationError

from shapegrasp.evaluation.metrics import shape_metrics
from shapegrasp.geometry.raycast import occupied, raycasting_scene
from shapegrasp.platform import keys
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    CameraView,
    CaptureRequest,
    CompletionRequest,
    CompletionResult,
    Empty,
    PointCloud,
    SceneRequest,
    TactilePatch,
    TactileReading,
)
from shapegrasp.schemas.geometry import optical_pose
from shapegrasp.services.completion import household
from shapegrasp.services.completion.baselines import convex_hull
from shapegrasp.services.completion.camera_space import CameraSpace
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.dataset import (
    resting_poses,
    shape_mesh,
    upright_mesh,
    urdf_mesh,
)
from shapegrasp.services.completion.infer import Bounds, Completer, InferenceConfig
from shapegrasp.services.completion.shapes import random_shape
from shapegrasp.services.completion.support import Support
from shapegrasp.services.completion.train import TrainConfig, train
from shapegrasp.services.perception.segment import segment
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.services.robot_bridge.picture import top_grasp

DATA = Path(pybullet_data.getDataPath())


@pytest.fixture(scope="module")
def completer() -> Completer:
    return Completer()


def held_out_objects(folder: Path) -> list[Path]:
    """Objects outside the training set: two procedural shapes of another seed, a test mesh."""
    rng = np.random.default_rng(4242)
    paths = []
    for index in range(2):
        shape = random_shape(rng, index)
        paths.append(folder / f"{shape.name}.obj")
        shape_mesh(shape).export(paths[-1])
    paths.append(folder / "urdf-950.obj")
    upright_mesh(urdf_mesh(950), 0.14).export(paths[-1])
    return [*paths, DATA / "objects" / "mug.obj"]


def observe(path: Path, with_grasp: bool = False):
    """(cloud, camera, tactile, gripper free space, true mesh) of one view."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=0.7))
        frame = robot.capture(CaptureRequest())
        seen = segment(frame)
        camera = frame.view()
        tactile = gripper = None
        height = float(seen.points[:, 2].max())
        grasp = top_grasp(height, depth=float(np.clip(0.17 - height, 0.10, 0.16)))
        if with_grasp and robot.check_grasp(grasp).feasible:  # fingertips clear the table
            robot.execute_grasp(grasp)
            tactile, gripper = robot.tactile(Empty()), robot.free_space(Empty())
        cloud = PointCloud(points=seen.points, normals=seen.normals)
        return cloud, camera, tactile, gripper, robot.world.ground_truth_mesh()
    finally:
        robot.close()


ASSETS = Path(__file__).resolve().parents[1] / "shapegrasp" / "assets" / "objects"


Seen = tuple[PointCloud, CameraView, trimesh.Trimesh]
"""one table-camera view: the segmented cloud, the camera, the true mesh"""


def seen_once(path: Path, yaw: float = 0.7) -> Seen:
    """One table-camera view of `path` with perfect depth."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=yaw))
        frame = robot.capture(CaptureRequest())
        seen = segment(frame)
        cloud = PointCloud(points=seen.points, normals=seen.normals)
        return cloud, frame.view(), robot.world.ground_truth_mesh()
    finally:
        robot.close()


def chamfer_against_hull(seen: Seen, ours: CompletionResult, completer) -> tuple[float, float]:
    """(our Chamfer with the camera, the hull's Chamfer), mm, on one view."""
    cloud, _, truth = seen
    hull = complete(CompletionRequest(cloud=cloud, method="convex_hull"), completer)
    assert ours.warnings == [], "the hull fallback or a diverged latent stood in"
    assert ours.watertight
    scores = [
        shape_metrics(trimesh.Trimesh(r.mesh.vertices, r.mesh.faces), truth).chamfer_mm
        for r in (ours, hull)
    ]
    return scores[0], scores[1]


def completed(seen: Seen, completer) -> CompletionResult:
    cloud, camera, _ = seen
    return complete(CompletionRequest(cloud=cloud, camera=camera), completer)


@pytest.fixture(scope="module")
def bottle(completer) -> tuple[Seen, CompletionResult]:
    """The bundled bottle seen once, and its completion with the camera (several tests)."""
    seen = seen_once(ASSETS / "bottle.obj")
    return seen, completed(seen, completer)


@pytest.mark.parametrize(
    "solid",
    [trimesh.creation.box((0.05, 0.075, 0.05)), trimesh.creation.cylinder(0.033, 0.10)],
    ids=["brick", "soup can"],
)
def test_a_box_or_can_seen_with_its_top_stays_within_1_5_times_the_hull(completer, tmp_path, solid):
    path = tmp_path / "solid.obj"
    solid.export(path)
    seen = seen_once(path)
    ours, hull = chamfer_against_hull(seen, completed(seen, completer), completer)
    assert ours <= 1.5 * hull, f"{ours:.1f} mm against the hull's {hull:.1f} mm"


def test_a_bottle_comes_out_closer_than_the_hull(completer, bottle):
    ours, hull = chamfer_against_hull(*bottle, completer)
    assert ours < hull, f"{ours:.1f} mm against the hull's {hull:.1f} mm"


def test_the_completion_passes_through_the_view_and_stays_out_of_seen_empty_space(bottle):
    (cloud, camera, _), result = bottle
    mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
    scene = raycasting_scene(mesh)
    distance = scene.compute_distance(o3d.core.Tensor(cloud.points.astype(np.float32))).numpy()
    assert np.mean(distance <= 0.002) >= 0.95
    space = CameraSpace(cloud.points, camera)
    box = np.random.default_rng(0).uniform(mesh.bounds[0] - 0.03, mesh.bounds[1] + 0.03, (20000, 3))
    seen_empty = box[space.free(box) > 0.002]
    assert np.mean(occupied(scene, seen_empty)) < 0.01


def test_a_view_from_behind_bounds_the_shape_as_the_cameras_view_does(completer):
    """The pitcher's back and handle, seen by another camera (without its camera: one at the
    viewpoint their normals face), are in the shape's hull, and the space that camera saw
    empty carves it: the shape comes out far closer, and none of it lies deep inside the
    pitcher; with the camera that took the view, too."""
    pitcher = household.HOUSEHOLD / "pitcher.ply"  # its handle faces away from the camera
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(pitcher), yaw=-2.9))
        frame = robot.capture(CaptureRequest())
        centre = segment(frame).points.mean(axis=0)
        eye = np.array(frame.camera_pose.position)
        away = (centre - eye)[:2] / np.linalg.norm((centre - eye)[:2])
        behind = np.array([*(centre[:2] + 0.3 * away), centre[2] + 0.3])
        wrist = robot.capture(CaptureRequest(camera="wrist", palm=optical_pose(behind, centre)))
        truth = robot.world.ground_truth_mesh()
    finally:
        robot.close()
    near, far = (segment(f) for f in (frame, wrist))
    cloud, other = (PointCloud(points=v.points, normals=v.normals) for v in (near, far))
    alone = complete(CompletionRequest(cloud=cloud, camera=frame.view()), completer)
    both = complete(CompletionRequest(cloud=cloud, views=[other], camera=frame.view()), completer)
    shapes = [trimesh.Trimesh(r.mesh.vertices, r.mesh.faces) for r in (alone, both)]
    scores = [shape_metrics(m, truth).chamfer_mm for m in shapes]
    assert both.watertight and scores[1] < 0.7 * scores[0], scores  # 6.5 against 12.4 mm
    inner = trimesh.proximity.signed_distance(truth, shapes[1].sample(2000, seed=0))
    assert np.mean(inner > 0.005) < 0.05
    request = CompletionRequest(
        cloud=cloud, views=[other], view_cameras=[wrist.view()], camera=frame.view()
    )
    with_camera = complete(request, completer)  # the camera that took it, not the implied one
    mesh = trimesh.Trimesh(with_camera.mesh.vertices, with_camera.mesh.faces)
    assert shape_metrics(mesh, truth).chamfer_mm < 0.8 * scores[0]


def test_where_the_hand_felt_the_object_bounds_the_shape_unless_the_camera_saw_it_empty(
    completer, tmp_path
):
    path = tmp_path / "peach.obj"
    peach = trimesh.creation.icosphere(subdivisions=3, radius=0.035)
    peach.apply_translation([0.0, 0.0, 0.035])
    peach.export(path)
    cloud, camera, truth = seen_once(path)
    eye = np.array(camera.pose.position)
    away = np.array([-eye[0], -eye[1], 0.0]) / np.linalg.norm(eye[:2])
    side = np.cross([0.0, 0.0, 1.0], away)
    # six contacts on the far side no camera saw, on the true surface, normals outward
    normals = np.array([np.cos(a) * away + np.sin(a) * side for a in (-0.6, 0.0, 0.6)] * 2)
    normals[:3, 2], normals[3:, 2] = 0.3, -0.3
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    felt = [0.0, 0.0, 0.035] + 0.035 * normals
    # and one placed wrong: 3 cm in front of the ball, where the camera saw the table
    wrong = np.array([0.0, 0.0, 0.035]) - 0.065 * away
    contacts = [*zip(felt, normals, strict=True), (wrong, -away)]
    tactile = TactileReading(
        patches=[
            TactilePatch(sensor=f"pad/{i}", force=1.0, patch=PointCloud(points=[c], normals=[n]))
            for i, (c, n) in enumerate(contacts)
        ]
    )
    by_sight = complete(CompletionRequest(cloud=cloud, camera=camera), completer)
    by_touch = complete(CompletionRequest(cloud=cloud, camera=camera, tactile=tactile), completer)

    def depth_inside(result: CompletionResult, points: np.ndarray) -> np.ndarray:
        mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
        return trimesh.proximity.signed_distance(mesh, points)  # > 0 inside

    # the shape reaches every contact (less its 1 mm tolerance and the grid's rounding of the
    # hull's corners), which sight alone does not
    assert depth_inside(by_touch, felt).min() > -0.0025
    assert depth_inside(by_sight, felt).min() < -0.01
    assert depth_inside(by_touch, wrong[None])[0] < -0.01  # the wrong one bounds nothing
    assert by_touch.warnings == [
        "1 of 7 tactile contacts lie where the camera saw empty space: they pull the surface "
        "but do not bound it"
    ]
    for result in (by_sight, by_touch):
        assert result.watertight
    chamfers = [
        shape_metrics(trimesh.Trimesh(r.mesh.vertices, r.mesh.faces), truth).chamfer_mm
        for r in (by_sight, by_touch)
    ]
    assert chamfers[1] < chamfers[0]


def test_a_thin_walled_cups_far_rim_seen_through_its_opening_stays_in_the_completion(
    completer, tmp_path
):
    """Of a cup's far wall, 2 mm thick, the camera sees only the inner face, through the
    opening: the skin behind what was seen keeps the wall in a mesh of 3 mm cells."""
    path = tmp_path / "thin_cup.obj"
    trimesh.creation.annulus(0.038, 0.040, 0.066).export(path)
    result = completed(seen_once(path, yaw=0.0), completer)  # the camera looks along +x
    mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
    far_wall = [
        [0.039 * np.cos(a), 0.039 * np.sin(a), z] for a in (-0.5, 0, 0.5) for z in (0.045, 0.06)
    ]
    assert occupied(raycasting_scene(mesh), np.array(far_wall)).all()


def shaft_seen(length: float = 0.2, width: float = 0.01, height: float = 0.01) -> np.ndarray:
    """What a camera above the −y side sees of a bar lying along x: its top and near faces."""
    x, s = np.meshgrid(np.linspace(0, length, 81), np.linspace(0, 1, 5))
    top = np.column_stack([x.ravel(), (s.ravel() - 0.5) * width, np.full(x.size, height)])
    near = np.column_stack([x.ravel(), np.full(x.size, -width / 2), s.ravel() * height])
    return np.concatenate([top, near])


def test_a_contact_bounds_the_shape_near_it_not_across_the_whole_object():
    """A screwdriver's handle, felt 2 cm behind the seen shaft at one end: the shape reaches
    the contact, but no wedge of solid spans from it to the shaft's far end."""
    seen, contact = shaft_seen(), np.array([[0.02, 0.02, 0.01]])
    support = Support(seen, contact, InferenceConfig().touch_reach)
    behind_the_middle = np.array([[0.1, 0.008, 0.005]])
    assert support.distance(contact)[0] <= 1e-9
    assert support.distance(behind_the_middle)[0] > 0.002
    global_hull = convex_hull(np.concatenate([seen, contact]))
    assert global_hull.contains(behind_the_middle)[0]  # what a single hull would fill


def test_the_hands_skin_carves_the_shape_only_outside_the_hull_of_what_was_seen():
    """Hand points deep inside the seen hull (fingers that reached into a cup's filled-in
    opening) would cut slits of the hand's skin; outside it they bound the shape."""
    seen = shaft_seen(height=0.03)
    support = Support(seen, np.zeros((0, 3)), InferenceConfig().touch_reach)
    inside, outside = [0.1, 0.0, 0.015], [0.1, 0.012, 0.015]
    bounds = Bounds(support, [], np.array([inside, outside]), InferenceConfig())
    free = bounds.known_free(np.array([inside, outside]))
    assert free[0] <= 0 < free[1]


def test_the_household_split_is_a_rule_over_whole_families():
    test, train = household.names("test"), household.names("train")
    assert len(test) >= 15 and not set(test) & set(train)
    assert not {household.family(n) for n in test} & {household.family(n) for n in train}
    assert household.family("extra_large_clamp") == household.family("small_clamp") == "clamp"


def test_household_training_shapes_rest_on_the_table_in_their_natural_poses():
    poses = resting_poses(household.mesh(household.names("train")[1]))
    assert 2 <= len(poses) <= 3
    for mesh in poses:
        assert abs(mesh.bounds[0, 2]) < 1e-9 and mesh.is_watertight


def test_procedural_shapes_are_closed_solids_standing_on_the_table():
    rng = np.random.default_rng(1)
    for index in range(8):
        mesh = shape_mesh(random_shape(rng, index))
        assert mesh.is_watertight and mesh.volume > 0
        assert abs(mesh.bounds[0, 2]) < 0.006
        assert 0.03 < mesh.extents.max() < 0.32


@pytest.mark.slow(seconds=60)
def test_every_completion_of_held_out_objects_is_a_watertight_mesh(completer, tmp_path):
    for index, path in enumerate(held_out_objects(tmp_path)):
        cloud, camera, tactile, gripper, _ = observe(path, with_grasp=True)
        evidence = (
            {"camera": camera, "tactile": tactile, "free_space": [gripper] if gripper else []}
            if index % 2
            else {}  # the view alone, without its camera (the bottle's tests have it)
        )
        requests = [
            CompletionRequest(cloud=cloud, **evidence),
            CompletionRequest(cloud=cloud, method="convex_hull"),
            CompletionRequest(cloud=cloud, camera=camera, method="mirror"),
        ]
        for request in requests:
            result = complete(request, completer)
            mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
            assert result.watertight and mesh.is_watertight and mesh.volume > 0, path.name
            if request.method == "igr":
                assert result.warnings == [], f"{path.name}: {result.warnings}"
            assert len(result.cloud.points) == 3000


def test_the_latent_warm_starts_from_a_previous_completion(completer, bottle):
    (cloud, camera, _), first = bottle
    again = complete(
        CompletionRequest(
            cloud=cloud, camera=camera, latent_init=first.latent, offset_init=first.offset
        ),
        completer,
    )
    assert again.latent.shape == first.latent.shape
    assert np.linalg.norm(again.latent - first.latent) < np.linalg.norm(first.latent) + 1.0
    assert again.watertight


def test_bad_clouds_get_typed_errors_and_the_next_request_works(completer, tmp_path):
    few = PointCloud(points=np.random.default_rng(0).uniform(size=(10, 3)) * 0.05)
    with pytest.raises(InvalidRequest, match="needs 50"):
        complete(CompletionRequest(cloud=few), completer)
    huge = PointCloud(points=np.random.default_rng(0).uniform(size=(500, 3)) * 3.0)
    with pytest.raises(InvalidRequest, match="spans"):
        complete(CompletionRequest(cloud=huge), completer)
    with pytest.raises(ValidationError, match="finite"):
        PointCloud(points=np.full((100, 3), np.nan))
    flat = PointCloud(
        points=np.column_stack([np.random.default_rng(0).uniform(size=(100, 2)), np.zeros(100)])
        * 0.05
    )
    with pytest.raises(InvalidRequest, match="degenerate"):
        complete(CompletionRequest(cloud=flat, method="convex_hull"), completer)
    cloud, *_ = observe(held_out_objects(tmp_path)[2])
    no_normals = PointCloud(points=cloud.points)  # normals are estimated
    assert complete(CompletionRequest(cloud=no_normals), completer).watertight


def test_training_checkpoints_and_resumes(tmp_path):
    config = TrainConfig(
        steps=6, procedural=3, urdfs=1, household_copies=0, shapes_per_step=2, checkpoint_every=3
    )
    out = train(tmp_path / "work", tmp_path / "prior.pt", config)
    assert torch.load(tmp_path / "work" / "checkpoint.pt", weights_only=False)["step"] == 6
    longer = TrainConfig(
        steps=9, procedural=3, urdfs=1, household_copies=0, shapes_per_step=2, checkpoint_every=3
    )
    train(tmp_path / "work", out, longer)
    assert torch.load(tmp_path / "work" / "checkpoint.pt", weights_only=False)["step"] == 9
    Completer(out)  # the written weights load


@pytest.mark.slow(seconds=60)
def test_the_service_completes_over_zenoh(hub, endpoint, spawn, tmp_path):
    spawn("worker", "completion", "--connect", endpoint, "--data-dir", str(tmp_path))
    assert hub.reachable(keys.COMPLETION_COMPLETE, 60.0)
    few = CompletionRequest(cloud=PointCloud(points=np.zeros((5, 3))))
    with pytest.raises(InvalidRequest, match="needs 50"):
        hub.call(keys.COMPLETION_COMPLETE, few, 30.0)
    cloud, camera, *_ = observe(held_out_objects(tmp_path)[0])
    request = CompletionRequest(cloud=cloud, camera=camera)
    result = hub.call(keys.COMPLETION_COMPLETE, request, 60.0)
    assert result.watertight and result.method == "igr" and result.latent is not None
