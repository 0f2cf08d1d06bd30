"""The bench's tables: what each attempt counts as, its bounds, and two benches run for run."""

from __future__ import annotations

from shapegrasp.evaluation.tables import (
    Result,
    grasp_table,
    headline,
    outcome,
    result_of,
    run_for_run_table,
    same_run,
)
from shapegrasp.schemas import (
    CompletionRecord,
    GraspCandidate,
    IterationRecord,
    Pose,
    RunRequest,
    RunStatus,
    ShapeMetrics,
)


def test_a_held_attempt_counts_as_held_even_when_the_closing_hand_touched_nothing():
    caught = IterationRecord(iteration=1, grasp_success=True, contact=False)
    assert outcome(caught) == "held"
    assert outcome(IterationRecord(iteration=1, grasp_success=False)) == "no feasible grasp"


def _run(seed: int, held_at: int | None, o_0_mm: float, attempts: int = 2) -> Result:
    """A finished run of a box: O_0 `o_0_mm` off, `attempts` top grasps, held at `held_at`."""
    metrics = ShapeMetrics(
        chamfer_mm=o_0_mm, hausdorff_mm=2 * o_0_mm, jaccard=0.8, precision=0.9, recall=0.9, f1=0.9
    )
    iterations = [
        IterationRecord(
            iteration=r,
            grasp_success=r == held_at,
            grasp=GraspCandidate(
                pose=Pose(position=(0.0, 0.0, 0.1 * r), orientation=(1.0, 0.0, 0.0, 0.0)),
                approach_distance=0.1,
            ),
        )
        for r in range(1, attempts + 1)
    ]
    status = RunStatus(
        run_id=f"run{seed}",
        state="succeeded",
        success=held_at is not None,
        request=RunRequest(object="/objects/box.obj", seed=seed),
        created_at=0.0,
        updated_at=1.0,
        initial=CompletionRecord(mesh="mesh_00.obj", sources=["visual"], metrics=metrics),
        iterations=iterations,
    )
    return result_of(status)


def test_two_benches_compare_run_for_run_by_the_attempt_that_first_held():
    here = [_run(0, 1, 5.0), _run(1, None, 6.0), _run(2, 2, 7.0), _run(3, 1, 8.0)]
    earlier = [_run(0, 2, 5.1), _run(1, 1, 6.0), _run(2, 2, 7.0), _run(4, 1, 8.0)]
    table = run_for_run_table(here, earlier)
    assert table.startswith(
        "3 runs in both: 1 held sooner here, 1 later or never, 1 at the same attempt; "
        "1 came out exactly alike (O_0 and every executed grasp)."
    )
    assert "| box seed 0 | 1 | 2 |" in table and "| box seed 1 | never | 1 |" in table
    assert "box seed 2 |" not in table and "box seed 3" not in table
    assert "| run |" not in run_for_run_table(here[2:], earlier[2:])  # nothing differs


def test_a_run_with_another_o_0_or_another_grasp_is_not_the_same_run():
    run = _run(0, 1, 5.0).status
    assert same_run(run, run.model_copy(deep=True))
    assert not same_run(run, _run(0, 1, 5.0 + 1e-12).status)
    nudged = Pose(position=(0.0, 0.0, 0.2 + 1e-12), orientation=(1.0, 0.0, 0.0, 0.0))
    last = run.iterations[1].model_copy(
        update={"grasp": run.iterations[1].grasp.model_copy(update={"pose": nudged})}
    )
    assert not same_run(run, run.model_copy(update={"iterations": [run.iterations[0], last]}))
    assert not same_run(run, _run(0, 1, 5.0, attempts=1).status)


def test_the_true_mesh_bounds_both_gsr_at_1_and_gsr_over_as_many_attempts():
    runs = [_run(0, 1, 5.0), _run(1, 2, 6.0)]
    bounds = [Result("box", 0, True, _run(0, 2, 5.0).status)]
    bounds.append(Result("box", 1, True, _run(1, None, 6.0).status))
    table = grasp_table(runs + bounds).splitlines()
    assert table[0].endswith("| attempts | planning s | true mesh GSR@1 | true mesh GSR |")
    assert (
        table[-1]
        == "| **all** | 2 | **0.50** | **1.00** | **2.0** | **0.0 ± 0.0** | **0.00** | **0.50** |"
    )


def _finished_at(result: Result, last_mm: float) -> Result:
    """`result` with its last attempt's shape `last_mm` off."""
    status = result.status
    metrics = status.initial.metrics.model_copy(update={"chamfer_mm": last_mm})
    last = status.iterations[-1].model_copy(update={"metrics": metrics})
    iterations = [*status.iterations[:-1], last]
    return result_of(status.model_copy(update={"iterations": iterations}))


def test_the_headline_says_how_far_the_runs_whose_first_attempt_failed_improved_their_o_0():
    runs = [
        _finished_at(_run(0, 1, 5.0), 5.0),  # held at once: not counted
        _finished_at(_run(1, 2, 6.0), 3.0),
        _finished_at(_run(2, None, 4.0), 4.0),
    ]
    row = headline(runs)
    assert row["final CD, first attempt failed"] == "0.70 × O_0 (2 runs)"  # 7 of 10 mm
    assert headline(runs[:1])["final CD, first attempt failed"] == "—"
