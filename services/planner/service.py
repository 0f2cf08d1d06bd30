"""Wiring of the planner service: every instance prepares jobs and works on them.

An instance answers `keys.PLANNER_PREPARE` (generate and reject a job's candidates, before
any physics); the requester then holds the job (`services.planner.jobs`), so no planner
process is one a job depends on. Every instance runs a worker loop: find the oldest open job
of any requester, fetch it once, build its world, lease a chunk, simulate it, send the
result, repeat; a job still being prepared is fetched and its world built meanwhile. Chunks
of a worker whose liveliness token disappears, or whose lease expires, are leased again by
the requester.
"""

from __future__ import annotations

import logging
import tempfile
import threading
import time
from pathlib import Path
from typing import cast

import trimesh
from pydantic import Field

from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.platform import keys
from shapegrasp.platform.errors import ShapeGraspError
from shapegrasp.platform.runtime import Handler, Service, ServiceContext
from shapegrasp.platform.settings import ServiceSettings
from shapegrasp.schemas import (
    ChunkResult,
    Empty,
    LeaseRequest,
    PlanJob,
)
from shapegrasp.services.planner.plan import neighbours, prepare, score_chunk
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file
from shapegrasp.sim.collision import mesh_digest
from shapegrasp.sim.gripper_spec import resolve_gripper

log = logging.getLogger(__name__)


class PlannerSettings(ServiceSettings):
    poll_s: float = Field(
        0.05, gt=0.0, le=10.0, description="a worker's wait between looks for open jobs, s"
    )


class PlannerService(Service):
    name = "planner"
    settings_model = PlannerSettings

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self._scratch = tempfile.TemporaryDirectory(prefix="planner-")
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._work, name="planner-worker", daemon=True)
        self._world: tuple[WorldKey, PlannerWorld] | None = None
        self._job: PlanJob | None = None
        self._job_world: WorldKey | None = None
        """`world_key` of `_job`, worked out once when the job is fetched"""

    def operations(self) -> dict[keys.Operation, Handler]:
        return {keys.PLANNER_PREPARE: prepare}

    def start(self) -> None:
        super().start()
        self._worker.start()

    def stop(self) -> None:
        self._stopping.set()
        self._worker.join(timeout=30)
        if self._world is not None:
            self._world[1].close()
        self._scratch.cleanup()

    def _world_for(self, job: PlanJob, key: WorldKey) -> PlannerWorld:
        """The world of `job`: the last one when the job plans on the same mesh with the same
        hand (a run's next attempt, the robustness trials of its plan), since every candidate
        starts from the world's saved state; otherwise a new one."""
        if self._world is not None and self._world[0] == key:
            return self._world[1]
        if self._world is not None:
            self._world[1].close()
        mesh = closed_mesh(trimesh.Trimesh(job.mesh.vertices, job.mesh.faces))
        world = PlannerWorld(
            mesh_file(mesh, Path(self._scratch.name)),
            resolve_gripper(job.gripper),
            job.params.object_mass,
            job.params.object_friction,
            neighbours(job.obstacles),
        )
        self._world = (key, world)
        return world

    # -- working ---------------------------------------------------------------------------

    def _work(self) -> None:
        node, me = self.context.node, self.context.instance_id
        poll_s = cast(PlannerSettings, self.context.settings).poll_s
        while not self._stopping.is_set():
            try:
                jobs = node.call_all(keys.PLANNER_JOB_OPEN, Empty())
                jobs = [j for j in jobs if j.remaining > 0 or j.preparing]
                if not jobs:
                    self._stopping.wait(poll_s)
                    continue
                oldest = min(jobs, key=lambda j: j.created)
                job_id = oldest.job_id
                if self._job is None or self._job.job_id != job_id:
                    self._job = node.call(keys.PLANNER_JOB_SPEC, Empty(), job_id=job_id)
                    self._job_world = world_key(self._job)
                world = self._world_for(self._job, self._job_world)
                if oldest.preparing:  # its world is ready; its chunks are not yet
                    self._stopping.wait(poll_s / 4)
                    continue
                lease = node.call(keys.PLANNER_JOB_LEASE, LeaseRequest(worker=me), job_id=job_id)
                if lease.chunk is None:
                    self._stopping.wait(poll_s)
                    continue
                began = time.perf_counter()
                grasps = score_chunk(
                    world,
                    [p.matrix() for p in lease.chunk.poses],
                    lease.chunk.approach_distances,
                    lease.chunk.preshapes,
                    self._job.params.side_preference,
                    me,
                    self._job.params.turns,
                )
                result = ChunkResult(
                    job_id=job_id,
                    chunk_id=lease.chunk.chunk_id,
                    worker=me,
                    grasps=grasps,
                    simulate_s=time.perf_counter() - began,
                )
                node.call(keys.PLANNER_JOB_RESULT, result, job_id=job_id)
            except ShapeGraspError as error:  # a job that ended meanwhile, a lost requester
                log.info("worker loop", extra={"error": error.message})
                self._stopping.wait(poll_s)


WorldKey = tuple[str, str, float, float, tuple[str, ...]]


def world_key(job: PlanJob) -> WorldKey:
    """What a planner world is built from: the mesh, the hand, the object's mass and friction,
    the neighbours."""
    digests = tuple(
        f"{o.name}:{mesh_digest(trimesh.Trimesh(o.mesh.vertices, o.mesh.faces, process=False))}"
        for o in job.obstacles
    )
    mesh = trimesh.Trimesh(job.mesh.vertices, job.mesh.faces, process=False)
    return (
        mesh_digest(mesh),
        job.gripper,
        job.params.object_mass,
        job.params.object_friction,
        digests,
    )
