"""X_r and FS_r of Algorithm 2: what a run has gathered, turned into a completion request.

Everything here is in the canonical frame (the world frame at the first capture); a
`RunCheckpoint` holds it between iterations and across orchestrator restarts. A grasp's
evidence is moved there with a tracked pose: the wrist view with T_r (tracked before the
grasp), what the closed hand sensed with the pose tracked with the hand closed (closing
pushes the object). `grasp_doubts` says when such a pose cannot be trusted with it: that
evidence is left out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from shapegrasp.geometry.raycast import occupied, raycasting_scene
from shapegrasp.schemas import (
    CompletionRequest,
    CompletionResult,
    EvidenceLimits,
    FreeSpace,
    LeftOut,
    PointCloud,
    Pose,
    RunCheckpoint,
    Source,
    TactilePatch,
    TactileReading,
    Timing,
    TrackResult,
    TriangleMesh,
)
from shapegrasp.schemas.geometry import transformed

CANONICAL = "canonical"


@dataclass(frozen=True)
class Variant:
    """One row of the ablation: which sources a completion may use, and how it completes."""

    sources: tuple[Source, ...]
    method: str = "igr"


V, CFS, GFS, T, W, F = (
    Source.visual,
    Source.camera_free_space,
    Source.gripper_free_space,
    Source.tactile,
    Source.wrist,
    Source.far_side,
)
VARIANTS: dict[str, Variant] = {
    "visual_only": Variant((V,)),
    "free_space": Variant((V, GFS)),
    "tactile": Variant((V, T)),
    "visuo_haptic": Variant((V, T, GFS)),
    "camera_free_space": Variant((V, CFS)),
    "all": Variant((V, CFS, GFS, T, F)),
    "wrist": Variant((V, W)),
    "wrist_tactile": Variant((V, W, T)),
    "convex_hull": Variant((V,), "convex_hull"),
    "mirror": Variant((V,), "mirror"),
}
"""The paper's variants (Visual-Only, Free Space, Tactile, Visuo-Haptic, Wrist, Wrist-Tactile),
camera free space alone and with everything (this project's: with the far-side views after
failed attempts), and the two baselines."""


def available(gathered: RunCheckpoint) -> set[Source]:
    """The sources of which `gathered` holds anything."""
    have = {Source.visual}
    if gathered.camera is not None:
        have.add(Source.camera_free_space)
    if gathered.gripper_free_space:
        have.add(Source.gripper_free_space)
    if gathered.tactile.patches:
        have.add(Source.tactile)
    if gathered.wrist:
        have.add(Source.wrist)
    if gathered.far_side:
        have.add(Source.far_side)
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
    """The completion of X_r (camera cloud, wrist clouds, tactile) with FS_r, per `sources`:
    the camera's free space is the first capture's camera, which the completion carves with;
    the wrist's clouds (at pre-grasp, from the far side) are other views, which that camera
    did not see."""
    use = set(sources)
    camera = gathered.camera if Source.camera_free_space in use else None
    free_space = gathered.gripper_free_space if Source.gripper_free_space in use else []
    tactile = gathered.tactile if Source.tactile in use and gathered.tactile.patches else None
    wrist = gathered.wrist if Source.wrist in use else []
    far = Source.far_side in use
    return CompletionRequest(
        cloud=gathered.visual,
        views=[*wrist, *(gathered.far_side if far else [])],
        view_cameras=[*[None] * len(wrist), *(gathered.far_side_cameras if far else [])],
        camera=camera,
        tactile=tactile,
        free_space=free_space,
        neighbours=gathered.neighbours,
        latent_init=gathered.latent if warm_start else None,
        offset_init=gathered.offset if warm_start else None,
        method=method,
        seed=seed,
    )


def input_points(request: CompletionRequest) -> int:
    """Points the completion is fitted to: the views and every tactile patch."""
    patches = request.tactile.patches if request.tactile else []
    clouds = [request.cloud, *request.views, *(p.patch for p in patches)]
    return sum(len(c.points) for c in clouds)


def with_grasp(
    gathered: RunCheckpoint,
    free_space: PointCloud,
    patches: list[TactilePatch],
    wrist: list[PointCloud],
    left_out: LeftOut | None = None,
) -> RunCheckpoint:
    """`gathered` plus what one grasp revealed (already in the canonical frame), but for the
    sources `left_out` names."""
    left = set(left_out.sources) if left_out else set()
    spaces = [FreeSpace(source="gripper", cloud=free_space)]
    spaces = [] if Source.gripper_free_space in left else spaces
    patches = [] if Source.tactile in left else patches
    wrist = [] if Source.wrist in left else wrist
    return gathered.model_copy(
        update={
            "gripper_free_space": [*gathered.gripper_free_space, *spaces],
            "tactile": TactileReading(patches=[*gathered.tactile.patches, *patches]),
            "wrist": [*gathered.wrist, *wrist],
        }
    )


def new_evidence(
    before: RunCheckpoint, after: RunCheckpoint, sources: list[Source]
) -> list[Source]:
    """The sources a completion from `sources` uses that `after` holds more of than `before`."""
    count = {
        Source.gripper_free_space: lambda c: len(c.gripper_free_space),
        Source.tactile: lambda c: len(c.tactile.patches),
        Source.wrist: lambda c: len(c.wrist),
    }
    return [s for s, n in count.items() if s in sources and n(after) > n(before)]


def confirms(gathered: RunCheckpoint, added: list[Source], free_space: PointCloud) -> bool:
    """Whether a grasp that `added` these sources only confirmed O_{r-1} (`gathered.mesh`):
    the hand's free space alone, none of it inside the shape. A bound the shape already meets
    leaves the best shape where it was; completed again, it would move only by the fit's own
    variation, and cost a completion."""
    if added != [Source.gripper_free_space] or not len(gathered.mesh.faces):
        return False
    shape = trimesh.Trimesh(gathered.mesh.vertices, gathered.mesh.faces, process=False)
    return not occupied(raycasting_scene(shape), free_space.points).any()


def kept_shape(gathered: RunCheckpoint, seed: int, points: int = 3000) -> CompletionResult:
    """The last completion again, as a completion's result, for a grasp that added nothing
    to complete from, or only `confirms` it: a shape changes only when its evidence does (the
    same evidence completed again from its own latent moved the strawberry's shape by 0.34 mm
    in the bench)."""
    mesh = trimesh.Trimesh(gathered.mesh.vertices, gathered.mesh.faces, process=False)
    cloud, faces = trimesh.sample.sample_surface(mesh, points, seed=seed)
    return CompletionResult(
        mesh=gathered.mesh,
        cloud=PointCloud(frame=CANONICAL, points=cloud, normals=mesh.face_normals[faces]),
        latent=gathered.latent,
        offset=gathered.offset,
        method="igr",
        watertight=True,
        timing=Timing(total_s=0.0),
    )


def moved(mesh: TriangleMesh, pose: Pose, frame: str = "world") -> TriangleMesh:
    """The mesh with every vertex moved by `pose` (p_now = T_r · p_canonical)."""
    matrix = pose.matrix()
    vertices = transformed(mesh.vertices, matrix)
    return TriangleMesh(frame=frame, vertices=vertices, faces=mesh.faces)


def pressed_onto_table(mesh: TriangleMesh) -> TriangleMesh:
    """The mesh (world frame) with every vertex below the table (z < 0) pressed up onto it. A
    completion's bottom is a guess (flat, on the table it stood on); once the object tipped,
    the pose that places its seen surface puts that bottom into the table, where no object can
    be, and a planner world would push the object out of it at every trial."""
    vertices = mesh.vertices.copy()
    vertices[:, 2] = np.maximum(vertices[:, 2], 0.0)
    return mesh.model_copy(update={"vertices": vertices})


def in_canonical(world: Pose, pose: Pose) -> Pose:
    """A world pose in the canonical frame: T_r^-1 · world."""
    return Pose.from_matrix(np.linalg.inv(pose.matrix()) @ world.matrix())


@dataclass(frozen=True)
class Doubts:
    """Where a grasp's evidence goes in the canonical frame, and why some of it cannot."""

    closed: Pose | None = None
    """T_r with the hand closed: where the object was when the closed hand sensed it (the
    object moves as the hand closes); None when that cannot be trusted"""
    pose: list[str] = field(default_factory=list)
    """why T_r (before the grasp) is doubtful: the wrist view, taken then, is left out"""
    sensed: list[str] = field(default_factory=list)
    """why the pose with the hand closed is doubtful: what the closed hand sensed is left out"""
    shift_m: float | None = None
    """the largest displacement of the object's points while the hand closed, when `closed`"""

    def left_out(self, sensed: list[Source], wrist: list[Source]) -> LeftOut | None:
        """What of `sensed` (with the hand closed) and `wrist` (before) is left out, and why."""
        sources: list[Source] = []
        reasons: list[str] = []
        for kept, doubts in ((sensed, self.sensed), (wrist, self.pose)):
            if kept and doubts:
                sources, reasons = [*sources, *kept], [*reasons, *doubts]
        return LeftOut(sources=sources, reasons=reasons) if sources else None


def grasp_doubts(
    canonical: np.ndarray,
    pose: Pose,
    tracked: TrackResult | None,
    closed: TrackResult | str,
    limits: EvidenceLimits | None = None,
) -> Doubts:
    """Judge the poses that place one grasp's evidence in the canonical frame.

    `canonical`: the object's canonical points; `pose`: T_r, tracked before the grasp by
    `tracked` (None when T_r is exact: the first attempt, or just seen anew, when the
    canonical frame is the world at that capture); `closed`: the object tracked with the hand
    closed on it (ICP from T_r), or why that failed; `limits`: `EvidenceLimits()` if None.
    """
    limits = limits or EvidenceLimits()
    before = pose_doubts(tracked, limits)
    if isinstance(closed, str):
        return Doubts(
            None,
            before,
            [
                f"the object could not be tracked with the hand closed "
                f"({closed}): where it was then is unknown"
            ],
        )
    # judged here, not by tracking's `ok`: the hand hides part of the object, so fitness says
    # little; the view, which sees past a wrongly placed object, says more
    after = _fit_doubts("the pose with the hand closed", closed, limits, limits.min_fitness_closed)
    if after:
        return Doubts(None, before, after)
    return Doubts(closed.pose, before, [], shift_between(canonical, pose, closed.pose))


def pose_doubts(tracked: TrackResult | None, limits: EvidenceLimits) -> list[str]:
    """Why T_r, tracked by `tracked`, cannot place evidence taken before the grasp (a wrist
    view); none when T_r is exact (`tracked` None)."""
    return [] if tracked is None else _fit_doubts("T_r", tracked, limits, limits.min_fitness)


def _fit_doubts(
    name: str,
    track: TrackResult,
    limits: EvidenceLimits,
    min_fitness: float,
) -> list[str]:
    doubts = []
    if track.fitness < min_fitness:
        doubts.append(
            f"{name} fits poorly: ICP fitness {track.fitness:.2f} (evidence needs "
            f"≥ {min_fitness:.2f})"
        )
    if track.rmse_m > limits.max_rmse_m:
        doubts.append(
            f"{name} fits poorly: ICP RMSE {track.rmse_m * 1e3:.1f} mm (evidence "
            f"needs ≤ {limits.max_rmse_m * 1e3:.1f} mm)"
        )
    if track.seen_through > limits.max_seen_through:
        doubts.append(
            f"the view contradicts {name}: the camera sees through "
            f"{track.seen_through:.0%} of the object so placed (evidence allows "
            f"{limits.max_seen_through:.0%})"
        )
    return doubts


def shift_between(points: np.ndarray, before: Pose, after: Pose) -> float:
    """The largest distance any of `points` (canonical) moves from `before` to `after`."""
    difference = after.matrix() - before.matrix()
    return float(np.linalg.norm(transformed(points, difference), axis=1).max())
