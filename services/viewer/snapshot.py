"""A still picture of a run's final shape and grasp, for its artifacts (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from shapegrasp.schemas import ShapeUpdate

MAX_FACES = 6000


def snapshot(update: ShapeUpdate, path: Path) -> Path:
    """The completed mesh, the tactile patches and the executed grasp's axes, from two sides."""
    vertices, faces = update.mesh.vertices, update.mesh.faces
    if len(faces) > MAX_FACES:
        faces = faces[:: len(faces) // MAX_FACES + 1]
    figure = Figure(figsize=(9, 4.5))
    for k, azimuth in enumerate((-60, 30)):
        ax = figure.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_trisurf(
            *vertices.T, triangles=faces, color=(0.35, 0.63, 0.9), alpha=0.6, linewidth=0
        )
        if update.tactile is not None:
            ax.scatter(*update.tactile.points.T, s=2, c="red")
        if update.executed is not None:
            frame = update.executed.matrix()
            for axis, colour in zip(range(3), ("r", "g", "b"), strict=True):
                tip = frame[:3, 3] + 0.06 * frame[:3, axis]
                ax.plot(*np.stack([frame[:3, 3], tip]).T, color=colour, linewidth=2)
        centre, half = vertices.mean(axis=0), np.ptp(vertices, axis=0).max() * 0.75
        ax.set(
            xlim=(centre[0] - half, centre[0] + half),
            ylim=(centre[1] - half, centre[1] + half),
            zlim=(max(0.0, centre[2] - half), centre[2] + half),
        )
        ax.view_init(elev=25, azim=azimuth)
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(f"O_{update.iteration}, azimuth {azimuth}°", fontsize=9)
    figure.suptitle(f"run {update.run_id}: {', '.join(update.sources)}", fontsize=10)
    figure.savefig(path, dpi=100)
    return path
