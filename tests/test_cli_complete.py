"""`shapegrasp complete` on a cloud and the camera that saw it, as a run saves them."""

from __future__ import annotations

import json

import pytest
import trimesh

from shapegrasp.app.cli import main
from shapegrasp.geometry.camera_file import write_camera
from shapegrasp.geometry.files import write_cloud
from shapegrasp.schemas import PointCloud
from shapegrasp.services.perception.segment import segment


@pytest.fixture(scope="module")
def partial(box_view, tmp_path_factory):
    """(partial.ply, camera.json) of a box seen by the simulated table camera."""
    folder = tmp_path_factory.mktemp("partial")
    seen = segment(box_view)
    cloud = write_cloud(
        PointCloud(points=seen.points, normals=seen.normals), folder / "partial.ply"
    )
    return cloud, write_camera(box_view.view(), folder / "camera.json")


@pytest.mark.parametrize("method", ["igr", "convex_hull"])
def test_complete_with_the_camera_writes_a_watertight_mesh_and_its_json(
    partial, tmp_path, capsys, method
):
    cloud, camera = partial
    out, summary = tmp_path / "mesh.obj", tmp_path / "complete.json"
    argv = [
        "complete",
        "--cloud",
        str(cloud),
        "--camera",
        str(camera),
        "--method",
        method,
        "--out",
        str(out),
        "--json",
        str(summary),
    ]
    assert main(argv) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    result = json.loads(summary.read_text())
    assert result["mesh"] == str(out) and result["method"] == method and result["watertight"]
    assert result["timing"]["total_s"] > 0
    assert trimesh.load(out).is_watertight


def test_complete_with_a_bad_camera_file_says_why_and_exits_2(partial, tmp_path, capsys):
    cloud, _ = partial
    camera = tmp_path / "camera.json"
    camera.write_text(
        json.dumps(
            {
                "eye": [0.5, 0, 0.3],
                "target": [0.5, 0, 0.3],
                "fov_deg": 42,
                "width": 640,
                "height": 480,
            }
        )
    )
    argv = [
        "complete",
        "--cloud",
        str(cloud),
        "--camera",
        str(camera),
        "--out",
        str(tmp_path / "mesh.obj"),
    ]
    assert main(argv) == 2
    error = capsys.readouterr().err
    assert "invalid_request" in error and "eye and target are the same point" in error
    assert not (tmp_path / "mesh.obj").exists()
    assert main([*argv[:3], "--camera", str(tmp_path / "nope.json"), *argv[5:]]) == 2
    assert "does not exist" in capsys.readouterr().err
