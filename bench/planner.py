"""Planner throughput with one and with two worker processes on the same meshes.

    .venv/bin/python bench/planner.py [--samples 100] [--gripper robotiq_2f85] [--repeats 3]

Each row plans one mesh through the real path (`shapegrasp plan`: worker processes, Zenoh,
leases) and prints the wall time, candidates simulated per second, and the two-worker
speed-up against the one-worker run just before it. One- and two-worker runs alternate
`--repeats` times per mesh, and the last lines give each mesh's median speed-up: this
machine is shared, and a single pair is noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import trimesh

from shapegrasp.services.completion.dataset import shape_mesh
from shapegrasp.services.completion.shapes import random_shape


def meshes(folder: Path) -> dict[str, Path]:
    box = trimesh.creation.box((0.05, 0.06, 0.10))
    can = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48)
    for mesh in (box, can):
        mesh.apply_translation([0, 0, -mesh.bounds[0, 2]])
    rng = np.random.default_rng(3)
    bottle = shape_mesh(
        next(s for s in (random_shape(rng) for _ in range(100)) if s.name.startswith("bottle"))
    )
    out = {}
    for name, mesh in (("box 5×6×10 cm", box), ("can r3.3×12 cm", can), ("bottle", bottle)):
        out[name] = folder / f"{name.split()[0]}.obj"
        mesh.export(out[name])
    return out


def plan(path: Path, workers: int, samples: int, gripper: str, folder: Path) -> dict:
    result = folder / f"{path.stem}-{workers}.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "shapegrasp",
            "plan",
            str(path),
            "--gripper",
            gripper,
            "--workers",
            str(workers),
            "--samples",
            str(samples),
            "--json",
            str(result),
        ],
        check=True,
        capture_output=True,
    )
    return json.loads(result.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--gripper", default="robotiq_2f85")
    parser.add_argument("--repeats", type=int, default=3, help="1-then-2-worker pairs per mesh")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    folder = Path(tempfile.mkdtemp(prefix="bench-planner-"))
    print(
        f"{'mesh':<16}{'workers':>8}{'total s':>9}{'simulated':>10}{'per s':>8}"
        f"{'speed-up':>10}{'best q':>8}"
    )
    medians = {}
    for name, path in meshes(folder).items():
        speedups = []
        for _ in range(args.repeats):
            rates = {}
            for workers in (1, 2):
                result = plan(path, workers, args.samples, args.gripper, folder)
                total, simulated = result["timing"]["total_s"], result["candidates_simulated"]
                rates[workers] = simulated / total
                best = result["grasps"][0]["quality"] if result["grasps"] else 0.0
                if workers == 2:
                    speedups.append(rates[2] / rates[1])
                ratio = f"{speedups[-1]:.2f}×" if workers == 2 else ""
                print(
                    f"{name:<16}{workers:>8}{total:>9.1f}{simulated:>10}"
                    f"{rates[workers]:>8.2f}{ratio:>10}{best:>8.1f}",
                    flush=True,
                )
        medians[name] = statistics.median(speedups)
    print("\nmedian two-worker speed-up over", args.repeats, "interleaved pairs:")
    for name, speedup in medians.items():
        print(f"  {name:<16}{speedup:.2f}×")


if __name__ == "__main__":
    main()
