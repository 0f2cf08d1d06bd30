#!/usr/bin/env python3
"""Run the ShapeGrasp authors' grasp planner (PyPI `pybullet-grasper` 0.0.2) on one mesh.

The peer that `bench/planner_vs_peer.py` measures this project's planner against. It needs
numpy < 2, so it lives in a virtual environment of its own, which this script makes:

    python3 bench/peer_planner.py --setup /tmp/peer            # once: venv + the peer's packages
    /tmp/peer/bin/python bench/peer_planner.py MESH robotiq|barrett [--procs 2] [--json OUT]

The peer sizes its process pool as cpu_count() − 2, which is none on a 2-core machine (it then
divides by zero); `--procs` sets the count it sees. Prints one line; `--json` also writes the
wall times, the candidate poses it generated, how many it simulated to the end, and its best
grasps (the hand's base pose at the start of the approach, position + quaternion xyzw, and q).
open3d needs the system library libusb-1.0-0.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import shutil
import subprocess
import sys
import tempfile
import time
import venv
from pathlib import Path

PEER_PACKAGES = [
    "numpy<2",
    "pybullet",
    "open3d",
    "scipy",
    "pyyaml",
    "scikit-learn",
    "matplotlib",
    "pybullet-grasper==0.0.2",
]


def setup(folder: Path) -> Path:
    """The peer's virtual environment at `folder`, made and filled when missing; its python."""
    python = folder / "bin" / "python"
    if not python.is_file():
        venv.create(folder, with_pip=True)
    probe = [str(python), "-c", "import pybullet_grasper"]
    if subprocess.run(probe, capture_output=True).returncode != 0:
        subprocess.run([str(python), "-m", "pip", "install", "-q", *PEER_PACKAGES], check=True)
    return python


def plan(mesh: Path, gripper: str, procs: int, top: int) -> dict:
    """The peer's plan of `mesh`, as the peer's own default configuration makes it."""
    multiprocessing.cpu_count = lambda: procs + 2  # the pool it starts is cpu_count() − 2

    import numpy as np
    import yaml
    from pybullet_grasper.grasp_generator import GraspGenerator

    shared = Path(sys.prefix) / "share" / "pybullet_grasper"
    config = yaml.safe_load((shared / "configs" / "default.yaml").read_text())
    config.update(gripper=gripper, debug=False)
    config["visualization"]["show_last"] = False
    scratch = Path(tempfile.mkdtemp(prefix="peer-"))
    try:
        (scratch / "objects").mkdir()
        (scratch / "urdf").mkdir()  # it writes the object's URDF beside `objects`
        (scratch / "config.yaml").write_text(yaml.safe_dump(config))
        copy = scratch / "objects" / "object.obj"
        shutil.copy(mesh, copy)
        started = time.perf_counter()
        generator = GraspGenerator(
            str(copy), init_position=[0, 0, 0], config_name=str(scratch / "config.yaml"), ros=False
        )
        prepared = time.perf_counter()
        found = generator.run()
        finished = time.perf_counter()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    qualities = np.asarray(found.qualities, dtype=float)
    return {
        "mesh": str(mesh.resolve()),
        "gripper": gripper,
        "procs": procs,
        "prepare_s": prepared - started,
        "simulate_s": finished - prepared,
        "total_s": finished - started,
        "candidates": len(generator.gripper_poses),
        "simulated_to_end": int(np.count_nonzero(qualities != -1)),
        "best": [
            {
                "position": [pose.position.x, pose.position.y, pose.position.z],
                "quaternion_xyzw": [
                    pose.orientation.x,
                    pose.orientation.y,
                    pose.orientation.z,
                    pose.orientation.w,
                ],
                "quality": float(quality),
            }
            for pose, quality in list(zip(found.poses, qualities, strict=False))[:top]
        ],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--setup", type=Path, metavar="VENV", help="make the peer's venv")
    parser.add_argument("mesh", type=Path, nargs="?")
    parser.add_argument("gripper", nargs="?", choices=["robotiq", "barrett"])
    parser.add_argument("--procs", type=int, default=2)
    parser.add_argument("--top", type=int, default=20, help="best grasps kept in --json")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.setup:
        print(setup(args.setup))
        return
    if args.mesh is None or args.gripper is None:
        parser.error("MESH and GRIPPER are needed, unless --setup")
    result = plan(args.mesh, args.gripper, args.procs, args.top)
    best = result["best"][0]["quality"] if result["best"] else float("nan")
    print(
        f"peer {args.mesh.name} {args.gripper}: {result['total_s']:.2f} s "
        f"({result['prepare_s']:.2f} s preparing), {result['candidates']} candidates, "
        f"{result['simulated_to_end']} simulated to the end, best q {best:.3f}"
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
