"""`shapegrasp demo` as a new user runs it."""

import subprocess
import sys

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
