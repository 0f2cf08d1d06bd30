"""Algorithm 1 in one process: generate, reject, simulate, sort.

A planner instance `prepare`s a requester's job (generate and reject); workers run
`score_chunk` on the chunks they lease from it; `plan_locally` is the whole job in this
process (for tests, the CLI without workers, and the benchmark's one-worker row).
"""

from __future__ import annotations

import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.schemas import (
    OPEN,
    GraspCandidate,
    Obstacle,
    PlanJob,
    PlannerParams,
    PlanResult,
    Pose,
    PreparedJob,
    Timing,
)
from shapegrasp.services.planner.jobs import plan_result
from shapegrasp.sim.gripper_spec import resolve_gripper

from .candidates import Rejector, generate
from .simulate import PlannerWorld, mesh_file, open_hand


def score_chunk(
    world: PlannerWorld,
    poses: list[np.ndarray],
    distances: list[float],
    preshapes: list[str],
    side_preference: bool,
    worker: str,
    turns: bool = True,
) -> list[GraspCandidate]:
    """Simulate each palm pose (mesh frame) with its pre-shape in `world`; candidates keep
    the input order."""
    out = []
    for pose, distance, preshape in zip(poses, distances, preshapes, strict=True):
        scored = world.score(pose, side_preference, turns, preshape)
        out.append(
            GraspCandidate(
                pose=Pose.from_matrix(pose),
                approach_distance=distance,
                preshape=preshape,
                quality=scored.quality,
                terms=scored.terms,
                rejected=scored.rejected,
                worker=worker,
            )
        )
    return out


SAMPLING_ROUNDS = 8
ROUND_SEED_STRIDE = 7919
"""each sampling round draws its surface points from the job's seed plus this times the round"""


@dataclass(frozen=True)
class ToSimulate:
    """The candidates of Algorithm 1 that survived rejection, and a count of the others."""

    poses: list[np.ndarray]
    """palm poses in the mesh frame"""
    distances: list[float]
    """each pose's approach distance, m"""
    preshapes: list[str]
    """each pose's pre-shape"""
    rejected: Counter
    """candidates left out before simulation, by reason"""
    generated: int

    def prepared(self, job_id: str, generate_s: float) -> PreparedJob:
        return PreparedJob(
            job_id=job_id,
            poses=[Pose.from_matrix(pose) for pose in self.poses],
            approach_distances=self.distances,
            preshapes=self.preshapes,
            rejected_by_reason=dict(self.rejected),
            candidates_generated=self.generated,
            generate_s=generate_s,
        )


def candidates_to_simulate(
    mesh: trimesh.Trimesh,
    params: PlannerParams,
    gripper: str,
    neighbours: dict[str, trimesh.Trimesh] | None = None,
) -> ToSimulate:
    """The candidates of each of the gripper's pre-shapes (`open` with
    `params.approach_distances`, then each of `GripperSpec.preshapes` with its own),
    interleaved so that the best of each come first; none reaches into a neighbour. An
    unknown gripper fails first, before any candidate is made."""
    spec = resolve_gripper(gripper).spec
    shapes = [(OPEN, params.approach_distances)]
    shapes += [(p.name, p.approach_distances) for p in spec.preshapes]
    parts = [_one_preshape(mesh, params, gripper, *shape, neighbours) for shape in shapes]
    order = [(rank, n) for n, part in enumerate(parts) for rank in range(len(part.poses))]
    order.sort()
    rejected: Counter = Counter()
    for part in parts:
        rejected.update(part.rejected)
    return ToSimulate(
        [parts[n].poses[rank] for rank, n in order],
        [parts[n].distances[rank] for rank, n in order],
        [parts[n].preshapes[rank] for rank, n in order],
        rejected,
        sum(part.generated for part in parts),
    )


def _one_preshape(
    mesh: trimesh.Trimesh,
    params: PlannerParams,
    gripper: str,
    preshape: str,
    distances: list[float],
    neighbours: dict[str, trimesh.Trimesh] | None = None,
) -> ToSimulate:
    """Generate and reject with the fingers in `preshape`, in rounds of `params.samples`
    surface points until `params.min_candidates` survive (at most `SAMPLING_ROUNDS`); keep the
    best `params.variants_per_point` of each point's surviving variants by
    `Rejector.closing_scores`, order all survivors best first by that score (so that chunks
    are simulated, and a `first_k` answer drawn, in that order) and leave out those close to
    a better one (`thinned`, never below the floor)."""
    rejector = Rejector(mesh, open_hand(gripper, preshape), neighbours)
    poses, kept_distances, points, scores = [], [], [], []
    rejected: Counter = Counter()
    generated = 0
    for round_index in range(SAMPLING_ROUNDS):
        seed = params.seed + round_index * ROUND_SEED_STRIDE
        candidates = rejector.stopped_over_the_table(
            generate(mesh, params.samples, distances, params.rotations, seed)
        )
        reasons = rejector.reasons(candidates.poses)
        rejected.update(r for r in reasons if r is not None)
        generated += len(reasons)
        kept = np.flatnonzero([reason is None for reason in reasons])
        if len(kept):
            poses.extend(candidates.poses[kept])
            kept_distances.extend(candidates.distances[kept].tolist())
            points.extend(candidates.points[kept])
            scores.extend(rejector.closing_scores(candidates.poses[kept], mesh.center_mass))
        if len(poses) >= params.min_candidates:
            break
    if not poses:
        return ToSimulate([], [], [], +rejected, generated)
    variants = best_per_point(np.array(points), np.array(scores), params.variants_per_point)
    chosen = thinned(np.array(poses), np.array(scores), variants, params)
    left_out = np.setdiff1d(np.arange(len(poses)), chosen)
    alike = np.isin(left_out, variants)
    rejected[ANOTHER_VARIANT] += int(np.count_nonzero(~alike))
    rejected[CLOSE_TO_BETTER] += int(np.count_nonzero(alike))
    return ToSimulate(
        [poses[i] for i in chosen],
        [kept_distances[i] for i in chosen],
        [preshape] * len(chosen),
        +rejected,
        generated,
    )


def thinned(
    poses: np.ndarray, scores: np.ndarray, variants: np.ndarray, params: PlannerParams
) -> np.ndarray:
    """The candidates to simulate, best score first: of `variants` (each surface point's best,
    `best_per_point`), those not close to a better one (`spread_out`); when that leaves fewer
    than `min_candidates`, the best of the others make up the number."""
    order = np.argsort(-scores, kind="stable")
    best = order[np.isin(order, variants)]
    chosen = best[spread_out(poses[best], params.min_spacing)]
    if len(chosen) < params.min_candidates:
        others = order[~np.isin(order, chosen)][: params.min_candidates - len(chosen)]
        chosen = order[np.isin(order, np.concatenate([chosen, others]))]
    return chosen


ANOTHER_VARIANT = "another approach to the same surface point scores higher"
CLOSE_TO_BETTER = "a better-scoring candidate's palm is within min_spacing, approaching alike"
SAME_APPROACH = np.cos(np.radians(30.0))
"""approach axes closer than 30° count as alike"""


def spread_out(poses: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of the palm poses (best first) kept by greedy non-maximum suppression: each
    is kept unless a kept one lies within `spacing` and approaches within 30° of it."""
    if spacing <= 0.0:
        return np.arange(len(poses))
    positions, axes = poses[:, :3, 3], poses[:, :3, 2]
    tree = cKDTree(positions)
    kept = np.zeros(len(poses), dtype=bool)
    for i in range(len(poses)):
        near = np.array(tree.query_ball_point(positions[i], spacing), dtype=int)
        near = near[kept[near]]
        kept[i] = not np.any(axes[near] @ axes[i] > SAME_APPROACH)
    return np.flatnonzero(kept)


def best_per_point(points: np.ndarray, scores: np.ndarray, keep: int | None) -> np.ndarray:
    """Indices of the `keep` best-scoring candidates of each surface point (all with None),
    in their input order."""
    if keep is None or not len(points):
        return np.arange(len(points))
    _, point = np.unique(points, axis=0, return_inverse=True)
    by_score = np.lexsort((-scores, point.reshape(-1)))
    first = np.searchsorted(point.reshape(-1)[by_score], point.reshape(-1)[by_score], "left")
    rank = np.arange(len(by_score)) - first
    return np.sort(by_score[rank < keep])


def prepare(job: PlanJob) -> PreparedJob:
    """A job's candidates that survive rejection, for a requester's board
    (`shapegrasp.services.planner.jobs`)."""
    started = time.perf_counter()
    mesh = closed_mesh(trimesh.Trimesh(job.mesh.vertices, job.mesh.faces))
    kept = candidates_to_simulate(mesh, job.params, job.gripper, neighbours(job.obstacles))
    return kept.prepared(job.job_id, time.perf_counter() - started)


def neighbours(obstacles: list[Obstacle]) -> dict[str, trimesh.Trimesh]:
    """A job's obstacles as closed meshes, by name."""
    return {o.name: closed_mesh(trimesh.Trimesh(o.mesh.vertices, o.mesh.faces)) for o in obstacles}


def plan_locally(
    mesh: trimesh.Trimesh,
    gripper: str,
    params: PlannerParams,
    worker: str = "local",
    obstacles: list[Obstacle] | None = None,
) -> PlanResult:
    """Every candidate of Algorithm 1 scored in this process, best first."""
    started = time.perf_counter()
    mesh = closed_mesh(mesh)
    resolved = resolve_gripper(gripper)
    others = neighbours(obstacles or [])
    with tempfile.TemporaryDirectory() as scratch:
        world = PlannerWorld(
            mesh_file(mesh, Path(scratch)),
            resolved,
            params.object_mass,
            params.object_friction,
            others,
        )
        try:
            built = time.perf_counter()
            to_simulate = candidates_to_simulate(mesh, params, gripper, others)
            generated = time.perf_counter()
            simulated = score_chunk(
                world,
                to_simulate.poses,
                to_simulate.distances,
                to_simulate.preshapes,
                params.side_preference,
                worker,
                params.turns,
            )
        finally:
            world.close()
    done = time.perf_counter()
    return plan_result(
        to_simulate.prepared("local", generated - built),
        simulated,
        {worker: [0]},
        Timing(
            total_s=done - started,
            world_s=built - started,
            generate_s=generated - built,
            simulate_s=done - generated,
        ),
    )
