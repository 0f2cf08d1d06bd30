"""Wiring of the planner service: every instance is a worker, any instance a coordinator.

The instance that takes a `keys.PLANNER_PLAN` query generates and filters the candidates,
splits them into chunks and coordinates the job until it is done (or `first_k` good grasps
are known); while the job is open it also answers the job's `keys.PLANNER_JOB_*` operations.

Every instance runs a worker loop: find the oldest open job, fetch it once, build its world,
lease a chunk, simulate it, send the result, repeat. Chunks of a worker whose liveliness
token disappears, or whose lease expires, are leased again.
"""

from __future__ import annotations

import logging
import tempfile
import threading
import time
from pathlib import Path

import trimesh

from shapegrasp import keys
from shapegrasp.errors import ShapeGraspError, Timeout
from shapegrasp.meshes import closed_mesh
from shapegrasp.runtime import Handler, Service, ServiceContext
from shapegrasp.schemas import (
    ChunkResult,
    Empty,
    GraspCandidate,
    JobOpen,
    Lease,
    LeaseRequest,
    PlanJob,
    PlanResult,
    Timing,
)
from shapegrasp.services.planner.board import JobBoard
from shapegrasp.services.planner.plan import candidates_to_simulate, plan_result, score_chunk
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file
from shapegrasp.sim.gripper_spec import resolve_gripper

log = logging.getLogger(__name__)

LEASE_S = 60.0
JOB_TIMEOUT_S = keys.PLANNER_PLAN.timeout_s
POLL_S = 0.2


class PlannerService(Service):
    name = "planner"

    def __init__(self, context: ServiceContext) -> None:
        super().__init__(context)
        self._scratch = tempfile.TemporaryDirectory(prefix="planner-")
        self._stopping = threading.Event()
        self._worker = threading.Thread(target=self._work, name="planner-worker", daemon=True)
        self._world: tuple[str, PlannerWorld] | None = None
        self._job: PlanJob | None = None

    def operations(self) -> dict[keys.Operation, Handler]:
        return {keys.PLANNER_PLAN: self.plan}

    def start(self) -> None:
        super().start()
        self._worker.start()

    def stop(self) -> None:
        self._stopping.set()
        self._worker.join(timeout=30)
        if self._world is not None:
            self._world[1].close()
        self._scratch.cleanup()

    # -- coordinating ----------------------------------------------------------------------

    def _world_for(self, job: PlanJob) -> PlannerWorld:
        if self._world is not None and self._world[0] == job.job_id:
            return self._world[1]
        if self._world is not None:
            self._world[1].close()
        mesh = closed_mesh(trimesh.Trimesh(job.mesh.vertices, job.mesh.faces))
        world = PlannerWorld(
            mesh_file(mesh, Path(self._scratch.name)),
            resolve_gripper(job.gripper),
            job.params.object_mass,
            job.params.object_friction,
        )
        self._world = (job.job_id, world)
        return world

    def plan(self, job: PlanJob) -> PlanResult:
        started = time.perf_counter()
        mesh = closed_mesh(trimesh.Trimesh(job.mesh.vertices, job.mesh.faces))
        to_simulate = candidates_to_simulate(mesh, job.params, job.gripper)
        prepared = time.perf_counter()
        board = JobBoard(
            job.job_id, to_simulate.poses, to_simulate.distances, job.chunk_size, LEASE_S
        )
        opened = time.time()
        node = self.context.node
        served = [
            node.serve(
                keys.PLANNER_JOB_OPEN,
                lambda _: JobOpen(job_id=job.job_id, created=opened, remaining=board.remaining),
                job_id=job.job_id,
            ),
            node.serve(keys.PLANNER_JOB_SPEC, lambda _: job, job_id=job.job_id),
            node.serve(
                keys.PLANNER_JOB_LEASE,
                lambda request: Lease(chunk=board.lease(request.worker)),
                job_id=job.job_id,
            ),
            node.serve(
                keys.PLANNER_JOB_RESULT, lambda result: _recorded(board, result), job_id=job.job_id
            ),
        ]
        try:
            early = self._coordinate(board, job)
        finally:
            for entity in served:
                node.withdraw(entity)
        done = time.perf_counter()
        timing = Timing(
            total_s=done - started, generate_s=prepared - started, simulate_s=done - prepared
        )
        grasps = board.grasps() if early is None else early
        return plan_result(
            job.job_id, to_simulate, grasps, board.chunks_by_worker(), timing, early is None
        )

    def _coordinate(self, board: JobBoard, job: PlanJob) -> list[GraspCandidate] | None:
        """Wait for the job: None once every chunk is done, or the early answer of `first_k`
        (`JobBoard.first_good`, the same whatever the workers' timing)."""
        deadline = time.monotonic() + JOB_TIMEOUT_S
        while not board.done:
            if job.first_k and (early := board.first_good(job.first_k)) is not None:
                return early
            if time.monotonic() > deadline or self._stopping.is_set():
                raise Timeout(f"planner job {job.job_id} did not finish in {JOB_TIMEOUT_S:g} s")
            if board.leased:
                alive = {instance for _, instance in self.context.node.members("planner", 1.0)}
                for chunk in board.requeue(alive):
                    log.warning("chunk requeued", extra={"job": job.job_id, "chunk": chunk})
            time.sleep(POLL_S)
        return board.first_good(job.first_k) if job.first_k else None

    # -- working ---------------------------------------------------------------------------

    def _work(self) -> None:
        node, me = self.context.node, self.context.instance_id
        while not self._stopping.is_set():
            try:
                jobs = node.call_all(keys.PLANNER_JOB_OPEN, Empty())
                jobs = [j for j in jobs if j.remaining > 0]
                if not jobs:
                    self._stopping.wait(POLL_S)
                    continue
                job_id = min(jobs, key=lambda j: j.created).job_id
                if self._world is None or self._world[0] != job_id:
                    job = node.call(keys.PLANNER_JOB_SPEC, Empty(), job_id=job_id)
                    self._job = job
                    self._world_for(job)
                lease = node.call(keys.PLANNER_JOB_LEASE, LeaseRequest(worker=me), job_id=job_id)
                if lease.chunk is None:
                    self._stopping.wait(POLL_S)
                    continue
                began = time.perf_counter()
                grasps = score_chunk(
                    self._world[1],
                    [p.matrix() for p in lease.chunk.poses],
                    lease.chunk.approach_distances,
                    self._job.params.side_preference,
                    me,
                )
                result = ChunkResult(
                    job_id=job_id,
                    chunk_id=lease.chunk.chunk_id,
                    worker=me,
                    grasps=grasps,
                    simulate_s=time.perf_counter() - began,
                )
                node.call(keys.PLANNER_JOB_RESULT, result, job_id=job_id)
            except ShapeGraspError as error:  # a job that ended meanwhile, a lost coordinator
                log.info("worker loop", extra={"error": error.message})
                self._stopping.wait(POLL_S)


def _recorded(board: JobBoard, result: ChunkResult) -> Empty:
    board.finish(result)
    return Empty()
