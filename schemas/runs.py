"""Runs of Algorithm 2: the request, its recorded iterations, its status and shape updates."""

from __future__ import annotations

from enum import StrEnum
from typing import Literal, Self

from pydantic import Field, field_validator, model_validator

from .base import Message, Timing
from .camera import CameraPlacement, CameraView
from .completion import Latent
from .geometry import PointCloud, Pose, TriangleMesh
from .grasp import GraspCandidate, GripperRef
from .robot import MAX_OBJECTS, ArmName, DepthModel, ObjectFile, PlacedObject, SceneRequest
from .sensing import FreeSpace, TactileReading


class Source(StrEnum):
    """Information that may feed shape completion."""

    visual = "visual"
    camera_free_space = "camera_free_space"
    gripper_free_space = "gripper_free_space"
    tactile = "tactile"
    wrist = "wrist"
    far_side = "far_side"
    """the wrist camera's look at the object from the side the table camera cannot see,
    after an attempt that did not hold it, and before the touches of `explore`"""


DEFAULT_SOURCES = (
    Source.visual,
    Source.camera_free_space,
    Source.gripper_free_space,
    Source.tactile,
    Source.far_side,
)
"""What a run feeds its completions unless asked otherwise (`POST /runs`, `shapegrasp run`)."""


class RunState(StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def terminal(self) -> bool:
        return self in (RunState.succeeded, RunState.failed, RunState.cancelled)


class EvidenceLimits(Message):
    """How well a tracked pose must fit for a grasp's evidence to be moved with it into the
    canonical frame; evidence placed by a worse pose is left out."""

    min_fitness: float = Field(
        0.8,
        ge=0.0,
        le=1.0,
        description="ICP fitness (share of the canonical cloud matched) of T_r, tracked before "
        "the grasp, for the wrist view; tracking gives up below 0.6, enough to plan on but not "
        "to place evidence with",
    )
    min_fitness_closed: float = Field(
        0.3,
        ge=0.0,
        le=1.0,
        description="ICP fitness of the pose tracked with the hand closed, for what the closed "
        "hand sensed: the hand hides part of the object (0.45–1.0 for right poses in "
        "simulation, so fitness alone does not tell)",
    )
    max_rmse_m: float = Field(
        0.0025, gt=0.0, le=0.1, description="ICP inlier RMSE of either pose, m"
    )
    max_seen_through: float = Field(
        0.04,
        ge=0.0,
        le=1.0,
        description="share of the object's points, placed by either pose, that the camera sees "
        "through (`TrackResult.seen_through`); in 40 replayed Barrett grasps, 0 for every "
        "closed-hand pose within 5 mm of the truth, 0.09–0.97 for most poses 17–270 mm off",
    )


class RunRequest(Message):
    """One grasp-and-complete run in the simulated world (body of `POST /runs`)."""

    object: ObjectFile
    gripper: GripperRef = "robotiq_2f85"
    arm: ArmName = Field(
        ArmName.kuka_iiwa,
        description="the simulated arm that carries the hand, as on a real robot (none: the "
        "hand alone, for studies of the hand)",
    )
    max_iters: int = Field(5, ge=1, le=20, description="R, the most grasp attempts")
    explore: int = Field(
        0,
        ge=0,
        le=10,
        description="touches after the hold, for the best shape: the object is set down, the "
        "wrist camera looks at its far side, and each touch closes the hand where the shape "
        "is least certain, senses, opens and backs away (0: the run ends once the object is "
        "held)",
    )
    sources: list[Source] = Field(
        default_factory=lambda: list(DEFAULT_SOURCES),
        min_length=1,
        max_length=len(Source),
        description="what feeds completion, each once; `visual` always (O_0 is completed from "
        "the camera)",
        json_schema_extra={"uniqueItems": True, "contains": {"const": Source.visual.value}},
    )
    seed: int = Field(0, ge=0, le=2**31 - 1)
    planner_samples: int = Field(
        60, ge=1, le=20_000, description="surface points the planner samples per iteration"
    )
    planner_min_candidates: int = Field(
        100,
        ge=0,
        le=20_000,
        description="the planner samples more points until this many candidates survive "
        "rejection (small and flat objects lose most to the table)",
    )
    planner_first_k: int | None = Field(
        5, ge=1, description="plan until k good grasps are known (None: simulate every candidate)"
    )
    planner_rotations: int = Field(
        4,
        ge=1,
        le=16,
        description="turns about each approach axis that the planner scores by how the fingers "
        "would close; it simulates the best of each surface point (a top grasp of a long, flat "
        "object closes across it, not along it)",
    )
    planner_robust_trials: int = Field(
        6,
        ge=0,
        le=32,
        description="trials from perturbed palm poses (3 mm, 3°) of each of the best feasible "
        "grasps; the run executes the one that holds in the most (0: the best-ranked)",
    )
    variants: bool = Field(
        False, description="also complete once per ablation variant at every iteration (bench)"
    )
    plan_on_ground_truth: bool = Field(
        False, description="simulation baseline: plan on the true mesh (the planner's bound)"
    )
    failing_lifts: int = Field(
        0, ge=0, le=20, description="simulation test hook: the first N lifts lose the grip"
    )
    toppling_grasps: int = Field(
        0,
        ge=0,
        le=20,
        description="simulation test hook: the first N grasps' approach knocks the object over",
    )
    dropping_carries: int = Field(
        0,
        ge=0,
        le=20,
        description="simulation test hook: the first N carries to the drop zone lose the grip",
    )
    object_position: tuple[float, float] = Field((0.0, 0.0), description="x, y on the table, m")
    object_yaw: float = Field(0.0, ge=-6.2832, le=6.2832, description="rad about z")
    others: list[PlacedObject] = Field(
        default_factory=list,
        max_length=MAX_OBJECTS - 1,
        description="more objects on the simulated table: each where its position says, or "
        "placed apart from the rest by a seeded rule",
    )
    target: int | Literal["all"] = Field(
        1,
        description="which object to grasp, by the id perception gives it at the first view "
        "(1 is the object nearest the workspace's centre, 2 the next, ...; the run's status "
        "lists them), or all: clear the table, one object after another, each set down in "
        "the drop zone",
    )
    drop_zone: tuple[float, float] = Field(
        (0.15, -0.55),
        description="x, y, m, where a run that clears the table sets each object down: by "
        "default a bin beside the table's edge (objects seen there later are not on the "
        "table to clear)",
    )
    camera_aim: tuple[float, float] | None = Field(
        None,
        description="x, y on the table that the simulated table camera looks at first, m "
        "(None: the object's position)",
    )
    depth: DepthModel = Field(
        DepthModel.perfect,
        description="the simulated cameras' depth: perfect, or active_stereo (RealSense "
        "D435-like noise, dropouts and no return at grazing angles)",
    )
    camera: CameraPlacement | None = Field(
        None,
        description="where the simulated table camera stands and how it projects, as a camera "
        "file holds it: look-at (eye, target, fov_deg, width, height) or K and pose (None: "
        "0.6 m from the object and 0.3 m up, looking at it)",
    )
    evidence: EvidenceLimits = Field(
        default_factory=EvidenceLimits,
        description="a grasp's evidence is left out when the pose that places it fits worse",
    )
    time_limit_s: float = Field(
        600.0,
        gt=0.0,
        le=86_400.0,
        description="s the run may take; `target: all` may take this long for each object of "
        "the request (`time_limit`)",
    )
    ready_wait_s: float = Field(
        120.0,
        ge=0.0,
        le=3600.0,
        description="how long a run that starts waits for every service it needs to be ready "
        "(a cluster still starting); then it fails, naming the missing ones",
    )
    service_wait_s: float = Field(
        60.0,
        ge=0.0,
        le=3600.0,
        description="how long to wait for a restarted instance when perception, completion or "
        "the planner is gone, as a supervisor restarts it (robot motions are never re-sent); "
        "0 fails the run at once, naming the service",
    )

    @field_validator("sources")
    @classmethod
    def _distinct_sources(cls, sources: list[Source]) -> list[Source]:
        if len(set(sources)) != len(sources):
            raise ValueError(f"sources repeat: {[s.value for s in sources]}")
        if Source.visual not in sources:
            raise ValueError("sources must include 'visual': O_0 is completed from the camera")
        return sources

    @model_validator(mode="after")
    def _one_camera_placement(self) -> Self:
        if self.camera is not None and self.camera_aim is not None:
            raise ValueError("give camera or camera_aim, not both: the camera says where it looks")
        return self

    @model_validator(mode="after")
    def _target_on_the_table(self) -> Self:
        if isinstance(self.target, int) and not 1 <= self.target <= MAX_OBJECTS:
            raise ValueError(f"target must be an object id from 1 to {MAX_OBJECTS}, or 'all'")
        if self.explore and self.several:
            raise ValueError("explore touches a lone object: a run with several has none")
        return self

    @property
    def several(self) -> bool:
        """Whether the run deals with several objects: it sees every one, tracks each by its
        id, and plans around the others."""
        return bool(self.others) or self.target != 1

    @property
    def time_limit(self) -> float:
        """s the whole run may take: `time_limit_s`, once for each object when it clears the
        table (five objects take five times as long as one)."""
        return self.time_limit_s * (1 + len(self.others) if self.target == "all" else 1)

    def scene(self) -> SceneRequest:
        """The simulated scene this run starts from."""
        return SceneRequest(
            object=self.object,
            position=self.object_position,
            yaw=self.object_yaw,
            others=self.others,
            gripper=self.gripper,
            arm=self.arm,
            seed=self.seed,
            camera_aim=self.camera_aim,
            camera=self.camera,
            depth=self.depth,
            failing_lifts=self.failing_lifts,
            toppling_grasps=self.toppling_grasps,
            dropping_carries=self.dropping_carries,
        )


class ShapeMetrics(Message):
    """Shape quality against ground truth (lengths in millimetres)."""

    chamfer_mm: float = Field(ge=0.0)
    hausdorff_mm: float = Field(ge=0.0)
    jaccard: float = Field(ge=0.0, le=1.0)
    precision: float = Field(ge=0.0, le=1.0)
    recall: float = Field(ge=0.0, le=1.0)
    f1: float = Field(ge=0.0, le=1.0)


class CompletionRecord(Message):
    """One completed shape of a run: where its files are and how good it is."""

    mesh: str = Field(description="path of the OBJ")
    cloud: str | None = Field(None, description="path of the PLY point cloud")
    sources: list[Source]
    metrics: ShapeMetrics | None = None
    variants: dict[str, ShapeMetrics] = Field(
        default_factory=dict, description="metrics of each ablation variant's completion"
    )


class LeftOut(Message):
    """Evidence of one grasp that no completion uses: the pose that would place it in the
    canonical frame is doubtful."""

    sources: list[Source] = Field(
        min_length=1, max_length=len(Source), description="what of this grasp is left out"
    )
    reasons: list[str] = Field(min_length=1, max_length=8)


class IterationRecord(Message):
    """Attempt r of a run, recorded as it happens."""

    iteration: int = Field(ge=1)
    object_id: int = Field(1, ge=1, description="the object it grasps (`ObjectRecord`)")
    touch: bool = Field(
        False,
        description="a touch after the hold (`RunRequest.explore`): a grasp chosen for what its "
        "contacts would teach about the shape, never lifted; it is not an attempt",
    )
    grasp_success: bool | None = None
    grasp: GraspCandidate | None = None
    planned: list[GraspCandidate] = Field(default_factory=list, max_length=20)
    robustness: list[float] = Field(
        default_factory=list,
        max_length=32,
        description="of the best feasible grasps, best-ranked first, the share of perturbed "
        "trials that held, up to the first that held in all, then those of `robust_search`'s "
        "plan; `grasp` is the first with the highest. A grasp's trials stop once it cannot beat "
        "the highest before it: its share is of the trials done",
    )
    robust_search: str | None = Field(
        None,
        max_length=1024,
        description="why the attempt planned once more for a grasp that holds in every "
        "perturbed trial (none of its plan's best feasible grasps did), and what it tried",
    )
    contact: bool | None = Field(None, description="the closed hand touched the object")
    note: str | None = Field(None, max_length=1024, description="why no grasp was tried, etc.")
    plan_change: str | None = Field(
        None,
        max_length=1024,
        description="how this attempt's (last) plan differs from the default one, and why",
    )
    replanned: str | None = Field(
        None,
        max_length=1024,
        description="what the attempt's plans before its last found, when they found no "
        "feasible grasp ('; then ' between two): the attempt planned again, as `plan_change` "
        "says",
    )
    track_fitness: float | None = Field(None, ge=0.0, le=1.0, description="ICP fitness of T_r")
    relocated: bool = Field(
        False,
        description="the first view no longer registered, but the new view fits O_{r-1}: "
        "T_r is that fit, and the run keeps its frame and evidence",
    )
    resegmented: bool = Field(False, description="tracking failed: seen and segmented anew")
    grasp_shift_m: float | None = Field(
        None,
        ge=0.0,
        description="how far the object moved while the hand closed: the largest displacement "
        "of its points between the poses tracked before and after closing, m (what the closed "
        "hand sensed is placed with the latter)",
    )
    left_out: LeftOut | None = Field(None, description="this grasp's evidence not used, and why")
    neighbours_moved_m: float | None = Field(
        None,
        ge=0.0,
        description="simulation, with several objects: how far the grasp, its lift and, once "
        "held, setting the object down in the drop zone moved the other objects, the most of "
        "any, m",
    )
    far_side_points: int = Field(
        0,
        ge=0,
        description="of the object seen by the wrist camera from its far side before the "
        "attempt planned (after a failed attempt, and before the first touch: "
        "`Source.far_side`)",
    )
    far_side_mesh: str | None = Field(
        None,
        description="path of O_{r-1} completed again with that view: the shape the attempt "
        "planned on (`mesh` too when no grasp followed)",
    )
    tactile_points: int = Field(0, ge=0)
    free_space_points: int = Field(0, ge=0)
    input_points: int = Field(0, ge=0, description="points the re-completion was given")
    mesh: str | None = Field(None, description="path of O_r, the attempt's last shape")
    metrics: ShapeMetrics | None = None
    variants: dict[str, ShapeMetrics] = Field(
        default_factory=dict, description="metrics of each ablation variant's completion"
    )
    timing: Timing = Field(default_factory=lambda: Timing(total_s=0.0))


class ObjectRecord(Message):
    """One object a run with several (`RunRequest.several`) found on the table."""

    object_id: int = Field(ge=1, description="perception's id, kept across views")
    centre: tuple[float, float, float] = Field(
        description="the centre of its points at the last view that saw it, world, m"
    )
    points: int = Field(ge=0, description="of its cloud at that view")
    success: bool | None = Field(
        None,
        description="held (and, clearing the table, set down in the drop zone); None "
        "before its turn",
    )
    attempts: int = Field(0, ge=0)
    mesh: str | None = Field(None, description="path of its latest shape (OBJ)")
    metrics: ShapeMetrics | None = Field(None, description="of that shape, in simulation")
    initial: ShapeMetrics | None = Field(None, description="of O_0, its view's completion")
    hull: ShapeMetrics | None = Field(None, description="of its view's convex hull")
    note: str | None = Field(None, max_length=1024, description="what became of it, when not held")
    truth_index: int | None = Field(
        None, ge=0, description="simulation: which object of the scene it is (0: `object`)"
    )
    placed: bool | None = Field(
        None,
        description="simulation: once held, whether it came to rest in the drop zone (within "
        "10 cm, or below the table top: in the bin beside it)",
    )


class RunStatus(Message):
    """Everything known about a run (`GET /runs/{id}`)."""

    run_id: str
    state: RunState
    success: bool | None = None
    request: RunRequest
    created_at: float
    updated_at: float
    started_at: float | None = Field(None, description="when an orchestrator began it")
    initial: CompletionRecord | None = None
    iterations: list[IterationRecord] = Field(default_factory=list)
    objects: list[ObjectRecord] = Field(
        default_factory=list, description="with several objects: each one found, by id"
    )
    error: str | None = None
    timing: Timing = Field(default_factory=lambda: Timing(total_s=0.0))
    viewer: str | None = Field(None, description="URL of the live 3D view, when a viewer runs")


class RunSubmission(Message):
    """The control plane hands a stored run to an orchestrator."""

    run_id: str = Field(min_length=1, max_length=64)
    request: RunRequest


class RunAccepted(Message):
    run_id: str
    orchestrator: str = Field(description="instance id of the orchestrator that took the run")
    queue_position: int = Field(ge=0)


class RunRef(Message):
    run_id: str = Field(min_length=1, max_length=64)


class ShapeUpdate(Message):
    """Published on `shapegrasp/runs/{run_id}/shape` after every completion (and, for a run
    with several objects, on `shapegrasp/runs/{run_id}/objects/{object_id}/shape`)."""

    run_id: str
    object_id: int = Field(1, ge=1, description="which object's shape")
    iteration: int = Field(ge=0, description="0 for the visual-only O_0")
    restart: bool = Field(
        False, description="seen anew after tracking failed: O_iteration in a new canonical frame"
    )
    sources: list[Source]
    mesh: TriangleMesh
    cloud: PointCloud = Field(description="points sampled on the mesh")
    camera_cloud: PointCloud | None = Field(None, description="v_init, the camera's view")
    tactile: PointCloud | None = Field(None, description="every tactile patch so far")
    free_space: PointCloud | None = Field(None, description="the gripper's free space so far")
    grasps: list[Pose] = Field(default_factory=list, max_length=20, description="top planned")
    executed: Pose | None = Field(None, description="the grasp executed in this iteration")
    metrics: ShapeMetrics | None = None
    depth: DepthModel | None = Field(
        None, description="the simulated camera's depth model (None: a real camera)"
    )
    object_pose: Pose = Field(
        default_factory=Pose,
        description="T_r: the canonical frame in the world at this attempt (the world frame "
        "at the object's view: identity for O_0)",
    )


class RunCheckpoint(Message):
    """What a run has gathered, in the canonical frame, stored after each finished iteration:
    another orchestrator process resumes the run from it."""

    run_id: str
    iteration: int = Field(ge=0, description="the last finished iteration (0: O_0 is done)")
    object_id: int = Field(1, ge=1, description="the object it gathers about")
    neighbours: PointCloud | None = Field(
        None, description="what the first capture saw of the other objects, canonical frame"
    )
    visual: PointCloud = Field(description="v_init, the canonical cloud of the first capture")
    camera: CameraView | None = Field(
        None, description="the camera of that capture (its optical frame in the canonical frame)"
    )
    wrist: list[PointCloud] = Field(default_factory=list)
    far_side: list[PointCloud] = Field(
        default_factory=list,
        description="the wrist camera's views from the far side, one after each failed "
        "attempt and before the touches",
    )
    far_side_cameras: list[CameraView] = Field(
        default_factory=list,
        description="the camera of each of `far_side`, in the canonical frame",
    )
    tactile: TactileReading = Field(default_factory=TactileReading)
    gripper_free_space: list[FreeSpace] = Field(default_factory=list)
    mesh: TriangleMesh = Field(description="O_r, the latest completion")
    latent: Latent | None = None
    offset: tuple[float, float] | None = None
    ground_truth: TriangleMesh | None = Field(None, description="simulation only, canonical")
    fruitless: list[str] = Field(
        default_factory=list,
        description="why each of the latest tries taught nothing (a plan without a feasible "
        "grasp, or a grasp without contact), in a row: the next plan is a rung higher on the "
        "ladder of plans",
    )
    failed_grasps: list[Pose] = Field(
        default_factory=list,
        description="the palm poses of the grasps that did not hold, since the object was last "
        "seen anew: later plans pass over grasps that repeat them",
    )
    touched: list[Pose] = Field(
        default_factory=list,
        description="the palm poses of the touches after the hold, since the object was last "
        "seen anew: later touches pass over grasps that repeat them",
    )
