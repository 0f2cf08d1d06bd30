"""Planner jobs, the chunks workers pull, and the merged result."""

from __future__ import annotations

from typing import Self

from pydantic import Field, model_validator

from .base import Message, Timing
from .geometry import Pose, TriangleMesh
from .grasp import GraspCandidate, GripperRef


class PlannerParams(Message):
    samples: int = Field(300, ge=1, le=20_000, description="surface points sampled")
    min_candidates: int = Field(
        0,
        ge=0,
        le=20_000,
        description="sample `samples` more points, up to 8 rounds, until this many candidates "
        "survive rejection (small and flat objects lose most to the table)",
    )
    approach_distances: list[float] = Field(
        default_factory=lambda: [0.10, 0.11, 0.12],
        min_length=1,
        max_length=16,
        description="m, with the fingers `open`; each other pre-shape brings its own",
    )
    rotations: int = Field(1, ge=1, le=16, description="rotations about the approach axis")
    variants_per_point: int | None = Field(
        1,
        ge=1,
        le=256,
        description="simulate this many of a surface point's (approach distance, rotation) "
        "variants that survive rejection, best closing score first; None simulates them all",
    )
    min_spacing: float = Field(
        0.02,
        ge=0.0,
        le=0.1,
        description="m: a candidate whose palm lies this close to a better-scoring one's, "
        "approaching within 30° of it, is left out (0 keeps every one); about a finger pad's "
        "width, so the grasps simulated differ",
    )
    side_preference: bool = Field(False, description="add the T term")
    turns: bool = Field(
        True,
        description="end each trial with the two turns that score Δl and Δh; without them a "
        "candidate that holds after the lift scores by its lift alone (enough to ask whether "
        "it holds, as robustness trials do)",
    )
    object_mass: float = Field(0.2, gt=0.0, le=50.0, description="kg")
    object_friction: float = Field(1.0, gt=0.0, le=10.0)
    seed: int = Field(0, ge=0)


class Obstacle(Message):
    """Another object on the table, a neighbour the grasp must leave where it stands."""

    name: str = Field(min_length=1, max_length=64, description="how a rejection names it")
    mesh: TriangleMesh = Field(description="its shape, in the frame of the job's mesh")


NEIGHBOUR_SHIFT = 0.01
"""m: a trial that moves a neighbour farther than this fails"""


class PlanJob(Message):
    job_id: str = Field(min_length=1, max_length=64)
    mesh: TriangleMesh
    gripper: GripperRef
    obstacles: list[Obstacle] = Field(
        default_factory=list,
        max_length=16,
        description="the other objects on the table: a candidate whose hand would reach into "
        "one is rejected, and a trial that moves one more than `NEIGHBOUR_SHIFT` fails",
    )
    params: PlannerParams = Field(default_factory=PlannerParams)
    chunk_size: int = Field(4, ge=1, le=1024, description="candidates per lease")
    first_k: int | None = Field(None, ge=1, description="answer once k good grasps are known")
    early_share: float = Field(
        0.1,
        ge=0.0,
        le=1.0,
        description="a `first_k` answer also waits until this share of the candidates, best "
        "first, is simulated, so that its best is likely among the best of the full set",
    )


class PreparedJob(Message):
    """A job's candidates that survived rejection, made by one planner instance: the requester
    keeps them on its own job board, so no planner process holds the job."""

    job_id: str
    poses: list[Pose] = Field(max_length=400_000, description="palm poses, world frame")
    approach_distances: list[float] = Field(max_length=400_000)
    preshapes: list[str] = Field(max_length=400_000, description="each pose's pre-shape")
    rejected_by_reason: dict[str, int] = Field(default_factory=dict)
    candidates_generated: int = Field(ge=0)
    generate_s: float = Field(0.0, ge=0.0)

    @model_validator(mode="after")
    def _parallel(self) -> Self:
        if len(self.approach_distances) != len(self.poses):
            raise ValueError(
                f"{len(self.poses)} poses but {len(self.approach_distances)} distances"
            )
        if len(self.preshapes) != len(self.poses):
            raise ValueError(f"{len(self.poses)} poses but {len(self.preshapes)} pre-shapes")
        return self


class PlanChunk(Message):
    """Candidate palm poses leased to one worker until `lease_s` elapses."""

    job_id: str
    chunk_id: int = Field(ge=0)
    poses: list[Pose] = Field(max_length=1024)
    approach_distances: list[float] = Field(max_length=1024)
    preshapes: list[str] = Field(max_length=1024, description="each pose's pre-shape")
    lease_s: float = Field(gt=0.0)


class ChunkResult(Message):
    job_id: str
    chunk_id: int = Field(ge=0)
    worker: str
    grasps: list[GraspCandidate] = Field(max_length=1024)
    simulate_s: float = Field(ge=0.0)


class JobOpen(Message):
    """A job with chunks left to lease, as its coordinator announces it to workers."""

    job_id: str
    created: float = Field(description="Unix time the job was opened: workers take the oldest")
    remaining: int = Field(ge=0, description="chunks not yet finished")
    preparing: bool = Field(
        False, description="its candidates are still being made: a worker may build its world"
    )
    leased: dict[str, int] = Field(
        default_factory=dict, description="chunks each worker (instance id) holds a lease on now"
    )


class LeaseRequest(Message):
    worker: str = Field(min_length=1, max_length=256)


class Lease(Message):
    """A chunk to simulate, or none when every chunk is leased or done."""

    chunk: PlanChunk | None = None


class PlanResult(Message):
    job_id: str
    complete: bool = Field(True, description="False when answered early with `first_k` grasps")
    reason: str | None = Field(None, description="why there are no grasps, when there are none")
    grasps: list[GraspCandidate] = Field(description="sorted by quality, best first")
    candidates_generated: int = Field(ge=0)
    candidates_simulated: int = Field(ge=0)
    rejected_by_reason: dict[str, int] = Field(default_factory=dict)
    chunks_by_worker: dict[str, list[int]] = Field(
        default_factory=dict, description="the ids of the chunks each worker simulated"
    )
    timing: Timing
