"""`shapegrasp demo` as a new user runs it, and the robot bridge it talks to."""

import subprocess
import sys

import numpy as np
import pytest

from shapegrasp import keys
from shapegrasp.errors import Conflict, InvalidRequest
from shapegrasp.schemas import CaptureRequest, RGBDFrame, SceneReady, SceneRequest
from shapegrasp.services.perception.deproject import deproject

from .conftest import free_port


def test_demo_sees_and_segments_an_object_writes_artifacts_and_exits_0(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "shapegrasp", "demo", "--port", str(free_port()),
         "--zenoh", f"tcp/127.0.0.1:{free_port()}", "--data-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    assert "perception: segment" in result.stdout
    last_row = result.stdout.split("\n\nartifacts")[0].splitlines()[-1]
    assert last_row.split() == ["stop", "every", "process", "0.00", "clean"]
    [run] = tmp_path.glob("demo-*")
    names = {p.name for p in run.iterdir()}
    assert names == {"color.png", "depth.png", "object_cloud.ply", "camera_free_space.ply"}


def test_robot_bridge_refuses_bad_scenes_and_keeps_serving(hub, endpoint, spawn, tmp_path):
    spawn("worker", "robot_bridge", "--connect", endpoint, "--data-dir", str(tmp_path))
    assert hub.wait_for(keys.robot("sim", "capture"), 30.0)
    with pytest.raises(Conflict, match="no scene yet"):
        hub.request(keys.robot("sim", "capture"), CaptureRequest(), RGBDFrame, 10.0)
    (tmp_path / "broken.obj").write_text("this is not a mesh\n")
    for path, words in ((tmp_path / "none.obj", "does not exist"),
                        (tmp_path / "broken.obj", "holds no triangles"),
                        (tmp_path / "notes.txt", "is not a mesh")):  # fmt: skip
        with pytest.raises(InvalidRequest, match=words):
            hub.request(keys.robot("sim", "scene"), SceneRequest(object=str(path)), SceneReady, 10)
    (tmp_path / "box.obj").write_text(
        "v 0 0 0\nv .05 0 0\nv .05 .05 0\nv 0 .05 0\nv 0 0 .05\nv .05 0 .05\nv .05 .05 .05\n"
        "v 0 .05 .05\nf 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\n"
        "f 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n"
    )
    ready = hub.request(
        keys.robot("sim", "scene"), SceneRequest(object=str(tmp_path / "box.obj")), SceneReady, 10
    )
    assert ready.extents == pytest.approx((0.05, 0.05, 0.05))
    frame = hub.request(keys.robot("sim", "capture"), CaptureRequest(), RGBDFrame, 10.0)
    world = deproject(frame.depth, frame.intrinsics, frame.camera_pose)
    on_box = world[..., 2] > 0.005
    # The box's visible faces lie 0.60 m from its top centre, less half its size.
    assert 0.55 < float(np.median(frame.depth[on_box])) < 0.61
