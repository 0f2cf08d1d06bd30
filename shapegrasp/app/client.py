"""A run as a user drives it over REST: submit, follow its events, tabulate its iterations.

`shapegrasp run` and `shapegrasp demo` use this against the API of a cluster, so a run from
the terminal goes exactly the way `POST /runs` goes.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
from tqdm import tqdm

from shapegrasp.platform.errors import InvalidRequest, ShapeGraspError
from shapegrasp.schemas import EventKind, RunEvent, RunRequest, RunStatus, ShapeMetrics, Stage


def submit(http: httpx.Client, request: RunRequest) -> str:
    """POST /runs; the run id, or the API's complaint as a typed error."""
    reply = http.post("/runs", json=request.model_dump(mode="json"))
    if reply.status_code == 422:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in d['loc'][1:]) or 'body'}: {d['msg']}"
            for d in reply.json()["detail"]
        )
        raise InvalidRequest(f"the run was refused: {problems}")
    if reply.status_code != 202:
        raise ShapeGraspError(f"POST /runs answered {reply.status_code}: {reply.text[:500]}")
    return reply.json()["run_id"]


def events(http: httpx.Client, run_id: str) -> Iterator[RunEvent]:
    """The run's events as the API streams them (server-sent events), until it ends."""
    with http.stream("GET", f"/runs/{run_id}/events", timeout=None) as stream:
        for line in stream.iter_lines():
            if line.startswith("data: "):
                yield RunEvent.model_validate_json(line.removeprefix("data: "))


def follow(api: str, request: RunRequest, progress: bool = True) -> RunStatus:
    """Submit a run, show its progress (one step per grasp attempt), return its final status."""
    with httpx.Client(base_url=api, timeout=30.0) as http:
        run_id = submit(http, request)
        with tqdm(
            total=request.max_iters,
            unit="attempt",
            desc=f"run {run_id}",
            disable=not progress,
            dynamic_ncols=True,
        ) as bar:
            for event in events(http, run_id):
                if event.kind is EventKind.stage_started:
                    bar.set_postfix_str(f"iteration {event.iteration}: {event.stage.value}")
                elif event.kind is EventKind.grasp_outcome:
                    bar.update(1)
                    bar.write(event.message)
                elif event.kind in (EventKind.error, EventKind.info, EventKind.evidence_left_out):
                    bar.write(event.message)
        return RunStatus.model_validate(http.get(f"/runs/{run_id}").json())


COLUMNS = (
    "iter",
    "grasp",
    "CD mm",
    "HD mm",
    "JS",
    "F1",
    "plan s",
    "grasp s",
    "complete s",
    "total s",
)
GRASP_STAGES = [
    s.timing_key
    for s in (Stage.check, Stage.grasp, Stage.sense, Stage.retrack, Stage.lift, Stage.release)
]


def _metric_cells(values: ShapeMetrics | None) -> list[str]:
    if values is None:
        return ["—"] * 4
    return [
        f"{values.chamfer_mm:.1f}",
        f"{values.hausdorff_mm:.1f}",
        f"{values.jaccard:.3f}",
        f"{values.f1:.3f}",
    ]


def iteration_table(status: RunStatus) -> str:
    """One row per completion: O_0 from the view, then each attempt with its outcome, the
    metrics of O_r and the time of its stages."""
    rows = [list(COLUMNS)]
    if status.initial is not None:
        rows.append(["0", "(view)", *_metric_cells(status.initial.metrics), "", "", "", ""])
    for it in status.iterations:
        outcome = "no grasp" if it.grasp is None else "held" if it.grasp_success else "not held"
        stages = it.timing.model_dump()
        grasp_s = sum(stages.get(k, 0.0) for k in GRASP_STAGES)
        times = [
            stages.get(Stage.plan.timing_key, 0.0),
            grasp_s,
            stages.get(Stage.complete.timing_key, 0.0),
            it.timing.total_s,
        ]
        rows.append(
            [str(it.iteration), outcome, *_metric_cells(it.metrics), *(f"{t:.1f}" for t in times)]
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(COLUMNS))]
    lines = []
    for row in rows:
        cells = [
            c.ljust(w) if i == 1 else c.rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells))
    return "\n".join(lines)
