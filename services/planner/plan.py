"""Algorithm 1 in one process: generate, reject, simulate, sort.

Workers run `score_chunk` on the chunks they lease; `plan_locally` is the whole job in this
process (for tests, the CLI without workers, and the benchmark's one-worker row).
"""

from __future__ import annotations

import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import trimesh

from shapegrasp.errors import InvalidRequest
from shapegrasp.schemas import GraspCandidate, PlannerParams, PlanResult, Pose, Timing
from shapegrasp.sim.gripper_spec import resolve_gripper

from .candidates import Rejector, generate
from .simulate import PlannerWorld, hand_points, mesh_file


def checked_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh repaired where trimesh can (merge, fill holes, fix winding), else an error."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
    if not mesh.is_watertight:
        raise InvalidRequest("the mesh is not watertight and trimesh cannot repair it")
    if mesh.volume <= 1e-9 or mesh.extents.min() < 1e-3:
        raise InvalidRequest(f"the mesh is degenerate (extents {np.round(mesh.extents, 4)} m)")
    return mesh


def score_chunk(
    world: PlannerWorld,
    poses: list[np.ndarray],
    distances: list[float],
    side_preference: bool,
    worker: str,
) -> list[GraspCandidate]:
    """Simulate each palm pose (mesh frame) in `world`; candidates keep the input order."""
    out = []
    for pose, distance in zip(poses, distances, strict=True):
        scored = world.score(pose, side_preference)
        out.append(
            GraspCandidate(
                pose=Pose.from_matrix(pose),
                approach_distance=distance,
                quality=scored.quality,
                terms=scored.terms,
                rejected=scored.rejected,
                worker=worker,
            )
        )
    return out


def candidates_to_simulate(
    mesh: trimesh.Trimesh,
    params: PlannerParams,
    gripper: str,
) -> tuple[list[np.ndarray], list[float], Counter, int]:
    """(poses, approach distances, rejections by reason, candidates generated).

    An unknown gripper fails first, before any candidate is made."""
    rejector = Rejector(mesh, hand_points(gripper))
    candidates = generate(
        mesh, params.samples, params.approach_distances, params.rotations, params.seed
    )
    reasons = rejector.reasons(candidates.poses)
    keep = [i for i, reason in enumerate(reasons) if reason is None]
    rejected = Counter(r for r in reasons if r is not None)
    return (
        [candidates.poses[i] for i in keep],
        [float(candidates.distances[i]) for i in keep],
        rejected,
        len(reasons),
    )


def plan_locally(
    mesh: trimesh.Trimesh, gripper: str, params: PlannerParams, worker: str = "local"
) -> PlanResult:
    """Every candidate of Algorithm 1 scored in this process, best first."""
    started = time.perf_counter()
    mesh = checked_mesh(mesh)
    resolved = resolve_gripper(gripper)
    with tempfile.TemporaryDirectory() as scratch:
        world = PlannerWorld(
            mesh_file(mesh, Path(scratch)), resolved, params.object_mass, params.object_friction
        )
        try:
            built = time.perf_counter()
            poses, distances, rejected, generated_count = candidates_to_simulate(
                mesh, params, gripper
            )
            generated = time.perf_counter()
            simulated = score_chunk(world, poses, distances, params.side_preference, worker)
        finally:
            world.close()
    done = time.perf_counter()
    rejected.update(g.rejected for g in simulated if g.rejected)
    return PlanResult(
        job_id="local",
        reason=None if simulated else "every candidate hits the table or the object",
        grasps=sorted(simulated, key=lambda g: -g.quality),
        candidates_generated=generated_count,
        candidates_simulated=len(simulated),
        rejected_by_reason=dict(rejected),
        chunks_by_worker={worker: [0]},
        timing=Timing(
            total_s=done - started,
            world_s=built - started,
            generate_s=generated - built,
            simulate_s=done - generated,
        ),
    )
