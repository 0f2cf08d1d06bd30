"""Write the bundled objects (shapegrasp/assets/objects/): YCB-sized household shapes made
from the procedural shapes of the completion service, watertight, z up, metres.

    .venv/bin/python bench/make_objects.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapegrasp.services.completion.shapes import handle, revolved, union
from shapegrasp.services.completion.surface import extract

OUT = Path(__file__).resolve().parents[1] / "shapegrasp" / "assets" / "objects"
PITCH = 0.003

BOTTLE = np.array(
    [
        [0.0, 0.0],
        [0.027, 0.0],
        [0.029, 0.01],
        [0.029, 0.13],
        [0.013, 0.165],
        [0.013, 0.19],
        [0.0, 0.19],
    ]
)
"""radius, height profile of a shampoo-sized bottle (5.8 × 19 cm)"""
MUG = np.array(
    [
        [0.0, 0.0],
        [0.038, 0.0],
        [0.041, 0.095],
        [0.034, 0.095],
        [0.032, 0.006],
        [0.0, 0.006],
    ]
)
"""a mug's cup (8 × 9.5 cm), with a handle added"""


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    shapes = {
        "bottle": (revolved(BOTTLE), 0.05, 0.20),
        "mug": (union(revolved(MUG), handle(0.0395, 0.05, 0.028, 0.007)), 0.08, 0.10),
    }
    for name, (sdf, half, height) in shapes.items():
        mesh = extract(sdf, [-half, -half, -0.005], [half, half, height], PITCH)
        mesh.apply_translation([0.0, 0.0, -mesh.bounds[0, 2]])
        assert mesh.is_watertight, name
        mesh.export(OUT / f"{name}.obj")
        print(f"wrote {OUT / name}.obj: {np.round(mesh.extents, 3)} m, {len(mesh.faces)} faces")


if __name__ == "__main__":
    main()
