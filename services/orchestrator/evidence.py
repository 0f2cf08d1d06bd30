"""X_r and FS_r of Algorithm 2: what a run has gathered, turned into a completion request.

Everything here is in the canonical frame (the world frame at the first capture); a
`RunCheckpoint` holds it between iterations and across orchestrator restarts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shapegrasp.schemas import (
    CompletionRequest,
    FreeSpace,
    PointCloud,
    Pose,
    RunCheckpoint,
    Source,
    TactilePatch,
    TactileReading,
    TriangleMesh,
)

CANONICAL = "canonical"


@dataclass(frozen=True)
class Variant:
    """One row of the ablation: which sources a completion may use, and how it completes."""

    sources: tuple[Source, ...]
    method: str = "igr"


V, CFS, GFS, T, W = (Source.visual, Source.camera_free_space, Source.gripper_free_space,
                     Source.tactile, Source.wrist)  # fmt: skip
VARIANTS: dict[str, Variant] = {
    "visual_only": Variant((V,)),
    "free_space": Variant((V, GFS)),
    "tactile": Variant((V, T)),
    "visuo_haptic": Variant((V, T, GFS)),
    "camera_free_space": Variant((V, CFS)),
    "all": Variant((V, CFS, GFS, T)),
    "wrist": Variant((V, W)),
    "wrist_tactile": Variant((V, W, T)),
    "convex_hull": Variant((V,), "convex_hull"),
    "mirror": Variant((V,), "mirror"),
}
"""The paper's variants (Visual-Only, Free Space, Tactile, Visuo-Haptic, Wrist, Wrist-Tactile),
camera free space alone and with everything (this project's), and the two baselines."""


def available(gathered: RunCheckpoint) -> set[Source]:
    """The sources of which `gathered` holds anything."""
    have = {Source.visual}
    if gathered.camera_free_space is not None:
        have.add(Source.camera_free_space)
    if gathered.gripper_free_space:
        have.add(Source.gripper_free_space)
    if gathered.tactile.patches:
        have.add(Source.tactile)
    if gathered.wrist:
        have.add(Source.wrist)
    return have


def merged(clouds: list[PointCloud], frame: str = CANONICAL) -> PointCloud:
    """One cloud of all points; normals kept only when every cloud has them."""
    points = np.vstack([c.points for c in clouds])
    with_normals = all(c.normals is not None for c in clouds)
    normals = np.vstack([c.normals for c in clouds]) if with_normals else None
    return PointCloud(frame=frame, points=points, normals=normals)


def completion_request(
    gathered: RunCheckpoint,
    sources: list[Source],
    seed: int,
    warm_start: bool = True,
    method: str = "igr",
) -> CompletionRequest:
    """The completion of X_r (camera cloud, wrist clouds, tactile) with FS_r, per `sources`."""
    use = set(sources)
    visual = [gathered.visual, *(gathered.wrist if Source.wrist in use else [])]
    free_space: list[FreeSpace] = []
    if Source.camera_free_space in use and gathered.camera_free_space is not None:
        free_space.append(gathered.camera_free_space)
    if Source.gripper_free_space in use:
        free_space.extend(gathered.gripper_free_space)
    tactile = gathered.tactile if Source.tactile in use and gathered.tactile.patches else None
    return CompletionRequest(
        cloud=merged(visual),
        tactile=tactile,
        free_space=free_space,
        latent_init=gathered.latent if warm_start else None,
        offset_init=gathered.offset if warm_start else None,
        method=method,
        seed=seed,
    )


def input_points(request: CompletionRequest) -> int:
    """Points the completion is fitted to: the clouds and every tactile patch."""
    patches = request.tactile.patches if request.tactile else []
    return len(request.cloud.points) + sum(len(p.patch.points) for p in patches)


def with_grasp(gathered: RunCheckpoint, free_space: PointCloud, patches: list[TactilePatch],
               wrist: list[PointCloud]) -> RunCheckpoint:  # fmt: skip
    """`gathered` plus what one grasp revealed (already in the canonical frame)."""
    return gathered.model_copy(
        update={
            "gripper_free_space": [
                *gathered.gripper_free_space,
                FreeSpace(source="gripper", cloud=free_space),
            ],
            "tactile": TactileReading(patches=[*gathered.tactile.patches, *patches]),
            "wrist": [*gathered.wrist, *wrist],
        }
    )


def moved(mesh: TriangleMesh, pose: Pose, frame: str = "world") -> TriangleMesh:
    """The mesh with every vertex moved by `pose` (p_now = T_r · p_canonical)."""
    matrix = pose.matrix()
    vertices = mesh.vertices @ matrix[:3, :3].T + matrix[:3, 3]
    return TriangleMesh(frame=frame, vertices=vertices, faces=mesh.faces)
