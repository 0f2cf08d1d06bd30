"""The paper's tables and figures from finished bench runs: `summary.md` and PNG plots.

Shape quality is taken at each run's last iteration, per variant; a value per object is the
mean over its runs, and the table gives mean ± standard deviation across objects. Variants
are compared pairwise with Wilcoxon signed-rank tests on the per-run values (paired by run).
Grasp success per object and over all: GSR@1 (the first attempt held), GSR (held within R
attempts), attempts, planning time, and GSR@1 and GSR of the planner on the true mesh (its
upper bounds); what became of every attempt; and, against an earlier bench, run for run.
"""

from __future__ import annotations

import itertools
import math
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from scipy.stats import wilcoxon

from shapegrasp.schemas import IterationRecord, RunStatus, ShapeMetrics

METRICS = {"chamfer_mm": "CD mm", "hausdorff_mm": "HD mm", "jaccard": "JS", "f1": "F1"}


@dataclass(frozen=True)
class Result:
    object: str
    seed: int
    bound: bool
    """planned on the true mesh (the planner's upper bound)"""
    status: RunStatus


def result_of(status: RunStatus) -> Result:
    """A finished run as the bench counts it: by its object's file name, seed and bound."""
    request = status.request
    return Result(Path(request.object).stem, request.seed, request.plan_on_ground_truth, status)


def last_variants(status: RunStatus) -> dict[str, ShapeMetrics]:
    """The variants' metrics at the run's last iteration that has them (else O_0's)."""
    for iteration in reversed(status.iterations):
        if iteration.variants:
            return iteration.variants
    return status.initial.variants if status.initial else {}


def _runs(results: list[Result]) -> list[Result]:
    return [r for r in results if not r.bound]


def variant_names(results: list[Result]) -> list[str]:
    names: list[str] = []
    for result in _runs(results):
        names += [n for n in last_variants(result.status) if n not in names]
    return names


def per_run(results: list[Result], variant: str, metric: str) -> dict[tuple[str, int], float]:
    """(object, seed) → the metric of `variant` at that run's last iteration."""
    out = {}
    for r in _runs(results):
        found = last_variants(r.status).get(variant)
        if found is not None:
            out[(r.object, r.seed)] = getattr(found, metric)
    return out


def _mean_std(values: list[float], digits: int) -> str:
    if not values:
        return "—"
    spread = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.{digits}f} ± {spread:.{digits}f}"


def shape_table(results: list[Result]) -> str:
    rows = ["| variant | " + " | ".join(METRICS.values()) + " |", "|---" * (len(METRICS) + 1) + "|"]
    for variant in variant_names(results):
        cells = []
        for metric in METRICS:
            values = per_run(results, variant, metric)
            by_object: dict[str, list[float]] = {}
            for (obj, _), value in values.items():
                by_object.setdefault(obj, []).append(value)
            means = [statistics.mean(v) for v in by_object.values()]
            cells.append(_mean_std(means, 1 if metric.endswith("_mm") else 3))
        rows.append(f"| {variant} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def wilcoxon_table(results: list[Result], metric: str = "chamfer_mm") -> str:
    """p-values of two-sided Wilcoxon signed-rank tests between every pair of variants."""
    names = variant_names(results)
    values = {n: per_run(results, n, metric) for n in names}
    rows = ["| | " + " | ".join(names[1:]) + " |", "|---" * len(names) + "|"]
    for i, a in enumerate(names[:-1]):
        cells = []
        for j, b in enumerate(names[1:], start=1):
            if j <= i:
                cells.append("")
                continue
            paired = sorted(set(values[a]) & set(values[b]))
            x = np.array([values[a][k] for k in paired])
            y = np.array([values[b][k] for k in paired])
            if len(paired) < 2 or np.allclose(x, y):
                cells.append("—")
            else:
                cells.append(f"{wilcoxon(x, y).pvalue:.3f}")
        rows.append(f"| {a} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def grasp_table(results: list[Result]) -> str:
    rows = [
        "| object | runs | GSR@1 | GSR | attempts | planning s | true mesh GSR@1 | true mesh GSR |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for obj in dict.fromkeys(r.object for r in results):
        rows.append(_grasp_row(obj, [r for r in results if r.object == obj]))
    rows.append(_grasp_row("**all**", results, bold=True))
    return "\n".join(rows)


def _held(statuses: list[RunStatus]) -> tuple[list[bool], list[bool]]:
    """Per run: whether its first attempt held (GSR@1), and whether any attempt did (GSR)."""
    first = [bool(s.iterations and s.iterations[0].grasp_success) for s in statuses]
    return first, [bool(s.success) for s in statuses]


def _grasp_row(name: str, results: list[Result], bold: bool = False) -> str:
    runs = [r.status for r in _runs(results)]
    bounds = [r.status for r in results if r.bound]
    first, within = _held(runs)
    attempts = [sum(it.grasp is not None and not it.touch for it in s.iterations) for s in runs]
    plan = [
        it.timing.model_dump().get("plan_s", 0.0)
        for s in runs
        for it in s.iterations
        if not it.touch
    ]
    bound_first, bound_within = _held(bounds)
    cells = [
        f"{np.mean(first):.2f}",
        f"{np.mean(within):.2f}",
        f"{np.mean(attempts):.1f}",
        _mean_std(plan, 1),
        *(f"{np.mean(b) if b else float('nan'):.2f}" for b in (bound_first, bound_within)),
    ]
    if bold:
        cells = [f"**{c}**" for c in cells]
    return f"| {name} | {len(runs)} | " + " | ".join(cells) + " |"


def headline(results: list[Result]) -> dict[str, str]:
    """A bench in one row: runs, grasp success against its true-mesh bound, the shape at the
    start and the end of the runs (mean Chamfer distance), and over the runs whose first
    attempt did not hold, the mean final Chamfer distance as a share of their mean O_0's."""
    runs = [r.status for r in _runs(results)]
    first, within = _held(runs)
    bound_first, bound_within = _held([r.status for r in results if r.bound])
    attempts = [sum(it.grasp is not None and not it.touch for it in s.iterations) for s in runs]
    shapes = [
        (s.initial.metrics.chamfer_mm, last.metrics.chamfer_mm if last else None, held)
        for s, held in zip(runs, first, strict=True)
        if s.initial and s.initial.metrics
        for last in [next((it for it in reversed(s.iterations) if it.metrics), None)]
    ]
    initial = [a for a, _, _ in shapes]
    final = [b if b is not None else a for a, b, _ in shapes]
    held_first = [held for *_, held in shapes]
    failed = [(a, b) for a, b, held in zip(initial, final, held_first, strict=True) if not held]
    after_failing = (
        f"{np.mean([b for _, b in failed]) / np.mean([a for a, _ in failed]):.2f} × O_0 "
        f"({len(failed)} runs)"
        if failed
        else "—"
    )
    return {
        "runs": str(len(runs)),
        "GSR@1": f"{np.mean(first):.2f}",
        "GSR": f"{np.mean(within):.2f}",
        "attempts": f"{np.mean(attempts):.1f}",
        "true mesh GSR@1": f"{np.mean(bound_first):.2f}" if bound_first else "—",
        "true mesh GSR": f"{np.mean(bound_within):.2f}" if bound_within else "—",
        "O_0 CD mm": f"{np.mean(initial):.2f}" if initial else "—",
        "final CD mm": f"{np.mean(final):.2f}" if final else "—",
        "final CD, first attempt failed": after_failing,
    }


OUTCOMES = ("held", "no feasible grasp", "no contact", "dropped on the lift")
"""what became of an attempt; the robot's lift has no turns, so nothing drops on one"""


def outcome(iteration: IterationRecord) -> str:
    """What became of one attempt; held counts first: a hand that touched nothing as it
    closed can still catch the object on the lift."""
    if iteration.grasp_success:
        return "held"
    if iteration.grasp is None:
        return "no feasible grasp"
    return "dropped on the lift" if iteration.contact else "no contact"


def outcome_table(results: list[Result], notes: bool = True) -> str:
    """Every attempt by what became of it, on the completed shape and on the true mesh, and
    how many planned again (their first plan had no feasible grasp) and how many searched a
    wider plan for a more robust grasp; with `notes`, the robot's refusals (from the
    iterations' notes) where a plan had no feasible grasp."""
    rows = [
        "| planned on | attempts | "
        + " | ".join(OUTCOMES)
        + " | planned again | searched for robustness |",
        "|---|---|" + "---|" * (len(OUTCOMES) + 2),
    ]
    for bound in (False, True):
        iterations = [
            it for r in results if r.bound == bound for it in r.status.iterations if not it.touch
        ]
        attempts = [outcome(it) for it in iterations]
        counts = [str(attempts.count(o)) for o in OUTCOMES]
        twice = sum(it.replanned is not None for it in iterations)
        searched = sum(it.robust_search is not None for it in iterations)
        name = "the true mesh" if bound else "the completed shape"
        rows.append(
            f"| {name} | {len(attempts)} | " + " | ".join(counts) + f" | {twice} | {searched} |"
        )
    if not notes:
        return "\n".join(rows)
    said = [
        f"- {r.object} seed {r.seed}{' (true mesh)' if r.bound else ''}, attempt "
        f"{it.iteration}{which}: {note}"
        for r in results
        for it in r.status.iterations
        for which, note in (
            (", earlier plans", it.replanned),
            ("", it.note if it.grasp is None else None),
        )
        if note
    ]
    return "\n".join(rows + (["", *said] if said else []))


def first_held(status: RunStatus) -> int | None:
    """The attempt that first held the object; None when none did."""
    return next((it.iteration for it in status.iterations if it.grasp_success), None)


def same_run(a: RunStatus, b: RunStatus) -> bool:
    """Whether two runs came out alike to the last digit: O_0's metrics, every executed
    grasp's pose and whether it held. A request repeats so on one machine; another CPU's
    float kernels complete a slightly different O_0, which contact physics can turn into
    another grasp."""
    shapes = [s.initial.metrics if s.initial else None for s in (a, b)]
    grasps = [[it for it in s.iterations if it.grasp] for s in (a, b)]
    return (
        shapes[0] == shapes[1]
        and len(grasps[0]) == len(grasps[1])
        and all(
            x.grasp_success == y.grasp_success
            and np.array_equal(x.grasp.pose.matrix(), y.grasp.pose.matrix())
            for x, y in zip(*grasps, strict=True)
        )
    )


def run_for_run_table(results: list[Result], earlier: list[Result]) -> str:
    """The runs that both benches made (the same object, seed and bound): how many held
    sooner or later here, how many came out exactly alike, and a row for each run that was
    first held at another attempt."""
    before = {(r.object, r.seed, r.bound): r.status for r in earlier}
    pairs = [(r, before[key]) for r in results if (key := (r.object, r.seed, r.bound)) in before]

    def rank(status: RunStatus) -> float:
        held = first_held(status)
        return math.inf if held is None else held

    def attempt(status: RunStatus) -> str:
        held = first_held(status)
        return "never" if held is None else str(held)

    sooner = sum(rank(r.status) < rank(b) for r, b in pairs)
    later = sum(rank(r.status) > rank(b) for r, b in pairs)
    exact = sum(same_run(r.status, b) for r, b in pairs)
    differ = [
        f"| {r.object} seed {r.seed}{' (true mesh)' if r.bound else ''} | {attempt(r.status)} "
        f"| {attempt(b)} |"
        for r, b in pairs
        if first_held(r.status) != first_held(b)
    ]
    said = (
        f"{len(pairs)} runs in both: {sooner} held sooner here, {later} later or never, "
        f"{len(pairs) - sooner - later} at the same attempt; {exact} came out exactly alike "
        "(O_0 and every executed grasp)."
    )
    table = ["", "| run | first held here | there |", "|---|---|---|", *differ]
    return "\n".join([said, *(table if differ else [])])


def fusion_table(results: list[Result]) -> str:
    """Per run, the Chamfer distance of O_0 and of its final shape (the completion the run
    ended on, what a subscriber last received), and how the run kept its frame: iterations
    whose object was found again from its shape (relocated), seen anew (resegmented), or
    whose evidence was left out as doubtful."""
    rows = [
        "| object | seed | O_0 CD mm | final CD mm | change | relocated | seen anew | "
        "evidence left out |",
        "|---|---|---|---|---|---|---|---|",
    ]
    before, after = [], []
    for r in _runs(results):
        status = r.status
        shaped = [it for it in status.iterations if it.metrics is not None]
        if status.initial is None or status.initial.metrics is None:
            continue
        first = status.initial.metrics.chamfer_mm
        last = shaped[-1].metrics.chamfer_mm if shaped else first
        before.append(first)
        after.append(last)
        rows.append(
            f"| {r.object} | {r.seed} | {first:.2f} | {last:.2f} | {last - first:+.2f} | "
            f"{sum(it.relocated for it in status.iterations)} | "
            f"{sum(it.resegmented for it in status.iterations)} | "
            f"{sum(it.left_out is not None for it in status.iterations)} |"
        )
    if before:
        rows.append(
            f"| **mean** | | **{np.mean(before):.2f}** | **{np.mean(after):.2f}** | "
            f"**{np.mean(after) - np.mean(before):+.2f}** | | | |"
        )
    return "\n".join(rows)


def plot_metrics(results: list[Result], path: Path) -> Path:
    """Box plots of every metric per variant (the paper's summary figure)."""
    names = variant_names(results)
    figure = Figure(figsize=(4.2 * len(METRICS), 4.2))
    axes = figure.subplots(1, len(METRICS))
    for ax, (metric, label) in zip(axes, METRICS.items(), strict=True):
        ax.boxplot([list(per_run(results, n, metric).values()) for n in names])
        ax.set_xticks(range(1, len(names) + 1), names, rotation=60, ha="right", fontsize=8)
        ax.set_title(label)
        ax.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    return path


def plot_by_object(results: list[Result], path: Path, metric: str = "chamfer_mm") -> Path:
    """One box per variant and object (the paper's Figures 7–8)."""
    names = variant_names(results)
    objects = list(dict.fromkeys(r.object for r in _runs(results)))
    figure = Figure(figsize=(max(6.0, 1.6 * len(objects) * len(names) / 4), 4.5))
    ax = figure.subplots()
    width = 0.8 / len(names)
    colours = colormaps["tab10"](np.arange(10))
    for k, name in enumerate(names):
        values = per_run(results, name, metric)
        data = [[v for (o, _), v in values.items() if o == obj] for obj in objects]
        positions = np.arange(len(objects)) + (k - (len(names) - 1) / 2) * width
        boxes = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True)
        for box in boxes["boxes"]:
            box.set_facecolor(colours[k % 10])
        ax.plot([], [], "s", color=colours[k % 10], label=name)
    ax.set_xticks(range(len(objects)), objects)
    ax.set_ylabel(METRICS[metric])
    ax.legend(fontsize=7, ncol=2)
    ax.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    return path


def plot_precision_recall(results: list[Result], path: Path) -> Path:
    """Precision against recall per run: visual only against tactile (the paper's Figure 6)."""
    figure = Figure(figsize=(5, 5))
    ax = figure.subplots()
    for variant, marker in (("visual_only", "o"), ("tactile", "^")):
        precision = per_run(results, variant, "precision")
        recall = per_run(results, variant, "recall")
        keys = sorted(set(precision) & set(recall))
        ax.scatter(
            [recall[k] for k in keys],
            [precision[k] for k in keys],
            marker=marker,
            label=variant,
            alpha=0.8,
        )
    ax.set_xlabel("recall (10 mm)")
    ax.set_ylabel("precision (10 mm)")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    return path


def write_summary(
    results: list[Result],
    out: Path,
    command: str,
    machine: str | None = None,
    earlier: tuple[Path, list[Result]] | None = None,
    sensing: str | None = None,
) -> list[Path]:
    """summary.md and the three plots in `out`; returns the paths written. `machine` says
    where the runs ran; `earlier`, another bench's folder and runs, to compare run for run;
    `sensing`, what the cameras were."""
    plots = [
        plot_metrics(results, out / "metrics_by_variant.png"),
        plot_by_object(results, out / "chamfer_by_object.png"),
        plot_precision_recall(results, out / "precision_recall.png"),
    ]
    pairs = list(itertools.combinations(variant_names(results), 2))
    text = (
        "\n\n".join(
            [
                "# ShapeGrasp bench",
                f"`{command}`",
                *([f"Ran on {machine}."] if machine else []),
                *([f"Cameras: {sensing}."] if sensing else []),
                "## Shape quality at the last iteration (mean ± std across objects)",
                shape_table(results),
                "## Grasp success per object",
                grasp_table(results),
                "## What became of every attempt",
                outcome_table(results),
                *(
                    [
                        f"## Run for run against `{earlier[0]}`",
                        run_for_run_table(results, earlier[1]),
                    ]
                    if earlier
                    else []
                ),
                "## From O_0 to the final shape, per run (Chamfer distance)",
                fusion_table(results),
                f"## Wilcoxon signed-rank tests on Chamfer distance ({len(pairs)} pairs; p-values, "
                "two-sided, paired by run)",
                wilcoxon_table(results),
                "## Plots",
                *[f"![{p.stem}]({p.name})" for p in plots],
            ]
        )
        + "\n"
    )
    summary = out / "summary.md"
    summary.write_text(text)
    return [summary, *plots]
