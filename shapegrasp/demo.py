"""`shapegrasp demo`: the services on this host, one object seen and segmented over Zenoh.

It starts the cluster as `up` does, sets a bundled object (pybullet_data's mug) on the
simulated table, captures the table camera through the robot bridge, segments the frame
through the perception service, writes the artifacts under `runs/demo-<time>/`, prints
what each stage did, and stops every process. The grasp-and-complete loop joins it as the
orchestrator's run loop lands.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import open3d as o3d
import pybullet_data
from PIL import Image

from shapegrasp import keys
from shapegrasp.runtime import SERVICES
from shapegrasp.schemas import (
    CaptureRequest,
    PointCloud,
    RGBDFrame,
    SceneReady,
    SceneRequest,
    SegmentRequest,
    SegmentResult,
)
from shapegrasp.supervisor import Cluster, running
from shapegrasp.transport import Node

DEMO_OBJECT = Path(pybullet_data.getDataPath()) / "objects" / "mug.obj"
START_TIMEOUT_S = 60.0


def write_cloud(cloud: PointCloud, path: Path) -> None:
    points = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    if cloud.normals is not None:
        points.normals = o3d.utility.Vector3dVector(cloud.normals)
    o3d.io.write_point_cloud(str(path), points)


def write_depth_png(depth: np.ndarray, path: Path) -> None:
    """Depth as an 8-bit image: near is bright, no return is black."""
    valid = np.isfinite(depth)
    near, far = np.percentile(depth[valid], [1, 99])
    scaled = np.where(valid, 1.0 - (np.clip(depth, near, far) - near) / (far - near), 0.0)
    Image.fromarray((scaled * 255).astype(np.uint8)).save(path)


def wait_for_services(node: Node, timeout: float) -> float:
    start = time.monotonic()
    while {service for service, _ in node.members(timeout=0.5)} != set(SERVICES):
        if time.monotonic() - start > timeout:
            missing = set(SERVICES) - {s for s, _ in node.members()}
            raise SystemExit(f"shapegrasp demo: {sorted(missing)} did not start in {timeout:g} s")
        time.sleep(0.2)
    return time.monotonic() - start


def run_demo(cluster: Cluster) -> int:
    out = cluster.data_dir / time.strftime("demo-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    rows: list[tuple[str, float, str]] = []
    with running(cluster) as (node, codes):
        started = wait_for_services(node, START_TIMEOUT_S)
        rows.append(("start 5 services + API", started, f"{len(cluster.children)} processes"))

        start = time.perf_counter()
        scene = node.request(
            keys.robot("sim", "scene"), SceneRequest(object=str(DEMO_OBJECT), yaw=0.5),
            SceneReady, timeout=30.0,
        )  # fmt: skip
        size = " × ".join(f"{e * 100:.1f}" for e in scene.extents)
        rows.append(("robot: object on the table", time.perf_counter() - start, f"{size} cm"))

        start = time.perf_counter()
        frame = node.request(keys.robot("sim", "capture"), CaptureRequest(), RGBDFrame, 30.0)
        measured = int(np.isfinite(frame.depth).sum())
        rows.append(
            (
                "robot: table camera",
                time.perf_counter() - start,
                f"{frame.intrinsics.width}×{frame.intrinsics.height}, {measured} depth px",
            )
        )

        start = time.perf_counter()
        found = node.request(
            keys.PERCEPTION_SEGMENT, SegmentRequest(frame=frame), SegmentResult, timeout=30.0
        )
        rows.append(("perception: segment", time.perf_counter() - start,
                     f"{len(found.cloud.points)} points, {len(found.free_space.cloud.points)} "
                     "free-space points"))  # fmt: skip

        Image.fromarray(frame.color).save(out / "color.png")
        write_depth_png(frame.depth, out / "depth.png")
        write_cloud(found.cloud, out / "object_cloud.ply")
        write_cloud(found.free_space.cloud, out / "camera_free_space.ply")
    stopped = all(code == 0 for code in codes.values())
    rows.append(("stop every process", 0.0, "clean" if stopped else f"exit codes {codes}"))

    width = max(len(stage) for stage, _, _ in rows)
    print(f"\n{'stage':{width}s}  {'time s':>7s}  result")
    for stage, seconds, result in rows:
        print(f"{stage:{width}s}  {seconds:7.2f}  {result}")
    print(f"\nartifacts: {out}/ (color.png, depth.png, object_cloud.ply, camera_free_space.ply)")
    return 0 if stopped else 1
