"""The 3D scene of every run in a viser server: one group per run and iteration.

Each shape update adds `/runs/{run}/iteration_{r}` with the completed mesh, its cloud, the
camera's view, the tactile patches, the gripper's free space, the top planned grasps and the
executed one (all in the run's canonical frame). A run picker and an iteration slider show one
iteration of one run at a time, with its metrics beside it; in a run with several objects,
the latest mesh of every other object so far stands beside it (each completed where the view
that fixed its frame saw it).
"""

from __future__ import annotations

import threading

import numpy as np
import viser

from shapegrasp.schemas import PointCloud, Pose, ShapeUpdate

COLOURS = {
    "mesh": (90, 160, 230),
    "cloud": (200, 200, 200),
    "camera": (40, 200, 120),
    "tactile": (240, 60, 60),
    "free_space": (250, 190, 40),
}
CAMERA_POSITION = (0.32, -0.32, 0.28)
CAMERA_TARGET = (0.0, 0.0, 0.06)
"""the first view: the table's centre from the front right, as the table camera sees it"""
POINT_SIZE = {"cloud": 0.002, "camera": 0.003, "tactile": 0.003, "free_space": 0.002}


def _wxyz(pose: Pose) -> tuple[float, float, float, float]:
    x, y, z, w = pose.orientation
    return (w, x, y, z)


class RunScenes:
    """What the viewer shows, updated from any thread."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        self.iterations: dict[str, list[str]] = {}
        """run id → the names of its iteration groups, in arrival order"""
        self.metrics: dict[str, str] = {}
        self.object_of: dict[str, int] = {}
        """each iteration group's object id"""
        self._handles: dict[str, list] = {}
        self._lock = threading.Lock()
        server.initial_camera.position = CAMERA_POSITION
        server.initial_camera.look_at = CAMERA_TARGET
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.scene.add_grid("/table", width=0.6, height=0.6, cell_size=0.05)
        self.run_picker = server.gui.add_dropdown("run", ("(none yet)",))
        self.slider = server.gui.add_slider("iteration", 0, 1, 1, 0)
        self.text = server.gui.add_markdown("Waiting for the first shape update.")
        self.run_picker.on_update(lambda _: self._show_selected())
        self.slider.on_update(lambda _: self._show_selected())

    def nodes(self) -> list[str]:
        with self._lock:
            return sorted(name for handles in self._handles.values() for name, _ in handles)

    def show(self, update: ShapeUpdate) -> None:
        """Add the update's iteration and bring it into view."""
        group = f"/runs/{update.run_id}/iteration_{update.iteration}"
        if update.restart:
            group += "_restart"
        scene = self.server.scene
        handles = [
            (
                f"{group}/mesh",
                scene.add_mesh_simple(
                    f"{group}/mesh",
                    update.mesh.vertices.astype(np.float32),
                    update.mesh.faces.astype(np.uint32),
                    color=COLOURS["mesh"],
                    opacity=0.85,
                ),
            )
        ]
        clouds: dict[str, PointCloud | None] = {
            "cloud": update.cloud,
            "camera": update.camera_cloud,
            "tactile": update.tactile,
            "free_space": update.free_space,
        }
        for kind, cloud in clouds.items():
            if cloud is not None and len(cloud.points):
                name = f"{group}/{kind}"
                handles.append(
                    (
                        name,
                        scene.add_point_cloud(
                            name,
                            cloud.points.astype(np.float32),
                            COLOURS[kind],
                            point_size=POINT_SIZE[kind],
                        ),
                    )
                )
        for k, pose in enumerate(update.grasps):
            name = f"{group}/grasps/{k}"
            handles.append(
                (
                    name,
                    scene.add_frame(
                        name,
                        axes_length=0.03,
                        axes_radius=0.001,
                        wxyz=_wxyz(pose),
                        position=pose.position,
                    ),
                )
            )
        if update.executed is not None:
            name = f"{group}/executed"
            handles.append(
                (
                    name,
                    scene.add_frame(
                        name,
                        axes_length=0.08,
                        axes_radius=0.003,
                        wxyz=_wxyz(update.executed),
                        position=update.executed.position,
                    ),
                )
            )
        with self._lock:
            self._handles[group] = handles
            self.object_of[group] = update.object_id
            self.iterations.setdefault(update.run_id, []).append(group)
            self.metrics[group] = _describe(update)
        self.run_picker.options = tuple(self.iterations)
        self.run_picker.value = update.run_id
        self.slider.max = max(1, len(self.iterations[update.run_id]) - 1)
        self.slider.value = len(self.iterations[update.run_id]) - 1
        self._show_selected()

    def _show_selected(self) -> None:
        with self._lock:
            groups = self.iterations.get(self.run_picker.value, [])
            index = min(int(self.slider.value), len(groups) - 1)
            chosen = groups[index] if groups else None
            latest = {self.object_of[g]: g for g in groups[: index + 1]}
            beside = {g for o, g in latest.items() if chosen and o != self.object_of[chosen]}
            for group, handles in self._handles.items():
                for name, handle in handles:
                    handle.visible = group == chosen or (group in beside and name.endswith("/mesh"))
            if chosen is not None:
                self.text.content = self.metrics[chosen]


def _describe(update: ShapeUpdate) -> str:
    lines = [
        f"**run {update.run_id}, object {update.object_id}, O_{update.iteration}**"
        + (" (restart)" * update.restart),
        f"sources: {', '.join(update.sources)}",
        *([f"camera: {update.depth.value} depth"] if update.depth else []),
    ]
    if update.metrics is not None:
        m = update.metrics
        lines.append(
            f"CD {m.chamfer_mm:.1f} mm · HD {m.hausdorff_mm:.1f} mm · "
            f"JS {m.jaccard:.3f} · F1 {m.f1:.3f}"
        )
    return "\n\n".join(lines)
