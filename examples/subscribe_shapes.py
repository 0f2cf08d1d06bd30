"""Print every shape a run completes, from any process that reaches the cluster's Zenoh network.

python examples/subscribe_shapes.py [--connect tcp/127.0.0.1:7447]
"""

import argparse
import threading

from shapegrasp.platform import keys
from shapegrasp.platform.transport import DEFAULT_ENDPOINT, NetworkConfig, Node
from shapegrasp.schemas import ShapeUpdate


def show(update: ShapeUpdate, key: str) -> None:
    size = update.mesh.vertices.max(axis=0) - update.mesh.vertices.min(axis=0)
    metrics = f", CD {update.metrics.chamfer_mm:.1f} mm" if update.metrics else ""
    print(
        f"{key}: O_{update.iteration} from {[s.value for s in update.sources]}, "
        f"{len(update.mesh.faces)} faces, {size.round(3)} m{metrics}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", default=DEFAULT_ENDPOINT)
    with Node(NetworkConfig(connect=[parser.parse_args().connect])) as node:
        node.subscribe(keys.RUN_SHAPE, show)  # every run: shapegrasp/runs/*/shape
        threading.Event().wait()  # until Ctrl-C


if __name__ == "__main__":
    main()
