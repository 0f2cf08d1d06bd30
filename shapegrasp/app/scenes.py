"""`shapegrasp bench --scene-size N`: scenes of N objects, each cleared from the table.

Each scene draws N different objects from the given set (seeded by its number), puts the
first at the table's centre and the others apart from it by the scene's seeded rule, and runs
`target: all` once: every object gets up to R attempts planned around the others, and each
held object goes into the bin beside the table. Each finished scene is written to
`OUT/scenes/` at once, and a scene found there is not run again: an interrupted bench resumes.

It reports per object of the scene whether it was cleared (held within R attempts and come to
rest in the drop zone, by the simulator's poses) and whether at its first attempt;
per executed grasp whether it moved a neighbour more than `NEIGHBOUR_SHIFT` (from the
simulator's poses); per object the Chamfer distance and Jaccard similarity of O_0 against
the convex hull of the same view.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from shapegrasp.app.bench import Planned, run_planned
from shapegrasp.evaluation.report import BenchReport
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    NEIGHBOUR_SHIFT,
    ArmName,
    PlacedObject,
    RunRequest,
    RunState,
    RunStatus,
)
from shapegrasp.schemas.robot import MAX_OBJECTS, DepthModel


@dataclass(frozen=True)
class SceneConfig:
    objects: list[Path]
    size: int
    scenes: int
    gripper: str
    max_iters: int
    out: Path
    planner_samples: int = 60
    arm: ArmName = ArmName.kuka_iiwa
    depth: DepthModel = DepthModel.active_stereo


def planned_scenes(config: SceneConfig) -> list[Planned]:
    """Every scene of the bench, in order. Raises InvalidRequest when the config makes none
    (too few objects for a scene, too many objects for a table, an unknown gripper)."""
    if not 2 <= config.size <= min(MAX_OBJECTS, len(config.objects)):
        raise InvalidRequest(
            f"a scene holds 2 to {MAX_OBJECTS} different objects of the {len(config.objects)} "
            f"given, not {config.size}"
        )
    if config.scenes < 1:
        raise InvalidRequest(f"scenes must be at least 1, not {config.scenes}")
    out = []
    for scene in range(config.scenes):
        rng = np.random.default_rng([scene, config.size])
        chosen = [config.objects[i] for i in rng.choice(len(config.objects), config.size, False)]
        try:
            request = RunRequest(
                object=str(chosen[0].resolve()),
                others=[PlacedObject(object=str(p.resolve())) for p in chosen[1:]],
                target="all",
                gripper=config.gripper,
                arm=config.arm,
                max_iters=config.max_iters,
                seed=scene,
                object_yaw=float(rng.uniform(-np.pi, np.pi)),
                planner_samples=config.planner_samples,
                depth=config.depth,
            )
        except ValidationError as error:
            raise InvalidRequest.from_validation(error, "scene run") from None
        name = f"scene{config.size}-{scene:02d}"
        out.append(Planned(config.out / "scenes" / f"{name}.json", request))
    return out


def run_scenes(config: SceneConfig, api: str) -> list[tuple[Planned, RunStatus]]:
    """Run the scenes not in OUT/scenes/ yet; every scene's final status, in order."""
    return run_planned(planned_scenes(config), api, unit="scene")


def _mean(values: list[float]) -> str:
    return f"{statistics.mean(values):.2f}" if values else "—"


def scene_summary(
    done: list[tuple[Planned, RunStatus]], max_iters: int
) -> tuple[dict[str, str], str]:
    """The headline row and a table per scene: objects cleared within R attempts, cleared at
    the first, grasps that moved a neighbour, and O_0 against the hull (CD mm, JS)."""
    lines = [
        f"| scene | objects | cleared (≤ {max_iters} attempts) | at the first | grasps | "
        "moved a neighbour | O_0 CD mm | hull CD mm | state |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    objects, cleared, first, grasps, disturbed = 0, 0, 0, 0, 0
    cd, hull_cd, js, hull_js = [], [], [], []
    for planned, status in done:
        records = status.objects
        names = [Path(status.request.object).stem] + [
            Path(o.object).stem for o in status.request.others
        ]
        executed = [it for it in status.iterations if it.grasp is not None]
        moved = [it for it in executed if (it.neighbours_moved_m or 0.0) > NEIGHBOUR_SHIFT]
        measured = [o for o in records if o.initial and o.hull]
        n_cleared = len({o.truth_index for o in records if o.placed})
        n_first = len({o.truth_index for o in records if o.placed and o.attempts == 1})
        objects += len(names)
        cleared += n_cleared
        first += n_first
        grasps += len(executed)
        disturbed += len(moved)
        cd += [o.initial.chamfer_mm for o in measured]
        hull_cd += [o.hull.chamfer_mm for o in measured]
        js += [o.initial.jaccard for o in measured]
        hull_js += [o.hull.jaccard for o in measured]
        state = status.state.value if status.state is RunState.succeeded else status.error
        lines.append(
            f"| {planned.path.stem} | {', '.join(names)} | {n_cleared}/{len(names)} | "
            f"{n_first}/{len(names)} | {len(executed)} | {len(moved)} | "
            f"{_mean([o.initial.chamfer_mm for o in measured])} | "
            f"{_mean([o.hull.chamfer_mm for o in measured])} | {state} |"
        )
    headline = {
        "scenes": str(len(done)),
        "objects": str(objects),
        f"cleared (≤ {max_iters} attempts)": f"{cleared / max(objects, 1):.2f}",
        "cleared at the first": f"{first / max(objects, 1):.2f}",
        "grasps that moved a neighbour": f"{disturbed}/{grasps} ({disturbed / max(grasps, 1):.0%})",
        "O_0 CD mm (hull)": f"{_mean(cd)} ({_mean(hull_cd)})",
        "O_0 JS (hull)": f"{_mean(js)} ({_mean(hull_js)})",
    }
    return headline, "\n".join(lines)


def scene_report(config: SceneConfig, done: list, command: str) -> BenchReport:
    headline, details = scene_summary(done, config.max_iters)
    hand = Path(config.gripper).stem.lower().replace("_", "-")
    label = f"{config.size} objects, {hand}, arm {config.arm}, {config.depth.value} depth"
    return BenchReport(
        area="scenes",
        name=f"{hand}-{config.size}-objects-{config.depth.value.replace('_', '-')}",
        rows={label: headline},
        details=details,
        command=command,
    )
