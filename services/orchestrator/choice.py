"""Which grasp an attempt executes: a plan on the shape at its current pose that simulates only
the candidates the robot can execute (its checks come first), passing over grasps that repeat
one that failed, a wider plan after a try that taught nothing, and the most robust of the best
feasible grasps in perturbed trials."""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from itertools import islice

import numpy as np
import trimesh

from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    ArmName,
    CompletionRequest,
    GraspCandidate,
    GraspRequest,
    IterationRecord,
    PlanJob,
    PlannerParams,
    Pose,
    RunCheckpoint,
    RunRequest,
    Stage,
    TriangleMesh,
)
from shapegrasp.services.orchestrator.control import RunControl
from shapegrasp.services.orchestrator.evidence import (
    CANONICAL,
    in_canonical,
    merged,
    moved,
    pressed_onto_table,
)
from shapegrasp.services.orchestrator.probing import probe_values
from shapegrasp.services.planner.board import Refusal
from shapegrasp.services.planner.robustness import most_robust

PLANNED_KEPT = 20
ROBUST_GRASPS = 5
"""the best feasible grasps whose robustness decides which one is executed"""
WIDER = 3
"""after a try that taught nothing, the next plan samples this many times the surface points
and waits for this many times the good grasps"""
REPLAN_SEED = 500
"""added to an attempt's planner seed for each plan after its first, which samples the
surface anew"""
PLAN_NAMES = ("", ", second plan", ", third plan")
"""how a try names which of its attempt's plans it was (the ladder has three rungs)"""
ROBUST_SEARCH_SEED = 900
"""added to a plan's seed for the plan that searches it for a more robust grasp"""
KINDS_SAID = 3
"""the kinds of refusal a note names; the others it counts"""
KIND_CHARACTERS = 100
REPEAT_DISTANCE = 0.03
"""a planned palm pose this close to that of a grasp that failed (m, canonical frame) ..."""
REPEAT_ANGLE = np.radians(30.0)
"""... with an approach axis this close to its approach repeats it: the next attempt passes
over it (a slip of the object or a palm error of a few mm would fail it the same way)"""


def repeats(grasp: Pose, failed: list[Pose]) -> bool:
    """Whether the palm pose `grasp` repeats any of the `failed` ones (the same frame)."""
    palm = grasp.matrix()
    for other in failed:
        before = other.matrix()
        near = np.linalg.norm(palm[:3, 3] - before[:3, 3]) < REPEAT_DISTANCE
        if near and palm[:3, 2] @ before[:3, 2] > np.cos(REPEAT_ANGLE):
            return True
    return False


@dataclass(frozen=True)
class Planning:
    """What one plan is made on, and how it differs from the default plan."""

    mesh: TriangleMesh
    """canonical frame"""
    samples: int
    first_k: int | None
    change: str | None
    widens: bool
    """a plan after this one, should it find nothing, would differ"""


def planning(run: RunControl, gathered: RunCheckpoint, fruitless: list[str]) -> Planning:
    """The plan after `fruitless` tries in a row that taught nothing (a plan without a
    feasible grasp, or a grasp without contact), a rung of a ladder: none, the default plan;
    one, more samples and more good grasps to check; two or more, that on the convex hull of
    what the cameras saw (the table camera's view, and the far-side views), which passes
    through the views where the completion may have bloated it (on the true mesh, the wider
    plan is the top)."""
    q = run.request
    mesh, shape = gathered.mesh, "the latest completion"
    top = 1 if q.plan_on_ground_truth else 2
    if q.plan_on_ground_truth:
        if gathered.ground_truth is None:
            raise InvalidRequest("plan_on_ground_truth needs a robot that knows the truth")
        mesh, shape = gathered.ground_truth, "the true mesh"
    if not fruitless:
        return Planning(mesh, q.planner_samples, q.planner_first_k, None, widens=True)
    samples, first_k = wider(q)
    if len(fruitless) >= 2 and not q.plan_on_ground_truth:
        seen = merged([gathered.visual, *gathered.far_side], CANONICAL)
        hull = CompletionRequest(cloud=seen, method="convex_hull")
        views = "the view" if not gathered.far_side else "the views"
        mesh, shape = run.services.complete(hull).mesh, f"the convex hull of {views}"
    tries = "1 try" if len(fruitless) == 1 else f"{len(fruitless)} tries"
    why = f"{tries} taught nothing ({fruitless[-1]})"
    change = f"{why}: planned on {shape} with {samples} surface samples"
    return Planning(mesh, samples, first_k, change, widens=len(fruitless) < top)


def wider(request: RunRequest) -> tuple[int, int | None]:
    """The surface samples and good grasps of a wider plan: `WIDER` times the request's."""
    first_k = request.planner_first_k
    return request.planner_samples * WIDER, None if first_k is None else first_k * WIDER


def plan_and_choose(
    run: RunControl,
    r: int,
    gathered: RunCheckpoint,
    pose: Pose,
    record: IterationRecord,
    look: Callable[[RunCheckpoint], RunCheckpoint] | None = None,
) -> tuple[GraspCandidate | None, list[str], RunCheckpoint]:
    """The best grasp the robot finds feasible on the mesh at its current pose, the tries of
    this attempt that taught nothing, and what was gathered. While the plan has none and the
    next rung of the ladder plans differently, the attempt plans again that way at once:
    nothing was touched, so a lost attempt would only have led to that plan an attempt later.
    Before its second plan, the attempt may `look` once (the far side, `RunLoop._far_side`):
    a look that added a view (it returns a new checkpoint, its ladder at the foot) has the
    next plan made on the shape completed with it."""
    tried: list[str] = []
    for index in range(len(PLAN_NAMES)):
        fruitless = [*gathered.fruitless, *tried]
        grasp, widens = plan_once(run, r, gathered, pose, fruitless, index, record)
        if grasp is not None:
            return grasp, tried, gathered
        tried.append(f"attempt {r}{PLAN_NAMES[index]}: {record.note}")
        seen = gathered if look is None else look(gathered)
        look = None  # once per attempt
        if seen is not gathered:  # a new view: the next plan is made on its shape
            gathered, tried = seen, []
        elif not widens:
            break
        if index + 1 < len(PLAN_NAMES):  # another plan follows
            note = record.note
            record.replanned = note if index == 0 else f"{record.replanned}; then {note}"
    return None, tried, gathered


def plan_once(
    run: RunControl,
    r: int,
    gathered: RunCheckpoint,
    pose: Pose,
    fruitless: list[str],
    index: int,
    record: IterationRecord,
) -> tuple[GraspCandidate | None, bool]:
    """One plan (the rung after `fruitless`; `index`: which of the attempt's plans, 0 for its
    first) and the robot's checks of its grasps: the best feasible grasp or None, with why in
    the record's note; and whether a plan after this one would differ. An early answer waits for
    `first_k` grasps that are good and feasible, so a robot that refuses the first good ones
    (out of its arm's reach) lets the plan go on."""
    checks = RobotChecks(run)

    def fresh(grasp: GraspCandidate) -> bool:
        return not repeats(in_canonical(grasp.pose, pose), gathered.failed_grasps)

    def usable(grasp: GraspCandidate) -> bool:
        return fresh(grasp) and checks.feasible(grasp)

    with run.stage(Stage.plan, r):
        plan = planning(run, gathered, fruitless)
        if plan.change:
            record.plan_change = plan.change
            run.info(f"attempt {r} plans differently: {plan.change}", iteration=r)
        job = plan_job(run, r, plan, pose, index)
        planned = run.services.plan(job, usable, checks.first())
    record.planned = planned.grasps[:PLANNED_KEPT]
    good = [g for g in planned.grasps if g.quality > 0]
    new = [g for g in good if fresh(g)]
    repeated = len(good) - len(new)
    if repeated:
        run.info(
            f"attempt {r} passes over {repeated} planned grasps that repeat a grasp that failed "
            f"(within {REPEAT_DISTANCE * 100:.0f} cm and {np.degrees(REPEAT_ANGLE):.0f}°)",
            iteration=r,
        )
    with run.stage(Stage.check, r):
        feasible = list(islice(filter(checks.feasible, new), ROBUST_GRASPS))
    if feasible:
        record.note = None
        return most_robust_of(run, r, job, feasible, checks, usable, record), plan.widens
    record.note = planned.reason or (
        f"no feasible grasp: {len(good)} of {planned.candidates_simulated} simulated "
        "candidates held the object"
        + (f", {repeated} repeating a grasp that failed" if repeated else "")
        + checks.said()
    )
    run.info(record.note, iteration=r)
    return None, plan.widens


def plan_job(run: RunControl, r: int, plan: Planning, pose: Pose, index: int = 0) -> PlanJob:
    """The planner job of attempt r's plan `index` (0 for its first) on `plan`'s mesh at the
    object's pose `pose`."""
    q = run.request
    return PlanJob(
        job_id=f"{run.run_id}-{r}" + (f"-{index + 1}" if index else ""),
        mesh=pressed_onto_table(moved(plan.mesh, pose)),
        gripper=q.gripper,
        obstacles=run.obstacles(),
        params=PlannerParams(
            samples=plan.samples,
            min_candidates=q.planner_min_candidates,
            rotations=q.planner_rotations,
            seed=q.seed * 1000 + r + REPLAN_SEED * index,
        ),
        first_k=plan.first_k,
    )


def plan_touch(
    run: RunControl, r: int, gathered: RunCheckpoint, pose: Pose, record: IterationRecord
) -> GraspCandidate | None:
    """The grasp of touch r (`RunRequest.explore`): of the planned grasps that close on the
    shape (q > 0) and that the robot finds feasible, the one whose fingers would touch the
    least certain part of it (`probing`); the plan simulates every candidate, since the
    touch is chosen by what it would teach, not by its rank. None, with why in the record's
    note, when the robot can do none."""
    checks = RobotChecks(run)
    with run.stage(Stage.plan, r):
        plan = planning(run, gathered, [])
        job = plan_job(run, r, plan, pose).model_copy(update={"first_k": None})
        planned = run.services.plan(job, refusal=checks.first())
    record.planned = planned.grasps[:PLANNED_KEPT]
    closing = [(g, in_canonical(g.pose, pose)) for g in planned.grasps if g.quality > 0]
    fresh = [(g, palm) for g, palm in closing if not repeats(palm, gathered.touched)]
    good, palms = [g for g, _ in fresh], [palm for _, palm in fresh]
    views = [gathered.visual, *gathered.far_side, *gathered.wrist]
    observed = merged([*views, *(p.patch for p in gathered.tactile.patches)]).points
    shape = trimesh.Trimesh(gathered.mesh.vertices, gathered.mesh.faces, process=False)
    distances = [g.approach_distance for g in good]
    values = probe_values(shape, observed, palms, distances, run.request.seed)
    ranked = sorted(zip(values, good, strict=True), key=lambda vg: -vg[0])
    with run.stage(Stage.check, r):
        chosen = next(((v, g) for v, g in ranked if checks.feasible(g)), None)
    if chosen is None:
        record.note = planned.reason or (
            f"touch {r}: no feasible grasp of {len(good)} that close on the shape and repeat "
            "no earlier touch" + checks.said()
        )
        run.info(record.note, iteration=r)
        return None
    value, grasp = chosen
    run.info(
        f"touch {r} closes where {value:.0%} of what its fingers reach is unobserved (the "
        f"least certain of {len(good)} grasps that close on the shape; the best-ranked "
        f"reaches {values[0]:.0%})",
        iteration=r,
    )
    return grasp


def most_robust_of(
    run: RunControl,
    r: int,
    job: PlanJob,
    feasible: list[GraspCandidate],
    checks: RobotChecks,
    usable: Callable[[GraspCandidate], bool],
    record: IterationRecord,
) -> GraspCandidate:
    """Of the best feasible grasps (best-ranked first), the first that holds in the most trials
    from perturbed palm poses: one trial of chaotic contact physics may hold by luck. They
    are tried in rank order until one holds in every trial, which no later one can beat; when
    none does, those of a wider plan are tried too (`searched_further`)."""
    trials = run.request.planner_robust_trials
    if trials == 0:
        return feasible[0]
    with run.stage(Stage.verify, r):
        tried = tried_in_trials(run, job, feasible, record)
    if record.robustness[-1] < 1.0:
        tried += searched_further(run, r, job, checks, usable, record)
    shares = record.robustness
    chosen = most_robust(shares)
    if chosen:
        run.info(
            f"attempt {r} executes grasp {chosen + 1} of the {len(tried)} feasible grasps "
            f"tried: it held in {shares[chosen]:.0%} of {trials} perturbed trials, the "
            f"best-ranked one in {shares[0]:.0%}",
            iteration=r,
        )
    return tried[chosen]


def tried_in_trials(
    run: RunControl, job: PlanJob, grasps: list[GraspCandidate], record: IterationRecord
) -> list[GraspCandidate]:
    """The first of `grasps` (all of them, or up to the first that holds in every trial), each
    simulated from perturbed palm poses until it holds in all or can no longer beat the most
    robust of the record's (`given_up_after`); their shares are appended to the record's."""
    trials = run.request.planner_robust_trials
    tried: list[GraspCandidate] = []
    for grasp in grasps:
        to_beat = round(max(record.robustness) * trials) if record.robustness else -1
        share = run.services.robustness(job, grasp, trials, len(tried), to_beat)
        record.robustness.append(share)
        tried.append(grasp)
        if share == 1.0:
            break
    return tried


def searched_further(
    run: RunControl,
    r: int,
    job: PlanJob,
    checks: RobotChecks,
    usable: Callable[[GraspCandidate], bool],
    record: IterationRecord,
) -> list[GraspCandidate]:
    """The grasps of one more plan tried in perturbed trials, when none of `job`'s best
    feasible grasps held in all of its: on the same shape, from other surface points (a seed
    of its own), with `WIDER` times the default samples and good grasps: a grasp that holds
    in every perturbed trial holds on the robot far more often than one that does not."""
    samples, first_k = wider(run.request)
    search = job.model_copy(
        update={
            "job_id": f"{job.job_id}-robust",
            "first_k": first_k,
            "params": job.params.model_copy(
                update={"samples": samples, "seed": job.params.seed + ROBUST_SEARCH_SEED}
            ),
        }
    )
    why = (
        f"the most robust of the plan's {len(record.robustness)} best feasible grasps held in "
        f"{max(record.robustness):.0%} of {run.request.planner_robust_trials} perturbed "
        f"trials: planned once more with {samples} surface samples"
    )
    run.info(f"attempt {r} {why}", iteration=r)
    with run.stage(Stage.plan, r):
        planned = run.services.plan(search, usable, checks.first())
    with run.stage(Stage.check, r):
        good = (g for g in planned.grasps if g.quality > 0)
        more = list(islice(filter(usable, good), ROBUST_GRASPS))
    with run.stage(Stage.verify, r):
        tried = tried_in_trials(run, search, more, record)
    shares = record.robustness[-len(tried) :] if tried else []
    record.robust_search = f"{why}; its feasible grasps tried held in " + (
        ", ".join(f"{s:.0%}" for s in shares) if shares else "none: it had none"
    )
    return tried


class RobotChecks:
    """The robot's feasibility check of grasps, each asked once (a pose to 1 µm, as a planner
    worker hands back the pose it was leased)."""

    def __init__(self, run: RunControl) -> None:
        self.run = run
        self.reasons: dict[tuple, str | None] = {}

    def refusal(self, grasp: GraspCandidate) -> str | None:
        """The kind of the robot's refusal of `grasp` (`refusal_kind`), or None."""
        position, orientation = grasp.pose.position, grasp.pose.orientation
        key = (*np.round(position, 6), *np.round(orientation, 6), grasp.preshape)
        if key not in self.reasons:
            request = GraspRequest(pose=grasp.pose, preshape=grasp.preshape)
            check = self.run.services.check_grasp(request)
            self.reasons[key] = None if check.feasible else (check.reason or "no reason given")
        reason = self.reasons[key]
        return None if reason is None else refusal_kind(reason)

    def feasible(self, grasp: GraspCandidate) -> bool:
        return self.refusal(grasp) is None

    def first(self) -> Refusal | None:
        """The check a plan asks before its physics, where that pays: a hand on an arm is
        refused most candidates (out of the arm's reach, the arm against the table); the hand
        alone hardly any that the planner's own rejection left, so then only the plan's good
        grasps are asked (`usable`)."""
        return None if self.run.request.arm is ArmName.none else self.refusal

    def refusals(self) -> Counter[str]:
        """How many grasps were refused, by kind of refusal."""
        return Counter(refusal_kind(why) for why in self.reasons.values() if why is not None)

    def said(self) -> str:
        """What a note adds when the robot refused grasps: '; the robot refused N grasps:
        M × kind; ...', the `KINDS_SAID` most frequent kinds first, then how many of other
        kinds (a note stays short enough for the record); or nothing."""
        kinds = self.refusals().most_common()
        if not kinds:
            return ""
        said = [f"{n} × {kind}" for kind, n in kinds[:KINDS_SAID]]
        if others := kinds[KINDS_SAID:]:
            said.append(f"{sum(n for _, n in others)} of {len(others)} other kinds")
        return f"; the robot refused {sum(n for _, n in kinds)} grasps: {'; '.join(said)}"


def refusal_kind(reason: str) -> str:
    """A robot's refusal without its figures and the links it names, so that like refusals
    count together: 'the arm at the pre-grasp pose would touch table (lbr_iiwa_link_5), table
    (lbr_iiwa_link_6)' is 'the arm at the pre-grasp pose would touch table'. At most
    `KIND_CHARACTERS` long: a robot's reason may run to 512."""
    kind = re.sub(r" \[[^\]]*\]", "", reason.split(":")[0])
    return kind.split(" (")[0][:KIND_CHARACTERS]
