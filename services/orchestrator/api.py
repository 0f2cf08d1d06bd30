"""The REST control plane (FastAPI): runs in, status, events and meshes out, workers listed.

Runs are stored before anything else happens, so a run is never lost when this process or
the orchestrator restarts; the stored run is then handed to an orchestrator over Zenoh. The
OpenAPI document names every status an endpoint answers, each error as an `ErrorReply`, and
the process announces itself on Zenoh (liveliness, `info`) only once its socket listens.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
import signal
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated

import trimesh
import uvicorn
from fastapi import APIRouter, BackgroundTasks, Depends, FastAPI, Header, Query, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response, StreamingResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from shapegrasp import __version__
from shapegrasp.geometry.camera_file import camera_view
from shapegrasp.geometry.meshes import object_file_problem
from shapegrasp.platform import keys
from shapegrasp.platform.errors import (
    Conflict,
    InvalidRequest,
    NotFound,
    PayloadTooLarge,
    ShapeGraspError,
    TooManyRequests,
    Unauthorized,
)
from shapegrasp.platform.runtime import new_instance_id, process_info
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import (
    Empty,
    ErrorCode,
    ErrorReply,
    EventKind,
    Health,
    ObjectRecord,
    RunRef,
    RunRequest,
    RunState,
    RunStatus,
    RunSubmission,
    Worker,
    Workers,
)
from shapegrasp.services.orchestrator.artifacts import Artifacts
from shapegrasp.services.orchestrator.store import RunStore

HTTP_STATUS = {
    ErrorCode.invalid_request: 422,
    ErrorCode.payload_too_large: 413,
    ErrorCode.not_found: 404,
    ErrorCode.conflict: 409,
    ErrorCode.unreachable: 503,
    ErrorCode.timeout: 504,
    ErrorCode.infeasible: 422,
    ErrorCode.unauthorized: 401,
    ErrorCode.too_many_requests: 429,
    ErrorCode.internal: 500,
}
LOOPBACK = ("127.0.0.1", "localhost", "::1")
WHY = {
    400: "the body is not JSON",
    401: "a token is set and the request does not carry it",
    404: "no such run, or no such file of it",
    409: "the run has not ended, or ended before it ran",
    413: "the body is larger than the API takes",
    429: "too many runs wait already",
    503: "no orchestrator answers",
    504: "the orchestrator did not answer in time",
}


def errors(*statuses: int) -> dict[int | str, dict[str, object]]:
    """The OpenAPI `responses` of `statuses`, each an `ErrorReply` with why it is sent."""
    return {status: {"model": ErrorReply, "description": WHY[status]} for status in statuses}


log = logging.getLogger(__name__)


class ApiSettings(BaseModel):
    data_dir: Path = Path("runs")
    network: NetworkConfig = Field(default_factory=NetworkConfig)
    orchestrator_timeout_s: float = 3.0
    event_poll_s: float = 0.2
    token: str | None = Field(None, description="bearer token every mutating request must carry")
    max_body_bytes: int = Field(1_000_000, description="larger request bodies get a 413")
    max_queued: int = Field(100, description="runs waiting beyond this get a 429")


def exposure_problem(host: str, token: str | None) -> str | None:
    """Why the API must not listen on `host` as configured, if it must not."""
    if host not in LOOPBACK and not token:
        return (
            f"the API would listen on {host!r}, beyond loopback, without a token: set "
            "SHAPEGRASP_API_TOKEN or pass --token-file"
        )
    return None


class RunCreated(BaseModel):
    run_id: str
    state: RunState


def checked_request(request: RunRequest) -> RunRequest:
    """The request with its object files made absolute, or a 422 naming the field: a missing
    object file, or a camera that is not one."""
    path = _object_path(request.object, "object")
    others = [
        o.model_copy(update={"object": str(_object_path(o.object, f"others.{k}.object"))})
        for k, o in enumerate(request.others)
    ]
    if request.camera is not None:
        try:
            camera_view(request.camera)
        except InvalidRequest as error:
            raise _unprocessable("camera", error.message, request.camera.model_dump()) from None
    return request.model_copy(update={"object": str(path), "others": others})


def _object_path(given: str, field: str) -> Path:
    """`given` made absolute, or a 422 naming `field` when it is no object file."""
    try:  # a name the file system cannot encode, too long for it, or of no user's home
        path = Path(given).expanduser().resolve()
        problem = object_file_problem(path)
    except (OSError, ValueError, RuntimeError) as error:
        problem = f"object path {given!r} cannot be looked up: {error}"
    if problem:
        raise _unprocessable(field, problem, given)
    return path


def _unprocessable(field: str, problem: str, value: object) -> RequestValidationError:
    return RequestValidationError(
        [{"type": "value_error", "loc": ("body", field), "msg": problem, "input": value}]
    )


router = APIRouter()
"""Every endpoint; `create_app` mounts it with the store, node and settings it depends on."""


def get_store(request: Request) -> RunStore:
    return request.app.state.store


def get_node(request: Request) -> Node:
    return request.app.state.node


def get_settings(request: Request) -> ApiSettings:
    return request.app.state.settings


Store = Annotated[RunStore, Depends(get_store)]
Zenoh = Annotated[Node, Depends(get_node)]
Settings = Annotated[ApiSettings, Depends(get_settings)]


def authorised(request: Request, settings: Settings) -> None:
    """Mutating requests carry `Authorization: Bearer <token>` when a token is set."""
    if settings.token is None:
        return
    given = request.headers.get("authorization", "")
    if not secrets.compare_digest(given.encode(), f"Bearer {settings.token}".encode()):
        raise Unauthorized("this endpoint needs the header 'Authorization: Bearer <token>'")


def hand_over(
    node: Node, runs: RunStore, settings: ApiSettings, run_id: str, run: RunRequest
) -> None:
    try:
        accepted = node.call(
            keys.ORCHESTRATOR_SUBMIT,
            RunSubmission(run_id=run_id, request=run),
            timeout=settings.orchestrator_timeout_s,
        )
        log.info("run handed over", extra={"run_id": run_id, "to": accepted.orchestrator})
    except ShapeGraspError as error:
        runs.append_event(
            run_id,
            EventKind.info,
            f"not yet taken by an orchestrator ({error.message}); it waits in the queue",
        )


@router.post(
    "/runs",
    status_code=202,
    response_model=RunCreated,
    dependencies=[Depends(authorised)],
    responses=errors(400, 401, 413, 429),
)
def create_run(
    body: RunRequest, runs: Store, node: Zenoh, settings: Settings, tasks: BackgroundTasks
) -> RunCreated:
    """Validate and store a run, then hand it to an orchestrator; answers at once."""
    if len(runs.list(RunState.queued, settings.max_queued)) >= settings.max_queued:
        raise TooManyRequests(
            f"{settings.max_queued} runs are waiting already; try again when one has started"
        )
    status = runs.create(checked_request(body))
    tasks.add_task(hand_over, node, runs, settings, status.run_id, status.request)
    return RunCreated(run_id=status.run_id, state=status.state)


@router.get("/runs", response_model=list[RunStatus])
def list_runs(
    runs: Store,
    state: RunState | None = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> list[RunStatus]:
    """Stored runs, oldest first, optionally only those in `state`."""
    return runs.list(state, limit)


@router.get("/runs/{run_id}", response_model=RunStatus, responses=errors(404))
def get_run(run_id: str, runs: Store, node: Zenoh) -> RunStatus:
    """The run, with the address of the live 3D view when a viewer runs."""
    status = runs.get(run_id)
    try:
        viewer = node.call(keys.VIEWER_STATE, Empty())
    except ShapeGraspError:
        return status
    return status.model_copy(update={"viewer": viewer.url})


@router.post(
    "/runs/{run_id}/cancel",
    response_model=RunStatus,
    dependencies=[Depends(authorised)],
    responses=errors(401, 404, 413, 503, 504),
)
def cancel_run(run_id: str, runs: Store, node: Zenoh, settings: Settings) -> RunStatus:
    """Stop a run at its next stage boundary (at once when it has not started)."""
    status = runs.get(run_id)
    if status.state.terminal:
        return status
    try:
        return node.call(
            keys.ORCHESTRATOR_CANCEL, RunRef(run_id=run_id), settings.orchestrator_timeout_s
        )
    except ShapeGraspError as error:
        if status.state != RunState.queued:
            raise
        runs.request_cancel(run_id)
        runs.append_event(
            run_id,
            EventKind.state,
            f"cancelled while queued ({error.message})",
            state=RunState.cancelled,
        )
        return runs.save(status.model_copy(update={"state": RunState.cancelled}))


@router.get(
    "/runs/{run_id}/events",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}, **errors(404)},
)
async def run_events(
    run_id: str,
    request: Request,
    runs: Store,
    settings: Settings,
    last_event_id: Annotated[int, Header(ge=0, le=2**63 - 1)] = 0,
) -> StreamingResponse:
    """Server-sent events: the run's stored events, then new ones, until it ends."""
    runs.get(run_id)

    async def stream() -> AsyncIterator[str]:
        after = last_event_id
        while True:
            events = await asyncio.to_thread(runs.events, run_id, after)
            for event in events:
                after = event.seq
                data = event.model_dump_json()
                yield f"id: {event.seq}\nevent: {event.kind.value}\ndata: {data}\n\n"
            if not events and (await asyncio.to_thread(runs.get, run_id)).state.terminal:
                return
            if await request.is_disconnected():
                return
            await asyncio.sleep(settings.event_poll_s)

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )


@router.get(
    "/runs/{run_id}/iterations/{iteration}/mesh",
    response_class=Response,
    responses={
        200: {"content": {"model/obj": {}, "application/ply": {}}},
        **errors(404),
    },
)
def iteration_mesh(
    run_id: str,
    iteration: int,
    runs: Store,
    format: Annotated[str, Query(pattern="^(obj|ply)$")] = "obj",
) -> Response:
    """The completed mesh of iteration r (0 = the visual-only O_0) as OBJ or PLY."""
    status = runs.get(run_id)
    if iteration == 0:
        path = status.initial.mesh if status.initial else None
    else:
        found = [it.mesh for it in status.iterations if it.iteration == iteration]
        path = found[0] if found else None
    if path is None or not Path(path).is_file():
        raise NotFound(f"run {run_id} has no mesh for iteration {iteration}")
    return _mesh_file(Path(path), format, f"{run_id}_{iteration}")


@router.get("/runs/{run_id}/objects", response_model=list[ObjectRecord], responses=errors(404))
def run_objects(run_id: str, runs: Store) -> list[ObjectRecord]:
    """The objects a run with several found on the table, by id: whether each was held, in
    how many attempts, its latest shape and, in simulation, its metrics and its hull's."""
    return runs.get(run_id).objects


@router.get(
    "/runs/{run_id}/objects/{object_id}/mesh",
    response_class=Response,
    responses={
        200: {"content": {"model/obj": {}, "application/ply": {}}},
        **errors(404),
    },
)
def object_mesh(
    run_id: str,
    object_id: int,
    runs: Store,
    format: Annotated[str, Query(pattern="^(obj|ply)$")] = "obj",
) -> Response:
    """The latest completed mesh of one object of a run with several, as OBJ or PLY."""
    found = [o.mesh for o in runs.get(run_id).objects if o.object_id == object_id]
    if not found or found[0] is None or not Path(found[0]).is_file():
        raise NotFound(f"run {run_id} has no mesh for object {object_id}")
    return _mesh_file(Path(found[0]), format, f"{run_id}_object{object_id}")


def _mesh_file(path: Path, format: str, name: str) -> Response:
    """The mesh file at `path` as `format` (obj or ply), converted where it is the other."""
    media = {"obj": "model/obj", "ply": "application/ply"}[format]
    if path.suffix.lower() == f".{format}":
        return FileResponse(path, media_type=media, filename=f"{name}.{format}")
    data = trimesh.load(path, force="mesh").export(file_type=format)
    return Response(data if isinstance(data, bytes) else data.encode(), media_type=media)


MCAP = "application/x-mcap"


@router.get(
    "/runs/{run_id}/recording",
    response_class=Response,
    responses={200: {"content": {MCAP: {}}}, **errors(404, 409)},
)
def run_recording(run_id: str, runs: Store) -> Response:
    """The run's ROS 2 messages as an MCAP file (Foxglove, `ros2 bag play`), once it ended:
    of a resumed run, the part its last orchestrator wrote."""
    status = runs.get(run_id)
    if not status.state.terminal:
        raise Conflict(f"run {run_id} is {status.state.value}: its recording ends with it")
    if status.started_at is None:
        raise Conflict(f"run {run_id} was {status.state.value} before it ran: nothing was recorded")
    path, writing = Artifacts(runs.artifacts_dir(run_id)).last_recording()
    if writing:
        raise Conflict(f"run {run_id} has ended and its recording is being finished")
    if path is None:
        raise NotFound(f"run {run_id} has no recording: the orchestrator's ros.record is off")
    return FileResponse(path, media_type=MCAP, filename=f"{run_id}.mcap")


@router.get("/workers", response_model=Workers)
def workers(node: Zenoh) -> Workers:
    """Every live service instance and planner worker (from Zenoh liveliness)."""
    infos = {(i.service, i.instance_id): i for i in node.call_all(keys.INFO, Empty(), timeout=1.0)}
    return Workers(
        workers=[
            Worker(service=s, instance_id=i, info=infos.get((s, i)))
            for s, i in node.members(timeout=1.0)
        ]
    )


@router.get("/health", response_model=Health)
def health(runs: Store, node: Zenoh) -> Health:
    """The API answers; `ready` says whether a run posted now starts at once."""
    members = node.members(timeout=0.5)
    missing = sorted(set(keys.RUN_SERVICES) - {service for service, _ in members})
    return Health(
        status="ok",
        version=__version__,
        runs=runs.count(),
        members=len(members),
        ready=not missing,
        missing=missing,
    )


async def invalid_request(_: Request, error: RequestValidationError) -> JSONResponse:
    """422 naming each bad field; the offending input is left out (it may be NaN)."""
    detail = [{k: e[k] for k in ("type", "loc", "msg")} for e in error.errors()]
    return JSONResponse({"detail": detail}, 422)


async def typed_error(_: Request, error: ShapeGraspError) -> JSONResponse:
    return JSONResponse(error.reply().model_dump(mode="json"), HTTP_STATUS[error.code])


async def http_error(request: Request, error: StarletteHTTPException) -> Response:
    """The router's own refusals: a body that is not JSON as an `ErrorReply`, and a method
    the path does not take with every method it does in `Allow` (the router names only those
    of the first route that matched the path)."""
    if error.status_code == 400:
        reply = ErrorReply(code=ErrorCode.invalid_request, message=str(error.detail))
        return JSONResponse(reply.model_dump(mode="json"), 400)
    if error.status_code == 405:
        methods = sorted(
            {
                method
                for route in router.routes
                if route.matches(request.scope)[0] is not Match.NONE
                for method in getattr(route, "methods", None) or ()
            }
        )
        reply = ErrorReply(
            code=ErrorCode.invalid_request,
            message=f"{request.url.path} takes {', '.join(methods)}, not {request.method}",
        )
        return JSONResponse(reply.model_dump(mode="json"), 405, {"Allow": ", ".join(methods)})
    return await http_exception_handler(request, error)


def create_app(settings: ApiSettings | None = None) -> FastAPI:
    """The app: the router's endpoints over one run store and one Zenoh node, opened at
    start-up and closed at shutdown."""
    settings = settings or ApiSettings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.settings = settings
        app.state.store = RunStore(settings.data_dir)
        app.state.node = Node(settings.network)
        try:
            yield
        finally:
            app.state.node.close()

    app = FastAPI(
        title="ShapeGrasp",
        version=__version__,
        summary="Visuo-haptic shape completion and grasping, as distributed services.",
        lifespan=lifespan,
        redirect_slashes=False,  # a run id with a slash in it gets a 404, not a redirect
    )
    app.add_exception_handler(RequestValidationError, invalid_request)
    app.add_exception_handler(ShapeGraspError, typed_error)
    app.add_exception_handler(StarletteHTTPException, http_error)

    @app.middleware("http")
    async def limit_body(
        request: Request, call_next: Callable[[Request], Awaitable[Response]]
    ) -> Response:
        """A body larger than `max_body_bytes` is refused before it is read."""
        length = request.headers.get("content-length", "0")
        if not length.isdigit() or int(length) > settings.max_body_bytes:
            error = PayloadTooLarge(
                f"request body of {length} bytes; at most {settings.max_body_bytes} are taken"
            )
            return JSONResponse(error.reply().model_dump(mode="json"), 413)
        return await call_next(request)

    app.include_router(router)
    return app


def _exit_stopped(signum: int, _: object) -> None:
    raise SystemExit(0)


class AnnouncedServer(uvicorn.Server):
    """uvicorn's server, announcing the API on Zenoh (liveliness and `info`) once its socket
    listens: a client that sees the token may post at once."""

    def __init__(self, config: uvicorn.Config, settings: ApiSettings) -> None:
        super().__init__(config)
        self.settings = settings
        self.instance_id = new_instance_id("api")
        self.started_at = time.time()

    async def startup(self, sockets: list | None = None) -> None:
        await super().startup(sockets)
        if not self.started:
            return
        node: Node = self.config.app.state.node
        settings = self.settings.model_dump(mode="json", exclude={"token"})
        node.serve(
            keys.INFO,
            lambda _: process_info("api", self.instance_id, self.started_at, [], settings),
            service="api",
            instance_id=self.instance_id,
        )
        node.declare_alive("api", self.instance_id)


def serve(settings: ApiSettings, host: str, port: int) -> int:
    """Run the API with uvicorn until SIGINT/SIGTERM; a signalled stop exits 0. Beyond
    loopback it needs a token."""
    if problem := exposure_problem(host, settings.token):
        raise InvalidRequest(problem)
    for signum in (signal.SIGINT, signal.SIGTERM):
        # A stop before uvicorn takes over its signals, or the one it re-raises once it has
        # shut down, ends the process with 0; ignoring it would leave an API nobody stops.
        signal.signal(signum, _exit_stopped)
    config = uvicorn.Config(
        create_app(settings), host=host, port=port, log_config=None, log_level="warning"
    )
    AnnouncedServer(config, settings).run()
    return 0
