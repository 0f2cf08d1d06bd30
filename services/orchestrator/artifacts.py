"""The files of one run, named in one place.

Each view of the object (`00`, or `restart_02` when the run saw it anew before attempt 2; with
several objects, `object2_00` and so on for each) has
its camera cloud, camera (`camera_TAG.json`) and, in simulation, the true mesh; each
completion its mesh (`mesh_TAG.obj`) and sampled cloud; each attempt the hand's free space
and, when used, the wrist view. All in the run's folder, in the canonical frame; beside them
the run's ROS 2 messages, in the world frame (`run.mcap`, `run-1.mcap` for a first resumption).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from shapegrasp.geometry.camera_file import write_camera
from shapegrasp.geometry.files import write_cloud, write_mesh
from shapegrasp.ros2.recording import unfinished
from shapegrasp.schemas import CameraView, PointCloud, TriangleMesh


def view_tag(iteration: int, restart: bool = False, object_id: int | None = None) -> str:
    """`02`, or `restart_03` for a view taken anew before attempt 3; `object2_02` and so on
    for one of several objects."""
    tag = f"restart_{iteration + 1:02d}" if restart else f"{iteration:02d}"
    return tag if object_id is None else f"object{object_id}_{tag}"


@dataclass(frozen=True)
class Artifacts:
    folder: Path

    def mesh(self, tag: str) -> Path:
        return self.folder / f"mesh_{tag}.obj"

    def mesh_cloud(self, tag: str) -> Path:
        return self.folder / f"mesh_{tag}_cloud.ply"

    def write_view(
        self, tag: str, cloud: PointCloud, camera: CameraView, truth: TriangleMesh | None
    ) -> None:
        if truth is not None:
            write_mesh(truth, self.folder / f"ground_truth_{tag}.obj")
        write_cloud(cloud, self.folder / f"camera_cloud_{tag}.ply")
        write_camera(camera, self.folder / f"camera_{tag}.json")

    def write_shape(self, tag: str, mesh: TriangleMesh, cloud: PointCloud) -> None:
        write_mesh(mesh, self.mesh(tag))
        write_cloud(cloud, self.mesh_cloud(tag))

    def recording(self, part: int = 0) -> Path:
        """The MCAP file of one orchestrator's part of the run (0: the first)."""
        return self.folder / ("run.mcap" if part == 0 else f"run-{part}.mcap")

    def new_recording(self) -> Path:
        """The first recording part neither written nor being written."""
        part = 0
        while self.recording(part).exists() or unfinished(self.recording(part)).exists():
            part += 1
        return self.recording(part)

    def last_recording(self) -> tuple[Path | None, bool]:
        """The last finished recording part, and whether a later one is still being written."""
        part, finished = 0, None
        while self.recording(part).exists() or unfinished(self.recording(part)).exists():
            if self.recording(part).exists():
                finished = self.recording(part)
            part += 1
        writing = part > 0 and not self.recording(part - 1).exists()
        return finished, writing

    def write_gripper_free_space(self, r: int, cloud: PointCloud) -> None:
        write_cloud(cloud, self.folder / f"gripper_free_space_{r:02d}.ply")

    def write_wrist_view(self, r: int, cloud: PointCloud) -> None:
        write_cloud(cloud, self.folder / f"wrist_cloud_{r:02d}.ply")

    def write_far_side_view(self, r: int, cloud: PointCloud) -> None:
        write_cloud(cloud, self.folder / f"far_side_cloud_{r:02d}.ply")
