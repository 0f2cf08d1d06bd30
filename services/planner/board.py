"""The chunks of one plan job: queued, leased to a worker until a deadline, or done.

Pure bookkeeping, no network: the requester that holds the job hands out leases, takes
results, and requeues the chunks of workers that vanished or overran their lease. The first
result of a chunk counts; a late duplicate from a worker whose lease had expired is ignored.
A gated board leases a chunk only once the robot has been asked about each of its
candidates (`decide`), and then only those it can execute: the arm's feasibility first, the
physics after, so that no worker simulates a grasp the robot would refuse.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from shapegrasp.schemas import ChunkResult, GraspCandidate, PlanChunk, Pose

Usable = Callable[[GraspCandidate], bool]
"""whether the robot can execute a planned grasp (its arm reaches it, nothing collides)"""
Refusal = Callable[[GraspCandidate], str | None]
"""why the robot cannot execute a candidate (a kind of refusal, without figures), or None"""


@dataclass
class _Leased:
    worker: str
    deadline: float


@dataclass
class JobBoard:
    job_id: str
    poses: list[np.ndarray]
    distances: list[float]
    preshapes: list[str]
    chunk_size: int
    lease_s: float
    gated: bool = False
    """chunks wait for `decide` before they may be leased"""
    queued: list[int] = field(init=False)
    leased: dict[int, _Leased] = field(default_factory=dict, init=False)
    results: dict[int, ChunkResult] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        self.chunks = [
            range(i, min(i + self.chunk_size, len(self.poses)))
            for i in range(0, len(self.poses), self.chunk_size)
        ]
        self.members: list[list[int]] = [list(span) for span in self.chunks]
        """the candidates of each chunk that a worker simulates"""
        self.undecided = list(range(len(self.chunks))) if self.gated else []
        self.queued = [] if self.gated else list(range(len(self.chunks)))
        self.refusals: Counter[str] = Counter()
        """candidates the robot refused before simulation, by the kind of refusal"""
        self._refused: set[int] = set()
        """chunks whose every candidate the robot refused: done, with no result"""
        self._lock = threading.Lock()

    @property
    def remaining(self) -> int:
        return len(self.chunks) - len(self.results) - len(self._refused)

    @property
    def ready(self) -> int:
        """Chunks that may be leased now."""
        with self._lock:
            return len(self.queued)

    def decide(self, refusal: Refusal) -> None:
        """Ask `refusal` about each candidate of the next undecided chunk (in order): the
        chunk may then be leased, with the candidates the robot accepts, or is done at once
        when it accepts none. Called by the requester's thread, never under the lock (the
        robot's answer takes a network call)."""
        chunk = self.undecided.pop(0)
        kept = []
        for i in self.chunks[chunk]:
            candidate = GraspCandidate(
                pose=Pose.from_matrix(self.poses[i]),
                approach_distance=self.distances[i],
                preshape=self.preshapes[i],
            )
            if (why := refusal(candidate)) is None:
                kept.append(i)
            else:
                self.refusals[why] += 1
        with self._lock:
            self.members[chunk] = kept
            if kept:
                self.queued.append(chunk)
            else:
                self._refused.add(chunk)

    @property
    def done(self) -> bool:
        return self.remaining == 0

    def holders(self) -> dict[str, int]:
        """How many chunks each worker holds a lease on (an expired lease counts until the
        requester next requeues it)."""
        with self._lock:
            return dict(Counter(lease.worker for lease in self.leased.values()))

    def lease(self, worker: str, now: float | None = None) -> PlanChunk | None:
        """The next queued chunk, leased to `worker` until now + lease_s; None if none."""
        with self._lock:
            if not self.queued:
                return None
            chunk = self.queued.pop(0)
            self.leased[chunk] = _Leased(worker, (now or time.monotonic()) + self.lease_s)
        span = self.members[chunk]
        return PlanChunk(
            job_id=self.job_id,
            chunk_id=chunk,
            poses=[Pose.from_matrix(self.poses[i]) for i in span],
            approach_distances=[self.distances[i] for i in span],
            preshapes=[self.preshapes[i] for i in span],
            lease_s=self.lease_s,
        )

    def finish(self, result: ChunkResult) -> bool:
        """Record a chunk's result; False when it was already done (a duplicate)."""
        with self._lock:
            if result.chunk_id in self.results or not 0 <= result.chunk_id < len(self.chunks):
                return False
            self.results[result.chunk_id] = result
            self.leased.pop(result.chunk_id, None)
            if result.chunk_id in self.queued:
                self.queued.remove(result.chunk_id)
            return True

    def requeue(self, alive: set[str] | None = None, now: float | None = None) -> list[int]:
        """Put back chunks whose lease expired or whose worker is not in `alive`."""
        now = now or time.monotonic()
        with self._lock:
            lost = [
                chunk
                for chunk, lease in self.leased.items()
                if lease.deadline < now or (alive is not None and lease.worker not in alive)
            ]
            for chunk in lost:
                del self.leased[chunk]
                self.queued.insert(0, chunk)
            return lost

    def grasps(self) -> list[GraspCandidate]:
        """Every simulated candidate so far, best first."""
        with self._lock:
            found = [g for result in self.results.values() for g in result.grasps]
        return sorted(found, key=lambda g: -g.quality)

    def first_good(
        self, k: int, share: float = 0.0, usable: Usable | None = None
    ) -> list[GraspCandidate] | None:
        """The simulated candidates of the shortest run of chunks 0, 1, … m, all done, that
        holds `k` good grasps (quality > 0, and `usable` where given: the robot can execute
        them) and spans at least `share` of the job's candidates (those a gated board left out
        count), best first; None while there is no such run. Whichever worker finished first,
        the same job gives the same answer."""
        enough = share * len(self.poses)
        with self._lock:
            done = []
            for chunk in range(len(self.chunks)):
                if chunk in self._refused:
                    done.append((len(self.chunks[chunk]), []))
                elif chunk in self.results:
                    done.append((len(self.chunks[chunk]), self.results[chunk].grasps))
                else:
                    break
        prefix: list[GraspCandidate] = []
        good = spanned = 0
        for span, grasps in done:  # `usable` may ask the robot: never under the lock
            prefix.extend(grasps)
            spanned += span
            good += sum(g.quality > 0 and (usable is None or usable(g)) for g in grasps)
            if good >= k and spanned >= enough:
                return sorted(prefix, key=lambda g: -g.quality)
        return None

    def chunks_by_worker(self) -> dict[str, list[int]]:
        """The ids of the chunks each worker did, in order."""
        with self._lock:
            done: dict[str, list[int]] = {}
            for chunk_id in sorted(self.results):
                done.setdefault(self.results[chunk_id].worker, []).append(chunk_id)
            return done
