"""`shapegrasp bench`: the paper's evaluation in simulation, on any mesh files.

N full runs per object (seeds 0..N−1, each at its own yaw), every one collecting all
sources and completing once per ablation variant at every iteration, so that variants
differ only in the information they use; plus one run per object and seed that plans on the
true mesh, with as many attempts (the planner's upper bound on GSR@1 and on GSR). Each
finished run is written to `OUT/runs/` at once, and a run found there is not run again: an
interrupted bench resumes.
The tables, tests and plots come from `shapegrasp.evaluation.tables`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError
from tqdm import tqdm

from shapegrasp.app.client import follow
from shapegrasp.evaluation.report import BenchReport
from shapegrasp.evaluation.tables import (
    Result,
    grasp_table,
    headline,
    outcome_table,
    result_of,
)
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    DEFAULT_SOURCES,
    ArmName,
    CameraPlacement,
    RunRequest,
    RunStatus,
)
from shapegrasp.schemas.robot import DepthModel
from shapegrasp.services.completion import household
from shapegrasp.services.completion.dataset import RANDOM_URDFS

BENCH_URDFS = (906, 910, 912, 915, 917)
"""the held-out random_urdfs that the arm benches grasp (`TEST_URDFS`, never trained on)"""
OBJECT_SETS = ("household-test", "household-train", "urdfs-test")
"""names that `objects_of` takes for sets of objects the project has"""


def bench_yaw(path: Path, seed: int) -> float:
    """The yaw (rad) at which a bench places `path` in its run of `seed`: drawn from both, so
    that each seed of each object stands its own way, the same in every bench."""
    return float(np.random.default_rng([seed, len(path.stem)]).uniform(-np.pi, np.pi))


def objects_of(names: list[str]) -> list[Path]:
    """Object files, where a name of `OBJECT_SETS` stands for its files: the household
    test or train split (`services/completion/household.py`), or `BENCH_URDFS`."""
    out: list[Path] = []
    for name in names:
        if name == "urdfs-test":
            out += [RANDOM_URDFS / str(i) / f"{i}.urdf" for i in BENCH_URDFS]
        elif name in OBJECT_SETS:
            split = "test" if name == "household-test" else "train"
            out += [household.HOUSEHOLD / f"{n}.ply" for n in household.names(split)]
        else:
            out.append(Path(name))
    return out


BENCH_SOURCES = list(DEFAULT_SOURCES)
"""what each run gathers and feeds its own re-completions (the variants pick from it): what a
run uses by default"""


@dataclass(frozen=True)
class BenchConfig:
    objects: list[Path]
    gripper: str
    runs: int
    max_iters: int
    out: Path
    planner_samples: int = 60
    arm: ArmName = ArmName.kuka_iiwa
    depth: DepthModel = DepthModel.perfect
    camera: CameraPlacement | None = None

    def sensing(self) -> str:
        """What the runs' cameras were, for the summary."""
        camera = "the default table camera" if self.camera is None else "the given table camera"
        return f"{self.depth.value} depth, {camera}"


@dataclass(frozen=True)
class Planned:
    """One run of the bench: its file in OUT/runs/ and the request that makes it."""

    path: Path
    request: RunRequest


def planned_runs(config: BenchConfig) -> list[Planned]:
    """Every run of the bench, in order: for each object and seed, the run and its bound.

    Raises InvalidRequest when the config makes no valid run (no runs, an unknown gripper).
    """
    if config.runs < 1:
        raise InvalidRequest(f"runs must be at least 1, not {config.runs}")
    out = []
    for path in config.objects:
        for seed in range(config.runs):
            base = {
                "object": str(path.resolve()),
                "gripper": config.gripper,
                "arm": config.arm,
                "seed": seed,
                "object_yaw": bench_yaw(path, seed),
                "planner_samples": config.planner_samples,
                "depth": config.depth,
                "camera": config.camera,
            }
            try:
                run = RunRequest(
                    **base, max_iters=config.max_iters, sources=BENCH_SOURCES, variants=True
                )
                bound = RunRequest(**base, max_iters=config.max_iters, plan_on_ground_truth=True)
            except ValidationError as error:
                raise InvalidRequest.from_validation(error, "bench run") from None
            folder = config.out / "runs"
            out.append(Planned(folder / f"{path.stem}-{seed}.json", run))
            out.append(Planned(folder / f"{path.stem}-{seed}-true-mesh.json", bound))
    return out


def run_planned(
    todo: list[Planned], api: str, unit: str = "run"
) -> list[tuple[Planned, RunStatus]]:
    """Each planned run's final status, in order: read from its file where an earlier bench
    left it, else run now and written there at once (so an interrupted bench resumes)."""
    done = []
    with tqdm(total=len(todo), unit=unit, desc="bench", dynamic_ncols=True) as bar:
        for planned in todo:
            if planned.path.is_file():
                status = RunStatus.model_validate_json(planned.path.read_text())
            else:
                bar.set_postfix_str(planned.path.stem)
                planned.path.parent.mkdir(parents=True, exist_ok=True)
                status = follow(api, planned.request, progress=False)
                planned.path.write_text(status.model_dump_json(indent=1))
            done.append((planned, status))
            bar.update(1)
    return done


def run_bench(config: BenchConfig, api: str) -> list[tuple[Planned, RunStatus]]:
    """Run what is not in OUT/runs/ yet; every run's final status, in the planned order."""
    done = run_planned(planned_runs(config), api)
    (config.out / "results.json").write_text(
        json.dumps(
            [
                {
                    "file": p.path.name,
                    "object": Path(p.request.object).stem,
                    "seed": p.request.seed,
                    "bound": p.request.plan_on_ground_truth,
                    "status": s.model_dump(mode="json"),
                }
                for p, s in done
            ],
            indent=1,
        )
    )
    return done


def finished_runs(out: Path) -> list[Result]:
    """The runs an earlier bench wrote to `out`/runs/ (to compare with, run for run)."""
    files = sorted((out / "runs").glob("*.json"))
    if not files:
        raise InvalidRequest(f"{out} holds no bench runs (no {out / 'runs'}/*.json)")
    return [result_of(RunStatus.model_validate_json(f.read_text())) for f in files]


def grasp_report(config: BenchConfig, results: list[Result], command: str) -> BenchReport:
    """The bench's headline row and per-object and per-attempt tables, for the documents."""
    hand = Path(config.gripper).stem.lower()
    details = f"{grasp_table(results)}\n\n{outcome_table(results, notes=False)}"
    plain = config.depth is DepthModel.perfect and config.camera is None
    row = f"{hand}, arm {config.arm}, R = {config.max_iters}"
    return BenchReport(
        area="grasp",
        name=f"{hand}-{config.arm}" + ("" if plain else f"-{config.depth.value}"),
        rows={row + ("" if plain else f", {config.sensing()}"): headline(results)},
        details=details,
        command=command,
    )
