"""Plan on the planner pool: the requester holds its own job, planner workers pull from it.

One planner instance prepares the job (`keys.PLANNER_PREPARE`: generate and reject, before
any physics); the requester then keeps the job's board and answers the job's operations
(`keys.PLANNER_JOB_*`) itself, while every planner instance's worker loop leases chunks,
simulates them and sends results back. No planner process holds a job, so the loss of any of
them, the one that prepared it included, costs at most its leased chunks, which go back to
the queue when its liveliness token disappears::

    with Node(NetworkConfig(connect=["tcp/127.0.0.1:7447"])) as node:
        result = plan_on_workers(node, PlanJob(job_id="mug-1", mesh=mesh, gripper="barrett"))

The requester waits in its own thread; the handlers it serves answer at once, so any number
of jobs, from any number of requesters, share the pool.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable

from shapegrasp.platform import keys
from shapegrasp.platform.errors import Timeout, Unreachable
from shapegrasp.platform.transport import Node
from shapegrasp.schemas import (
    ChunkResult,
    Empty,
    GraspCandidate,
    JobOpen,
    Lease,
    PlanJob,
    PlanResult,
    PreparedJob,
    Timing,
)
from shapegrasp.services.planner.board import JobBoard, Refusal, Usable

log = logging.getLogger(__name__)

LEASE_S = 60.0
POLL_S = 0.05
"""s between a requester's looks at its job's board"""
JOB_TIMEOUT_S = 1800.0
NO_WORKER_S = 30.0
"""a job with no live planner worker for this long fails, naming the planner"""
DECIDED_AHEAD = 2
"""a gated job keeps this many chunks per live worker checked by the robot and ready to lease"""
REFUSED = "refused by the robot: "
"""how a plan counts the candidates a gated job left out (followed by the kind of refusal)"""


def plan_result(
    prepared: PreparedJob,
    simulated: list[GraspCandidate],
    chunks_by_worker: dict[str, list[int]],
    timing: Timing,
    complete: bool = True,
    refused: Counter[str] | None = None,
) -> PlanResult:
    """The answer to a plan job: the simulated candidates best first, every other one counted
    by the reason it was left out (`refused`: by the robot, before simulation)."""
    rejected = Counter(prepared.rejected_by_reason)
    rejected.update({REFUSED + kind: n for kind, n in (refused or Counter()).items()})
    rejected.update(g.rejected for g in simulated if g.rejected)
    return PlanResult(
        job_id=prepared.job_id,
        complete=complete,
        reason=None if prepared.poses else "every candidate hits the table or the object",
        grasps=sorted(simulated, key=lambda g: -g.quality),
        candidates_generated=prepared.candidates_generated,
        candidates_simulated=len(simulated),
        rejected_by_reason=dict(rejected),
        chunks_by_worker=chunks_by_worker,
        timing=timing,
    )


def plan_on_workers(
    node: Node,
    job: PlanJob,
    prepared: PreparedJob | None = None,
    lease_s: float = LEASE_S,
    usable: Usable | None = None,
    check: Callable[[], None] = lambda: None,
    refusal: Refusal | None = None,
    settled: Callable[[list[GraspCandidate]], bool] | None = None,
) -> PlanResult:
    """Prepare `job` on a planner instance (unless `prepared` is given), hold its board until
    every chunk is simulated (or `job.first_k` good grasps are known, of those `usable`
    accepts where given, or `settled` says the candidates simulated so far are enough) and
    answer it. The job is announced first, so workers build its world while its candidates
    are made. With `refusal` (the robot's check), only the candidates the robot accepts are
    simulated, each asked in rank order a few chunks ahead of the workers. `check`, called at
    every poll of the board, may raise to give the job up (the requester's run is cancelled or
    its process stops)."""
    started, opened = time.perf_counter(), time.time()
    boards: list[JobBoard] = []

    def announced(_: Empty) -> JobOpen:
        if not boards:
            return JobOpen(job_id=job.job_id, created=opened, remaining=0, preparing=True)
        board = boards[0]
        return JobOpen(
            job_id=job.job_id, created=opened, remaining=board.remaining, leased=board.holders()
        )

    served = [
        node.serve(keys.PLANNER_JOB_OPEN, announced, job_id=job.job_id),
        node.serve(keys.PLANNER_JOB_SPEC, lambda _: job, job_id=job.job_id),
    ]
    try:
        prepared = prepared or node.call(keys.PLANNER_PREPARE, job)
        board = JobBoard(
            job.job_id,
            [pose.matrix() for pose in prepared.poses],
            prepared.approach_distances,
            prepared.preshapes,
            job.chunk_size,
            lease_s,
            gated=refusal is not None,
        )
        served += [
            node.serve(
                keys.PLANNER_JOB_LEASE,
                lambda request: Lease(chunk=board.lease(request.worker)),
                job_id=job.job_id,
            ),
            node.serve(keys.PLANNER_JOB_RESULT, lambda r: _recorded(board, r), job_id=job.job_id),
        ]
        boards.append(board)
        simulating = time.perf_counter()
        early = _hold(node, board, job, usable, check, refusal, settled)
    finally:
        for entity in served:
            node.withdraw(entity)
    done = time.perf_counter()
    timing = Timing(
        total_s=done - started,
        generate_s=prepared.generate_s,
        simulate_s=done - simulating,
    )
    grasps = board.grasps() if early is None else early
    return plan_result(
        prepared, grasps, board.chunks_by_worker(), timing, early is None, board.refusals
    )


def _hold(
    node: Node,
    board: JobBoard,
    job: PlanJob,
    usable: Usable | None,
    check: Callable[[], None],
    refusal: Refusal | None,
    settled: Callable[[list[GraspCandidate]], bool] | None = None,
) -> list[GraspCandidate] | None:
    """Wait for the job: None once every chunk is done, or the early answer of `first_k`
    (`JobBoard.first_good`, the same whatever the workers' timing), or the candidates simulated
    once `settled` accepts them. A gated board's chunks are decided with `refusal` while fewer
    than `DECIDED_AHEAD` per live worker are ready."""
    deadline = time.monotonic() + JOB_TIMEOUT_S
    seen_worker = time.monotonic()
    while not board.done:
        check()
        early = board.first_good(job.first_k, job.early_share, usable) if job.first_k else None
        if early is not None:
            return early
        if settled is not None and settled(simulated := board.grasps()):
            return simulated
        if time.monotonic() > deadline:
            raise Timeout(f"planner job {job.job_id} did not finish in {JOB_TIMEOUT_S:g} s")
        alive = {instance for _, instance in node.members("planner", 1.0)}
        if alive:
            seen_worker = time.monotonic()
        elif time.monotonic() - seen_worker > NO_WORKER_S:
            raise Unreachable(f"planner job {job.job_id}: no planner worker for {NO_WORKER_S:g} s")
        for chunk in board.requeue(alive):
            log.warning("chunk requeued", extra={"job": job.job_id, "chunk": chunk})
        if refusal and board.undecided and board.ready < DECIDED_AHEAD * max(1, len(alive)):
            board.decide(refusal)
            continue
        time.sleep(POLL_S)
    return board.first_good(job.first_k, job.early_share, usable) if job.first_k else None


def _recorded(board: JobBoard, result: ChunkResult) -> Empty:
    board.finish(result)
    return Empty()
