"""A run's shapes measured against the true mesh: what a simulated robot lets a run attach."""

from __future__ import annotations

import hashlib

import numpy as np
import trimesh

from shapegrasp.evaluation.metrics import shape_metrics
from shapegrasp.platform.errors import InvalidRequest, Unreachable
from shapegrasp.schemas import (
    CompletionRequest,
    GroundTruth,
    Pose,
    RunCheckpoint,
    RunRequest,
    ShapeMetrics,
    Source,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.clients import Services
from shapegrasp.services.orchestrator.evidence import (
    CANONICAL,
    VARIANTS,
    available,
    completion_request,
)


class Evaluator:
    """Metrics of O_r and of the ablation variants, where the robot knows the truth.

    `truth()` is the true mesh now (simulation) or None (a real robot); the run keeps it in
    its checkpoint, and every measure here is empty without it.
    """

    def __init__(self, services: Services, request: RunRequest) -> None:
        self.services = services
        self.request = request
        self._measured: dict[str, ShapeMetrics | None] = {}
        """each variant completion's metrics by its request and truth: completions repeat,
        so a variant whose evidence is unchanged since an earlier iteration (visual only, and
        with the camera's free space, while the run keeps its frame) is not completed again"""

    def truth(self, near: tuple[float, float, float] | None = None) -> TriangleMesh | None:
        """The target's true mesh, or that of the object nearest `near` (world, m)."""
        try:
            mesh = self.services.ground_truth(near).mesh
        except Unreachable:
            return None
        return mesh.model_copy(update={"frame": CANONICAL})

    def poses(self) -> GroundTruth | None:
        """Where every object stands now, with several (simulation); None otherwise."""
        if not self.request.several:
            return None
        try:
            return self.services.ground_truth()
        except Unreachable:
            return None

    def identify(self, centre: tuple[float, float, float]) -> int | None:
        """Which object of the scene stands at `centre` (world, m), with several
        (simulation, `GroundTruth.index`); None otherwise."""
        if not self.request.several:
            return None
        try:
            return self.services.ground_truth(centre).index
        except Unreachable:
            return None

    def hull(self, gathered: RunCheckpoint) -> ShapeMetrics | None:
        """The convex hull of the view against the truth: the baseline a completion beats."""
        if gathered.ground_truth is None:
            return None
        hull = self.services.complete(
            CompletionRequest(cloud=gathered.visual, method="convex_hull")
        )
        try:
            return shape_metrics(_solid(hull.mesh), _solid(gathered.ground_truth))
        except InvalidRequest:
            return None

    def metrics(self, gathered: RunCheckpoint) -> tuple[ShapeMetrics | None, str | None]:
        """O_r against the truth, or None and why not (no truth: no reason)."""
        if gathered.ground_truth is None:
            return None, None
        try:
            return shape_metrics(_solid(gathered.mesh), _solid(gathered.ground_truth)), None
        except InvalidRequest as error:  # e.g. a true mesh that is not a solid
            return None, f"no metrics: {error.message}"

    def wants_variants(self, gathered: RunCheckpoint) -> bool:
        return self.request.variants and gathered.ground_truth is not None

    def variants(self, gathered: RunCheckpoint) -> tuple[dict[str, ShapeMetrics], list[str]]:
        """One completion per ablation variant, from scratch, each measured; and the variants
        whose completion an earlier call made already."""
        have, truth = available(gathered), _solid(gathered.ground_truth)
        wrist = Source.wrist in self.request.sources
        truth_json = gathered.ground_truth.model_dump_json().encode()
        out: dict[str, ShapeMetrics] = {}
        earlier: list[str] = []
        known = set(self._measured)
        for name, variant in VARIANTS.items():
            if Source.wrist in variant.sources and not wrist:
                continue
            sources = sorted(set(variant.sources) & have)
            request = completion_request(
                gathered, sources, self.request.seed, False, variant.method
            )
            key = hashlib.sha256(request.model_dump_json().encode() + truth_json).hexdigest()
            if key in known:
                earlier.append(name)
            elif key not in self._measured:
                try:
                    mesh = _solid(self.services.complete(request).mesh)
                    self._measured[key] = shape_metrics(mesh, truth)
                except InvalidRequest:
                    self._measured[key] = None
            if self._measured[key] is not None:
                out[name] = self._measured[key]
        return out, earlier


def neighbours_moved(before: GroundTruth | None, after: GroundTruth | None) -> float | None:
    """How far the objects on the table other than `after`'s (the one grasped) moved between
    the two, the most of any, m; None without both. Objects already below the table top (in
    the bin beside it) are not neighbours."""
    if before is None or after is None:
        return None
    return max(
        (
            float(np.linalg.norm(np.subtract(a.position, b.position)))
            for k, (b, a) in enumerate(zip(before.poses, after.poses, strict=True))
            if k != after.index and b.position[2] > -BELOW_THE_TABLE
        ),
        default=0.0,
    )


BELOW_THE_TABLE = 0.1
"""m under the table top: an object this low is in the bin beside the table, off it"""
DROPPED_WITHIN = 0.10
"""m (x, y) of the drop zone an object set down there comes to rest within"""


def in_drop_zone(pose: Pose, drop_zone: tuple[float, float]) -> bool:
    """Whether an object at `pose` (world) rests in the drop zone: within `DROPPED_WITHIN`
    of it, or below the table top (in the bin beside the table)."""
    near = np.linalg.norm(np.subtract(pose.position[:2], drop_zone)) <= DROPPED_WITHIN
    return bool(near or pose.position[2] < -BELOW_THE_TABLE)


def _solid(mesh: TriangleMesh) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
