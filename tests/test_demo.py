"""`shapegrasp demo` as a new user runs it."""

import json
import subprocess
import sys

import pytest
import trimesh

from .conftest import free_port

pytestmark = pytest.mark.slow(seconds=22)  # every test here runs real service processes


def test_demo_runs_a_grasp_and_complete_loop_prints_the_table_and_exits_0(tmp_path):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "demo",
            "--port",
            str(free_port()),
            "--zenoh",
            f"tcp/127.0.0.1:{free_port()}",
            "--data-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    table = result.stdout.split("\n\n")[1].splitlines()
    assert table[0].split() == [
        "iter",
        "grasp",
        "CD",
        "mm",
        "HD",
        "mm",
        "JS",
        "F1",
        "plan",
        "s",
        "grasp",
        "s",
        "complete",
        "s",
        "total",
        "s",
    ]
    assert table[1].split()[:2] == ["0", "(view)"]
    assert len(table) >= 3
    assert "services stopped: clean" in result.stdout
    [folder] = [p for p in tmp_path.iterdir() if (p / "run.json").is_file()]
    run = json.loads((folder / "run.json").read_text())
    assert run["state"] == "succeeded"
    assert len(run["iterations"]) == len(table) - 2
    assert trimesh.load(run["iterations"][-1]["mesh"]).is_watertight
    assert f"artifacts: {folder}/" in result.stdout
    assert (folder / "snapshot.png").read_bytes().startswith(b"\x89PNG")  # from the viewer
