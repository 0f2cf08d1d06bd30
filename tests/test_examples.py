"""The examples the README shows run as shown, against real Zenoh sessions."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

from shapegrasp.platform import keys
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import PointCloud, ShapeUpdate, Source, TriangleMesh

from .conftest import wait_until

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_shape_subscriber_prints_each_shape_a_run_publishes(endpoint: str) -> None:
    box = TriangleMesh(
        vertices=np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.04, 0], [0, 0, 0.12]], float),
        faces=np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]),
    )
    update = ShapeUpdate(
        run_id="r1",
        iteration=0,
        sources=[Source.visual],
        mesh=box,
        cloud=PointCloud(points=box.vertices),
    )
    lines: list[str] = []
    with Node(NetworkConfig(listen=[endpoint])) as node:
        example = subprocess.Popen(
            [sys.executable, str(EXAMPLES / "subscribe_shapes.py"), "--connect", endpoint],
            stdout=subprocess.PIPE,
            text=True,
        )
        reader = threading.Thread(target=lambda: lines.extend(example.stdout), daemon=True)
        reader.start()
        try:

            def printed() -> bool:
                node.publish(keys.RUN_SHAPE, update, run_id="r1")
                return bool(lines)

            wait_until(printed, 60, "the example to print a shape")
        finally:
            example.terminate()
            example.wait(10)
    assert lines[0].startswith("shapegrasp/runs/r1/shape: O_0 from ['visual'], 4 faces")
