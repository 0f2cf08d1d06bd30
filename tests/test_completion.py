"""Shape completion: the shipped prior, the baselines, the metrics, training, the service."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import pytest
import torch
import trimesh
from pydantic import ValidationError

from shapegrasp import keys
from shapegrasp.errors import InvalidRequest
from shapegrasp.schemas import (
    CaptureRequest,
    CompletionRequest,
    CompletionResult,
    Empty,
    FreeSpace,
    PointCloud,
    SceneRequest,
)
from shapegrasp.services.completion.complete import complete
from shapegrasp.services.completion.dataset import shape_mesh, upright_mesh, urdf_mesh
from shapegrasp.services.completion.infer import Completer
from shapegrasp.services.completion.shapes import random_shape
from shapegrasp.services.completion.train import TrainConfig, train
from shapegrasp.services.perception.free_space import camera_free_space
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
    """(cloud, camera free space, tactile, gripper free space, true mesh) of one view."""
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), yaw=0.7))
        frame = robot.capture(CaptureRequest())
        seen = segment(frame)
        camera = FreeSpace(
            source="camera", cloud=PointCloud(points=camera_free_space(frame, seen.points))
        )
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


def test_procedural_shapes_are_closed_solids_standing_on_the_table():
    rng = np.random.default_rng(1)
    for index in range(8):
        mesh = shape_mesh(random_shape(rng, index))
        assert mesh.is_watertight and mesh.volume > 0
        assert abs(mesh.bounds[0, 2]) < 0.006
        assert 0.03 < mesh.extents.max() < 0.32


def test_every_completion_of_held_out_objects_is_a_watertight_mesh(completer, tmp_path):
    for path in held_out_objects(tmp_path):
        cloud, camera, tactile, gripper, _ = observe(path, with_grasp=True)
        requests = [
            CompletionRequest(cloud=cloud),
            CompletionRequest(cloud=cloud, free_space=[camera]),
            CompletionRequest(
                cloud=cloud, tactile=tactile, free_space=[camera] + ([gripper] if gripper else [])
            ),
            CompletionRequest(cloud=cloud, method="convex_hull"),
            CompletionRequest(cloud=cloud, free_space=[camera], method="mirror"),
        ]
        for request in requests:
            result = complete(request, completer)
            mesh = trimesh.Trimesh(result.mesh.vertices, result.mesh.faces)
            assert result.watertight and mesh.is_watertight and mesh.volume > 0, path.name
            assert len(result.cloud.points) == 3000


def test_the_latent_warm_starts_from_a_previous_completion(completer, tmp_path):
    cloud, camera, *_ = observe(held_out_objects(tmp_path)[0])
    first = complete(CompletionRequest(cloud=cloud, free_space=[camera]), completer)
    again = complete(
        CompletionRequest(cloud=cloud, free_space=[camera], latent_init=first.latent,
                          offset_init=first.offset), completer,
    )  # fmt: skip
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
    flat = PointCloud(points=np.column_stack([np.random.default_rng(0).uniform(size=(100, 2)),
                                              np.zeros(100)]) * 0.05)  # fmt: skip
    with pytest.raises(InvalidRequest, match="degenerate"):
        complete(CompletionRequest(cloud=flat, method="convex_hull"), completer)
    cloud, *_ = observe(held_out_objects(tmp_path)[2])
    no_normals = PointCloud(points=cloud.points)  # normals are estimated
    assert complete(CompletionRequest(cloud=no_normals), completer).watertight


def test_training_checkpoints_and_resumes(tmp_path):
    config = TrainConfig(steps=6, procedural=3, urdfs=1, shapes_per_step=2, checkpoint_every=3)
    out = train(tmp_path / "work", tmp_path / "prior.pt", config)
    assert torch.load(tmp_path / "work" / "checkpoint.pt", weights_only=False)["step"] == 6
    longer = TrainConfig(steps=9, procedural=3, urdfs=1, shapes_per_step=2, checkpoint_every=3)
    train(tmp_path / "work", out, longer)
    assert torch.load(tmp_path / "work" / "checkpoint.pt", weights_only=False)["step"] == 9
    Completer(out)  # the written weights load


def test_the_service_completes_over_zenoh(hub, endpoint, spawn, tmp_path):
    spawn("worker", "completion", "--connect", endpoint, "--data-dir", str(tmp_path))
    assert hub.wait_for(keys.COMPLETION_COMPLETE, 60.0)
    few = CompletionRequest(cloud=PointCloud(points=np.zeros((5, 3))))
    with pytest.raises(InvalidRequest, match="needs 50"):
        hub.request(keys.COMPLETION_COMPLETE, few, CompletionResult, 30.0)
    cloud, camera, *_ = observe(held_out_objects(tmp_path)[0])
    request = CompletionRequest(cloud=cloud, free_space=[camera])
    result = hub.request(keys.COMPLETION_COMPLETE, request, CompletionResult, 60.0)
    assert result.watertight and result.method == "igr" and result.latent is not None
