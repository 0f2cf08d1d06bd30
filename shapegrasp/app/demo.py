"""`shapegrasp demo` and `shapegrasp run`: the services on this host, one run over REST.

The demo starts the cluster as `up` does, runs one grasp-and-complete run on a bundled
object with the Robotiq 2F-85, prints the table of iterations, says where the artifacts
are, and stops every process.
"""

from __future__ import annotations

import time
from pathlib import Path

from shapegrasp import ASSETS
from shapegrasp.app.client import follow, iteration_table
from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services
from shapegrasp.schemas import RunRequest, RunState, RunStatus, Source

DEMO_OBJECT = ASSETS / "objects" / "bottle.obj"
START_TIMEOUT_S = 90.0
VIEWER_WAIT_S = 15.0


def demo_request() -> RunRequest:
    return RunRequest(
        object=str(DEMO_OBJECT),
        gripper="robotiq_2f85",
        max_iters=5,
        sources=[
            Source.visual,
            Source.camera_free_space,
            Source.gripper_free_space,
            Source.tactile,
        ],
        seed=0,
        object_yaw=0.5,
    )


def local_run(
    cluster: Cluster,
    request: RunRequest,
    progress: bool = True,
) -> tuple[RunStatus, dict[str, int], float]:
    """Start the cluster, follow one run through its API, stop the cluster.

    Returns the run's final status, the exit code of every process and the start-up time.
    """
    began = time.monotonic()
    with running(cluster) as (node, codes):  # its fork server imports every service first
        wait_for_services(node, cluster.announced(), START_TIMEOUT_S)
        started = time.monotonic() - began
        api = f"http://{cluster.api_host}:{cluster.api_port}"
        if progress:
            print(
                f"{len(cluster.children)} processes up in {started:.1f} s; API at {api}, 3D view "
                f"at http://127.0.0.1:{cluster.viewer_port}"
            )
        status = follow(api, request, progress)
        recording = cluster.data_dir / status.run_id / "recording.viser"
        deadline = time.monotonic() + VIEWER_WAIT_S
        while not recording.is_file() and time.monotonic() < deadline:
            time.sleep(0.1)  # the viewer writes the snapshot and the recording as the run ends
    return status, codes, started


def report(status: RunStatus, codes: dict[str, int], folder: Path) -> bool:
    """Print the iteration table and where the files are; True when all went well."""
    (folder / "run.json").write_text(status.model_dump_json(indent=2) + "\n")
    print()
    print(iteration_table(status))
    success = "held" if status.success else "not held"
    print(f"\nrun {status.run_id}: {status.state.value}, {success}, {status.timing.total_s:.1f} s")
    if status.error:
        print(f"error: {status.error}")
    stopped = all(code == 0 for code in codes.values())
    print(f"services stopped: {'clean' if stopped else codes}")
    print(
        f"artifacts: {folder}/ (meshes OBJ, clouds PLY, run.json, snapshot.png, "
        "recording.viser, run.mcap)"
    )
    print(f"service logs: {folder.parent / 'logs'}/")
    return stopped and status.state is RunState.succeeded


def run_demo(cluster: Cluster) -> int:
    started = time.perf_counter()
    status, codes, _ = local_run(cluster, demo_request())
    ok = report(status, codes, cluster.data_dir.resolve() / status.run_id)
    print(f"demo took {time.perf_counter() - started:.0f} s")
    return 0 if ok else 1
