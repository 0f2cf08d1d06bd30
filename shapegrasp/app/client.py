"""A run as a user drives it over REST: submit, follow its events, tabulate its iterations.

`shapegrasp run`, `shapegrasp demo` and `shapegrasp bench` use this against the API of a
cluster, so a run from the terminal goes exactly the way `POST /runs` goes. An API that is
not listening yet, or restarts meanwhile, is waited for (up to `API_WAIT_S`); the events
resume after the last one seen.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import TypeVar

import httpx
from tqdm import tqdm

from shapegrasp.platform.errors import InvalidRequest, ShapeGraspError, Unreachable
from shapegrasp.schemas import EventKind, RunEvent, RunRequest, RunStatus, ShapeMetrics, Stage

API_WAIT_S = 60.0
"""how long a client waits for an API that does not answer (starting, or restarted)"""
T = TypeVar("T")


def patiently(
    http: httpx.Client, call: Callable[[], T], idempotent: bool, wait_s: float = API_WAIT_S
) -> T:
    """`call()`, tried again while the API does not take connections, up to `wait_s`; then
    Unreachable naming the API. A request that may have reached an API that died under it is
    sent again only when `idempotent`, so a run is never posted twice."""
    retried: tuple[type[Exception], ...] = (httpx.ConnectError,)
    if idempotent:
        retried += (httpx.ReadError, httpx.RemoteProtocolError)
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return call()
        except retried as error:
            if time.monotonic() > deadline:
                raise Unreachable(
                    f"the API at {http.base_url} took no connection in {wait_s:g} s ({error})"
                ) from None
            time.sleep(0.2)


def submit(http: httpx.Client, request: RunRequest) -> str:
    """POST /runs; the run id, or the API's complaint as a typed error."""
    body = request.model_dump(mode="json")
    reply = patiently(http, lambda: http.post("/runs", json=body), idempotent=False)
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
    """The run's events as the API streams them (server-sent events), until it ends; when
    the API goes away meanwhile, from the next event on once it is back."""
    after = 0
    while True:
        request = http.build_request(
            "GET", f"/runs/{run_id}/events", headers={"Last-Event-ID": str(after)}, timeout=None
        )
        stream = patiently(http, lambda r=request: http.send(r, stream=True), idempotent=True)
        try:
            for line in stream.iter_lines():
                if line.startswith("data: "):
                    event = RunEvent.model_validate_json(line.removeprefix("data: "))
                    after = event.seq
                    yield event
            return
        except (httpx.ReadError, httpx.RemoteProtocolError):
            continue  # the API went away mid-stream: ask again from the next event
        finally:
            stream.close()


def follow(api: str, request: RunRequest, progress: bool = True) -> RunStatus:
    """Submit a run, show its progress (one step per grasp attempt or touch, up to the most a
    run may make: R per object), return its final status."""
    objects = 1 + len(request.others) if request.target == "all" else 1
    with httpx.Client(base_url=api, timeout=30.0) as http:
        run_id = submit(http, request)
        with tqdm(
            total=request.max_iters * objects + request.explore,
            unit="grasp",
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
        final = patiently(http, lambda: http.get(f"/runs/{run_id}"), idempotent=True)
        return RunStatus.model_validate(final.json())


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
    for s in (
        Stage.check,
        Stage.grasp,
        Stage.sense,
        Stage.retrack,
        Stage.lift,
        Stage.place,
        Stage.release,
    )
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
        if it.touch and it.grasp:
            outcome = "touch" if it.contact else "touch, no contact"
        stages = it.timing.model_dump()
        grasp_s = sum(stages.get(k, 0.0) for k in GRASP_STAGES)
        times = [
            stages.get(Stage.plan.timing_key, 0.0),
            grasp_s,
            stages.get(Stage.complete.timing_key, 0.0),
            it.timing.total_s,
        ]
        iteration = f"{it.object_id}:{it.iteration}" if status.objects else str(it.iteration)
        rows.append([iteration, outcome, *_metric_cells(it.metrics), *(f"{t:.1f}" for t in times)])
    return _aligned(rows)


OBJECT_COLUMNS = ("object", "outcome", "attempts", "O_0 CD mm", "last CD mm", "hull CD mm")


def object_table(status: RunStatus) -> str:
    """One row per object of a run with several: whether it was held, in how many attempts,
    and the Chamfer distance of its first and last shape and of its view's convex hull."""
    rows = [list(OBJECT_COLUMNS)]
    for o in status.objects:
        outcome = "waiting" if o.success is None else "held" if o.success else "not held"
        cells = [_metric_cells(m)[0] for m in (o.initial, o.metrics, o.hull)]
        rows.append([str(o.object_id), outcome, str(o.attempts), *cells])
    return _aligned(rows)


def _aligned(rows: list[list[str]]) -> str:
    """The rows as text columns, the second left-aligned, the others right-aligned."""
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = []
    for row in rows:
        cells = [
            c.ljust(w) if i == 1 else c.rjust(w)
            for i, (c, w) in enumerate(zip(row, widths, strict=True))
        ]
        lines.append("  ".join(cells))
    return "\n".join(lines)
