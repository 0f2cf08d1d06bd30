"""The `shapegrasp` command line."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from shapegrasp import __version__
from shapegrasp.platform.errors import ShapeGraspError
from shapegrasp.platform.runtime import SERVICES, host_planners
from shapegrasp.platform.transport import DEFAULT_ENDPOINT, NetworkConfig
from shapegrasp.schemas import (
    DEFAULT_SOURCES,
    ArmName,
    CameraPlacement,
    CameraView,
    PointCloud,
)

ARMS = [arm.value for arm in ArmName]
PLANNERS = "planner worker processes (default: one per CPU core, at most 8: %(default)s here)"


def _network_options(parser: argparse.ArgumentParser, modes: bool = True) -> None:
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"Zenoh endpoint to join, e.g. {DEFAULT_ENDPOINT} (repeatable)",
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to listen on (default: an ephemeral loopback port)",
    )
    if modes:
        parser.add_argument(
            "--mode",
            choices=["peer", "client"],
            help="peer (default) or client of a router; overrides the configuration file",
        )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="JSON5",
        help="a Zenoh configuration file applied first (TLS, auth, ACL)",
    )
    parser.add_argument(
        "--data-dir",
        type=Path,
        default=Path("runs"),
        help="run store and artifacts (default: ./runs)",
        metavar="DIR",
    )


def _network(args: argparse.Namespace) -> NetworkConfig:
    return NetworkConfig(
        mode=getattr(args, "mode", None),
        connect=args.connect,
        listen=args.listen or None,
        config_file=args.zenoh_config,
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shapegrasp", description="Visuo-haptic shape completion and grasping services."
    )
    parser.add_argument("--version", action="version", version=f"shapegrasp {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    up = commands.add_parser("up", help="every service on this host plus the REST API")
    up.add_argument("--host", default="127.0.0.1", help="REST API address", metavar="HOST")
    up.add_argument("--port", type=int, default=8000, help="REST API port", metavar="PORT")
    up.add_argument(
        "--zenoh",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help="the endpoint of this host's peer network",
    )
    up.add_argument("--data-dir", type=Path, default=Path("runs"), metavar="DIR")
    up.add_argument(
        "--routed",
        action="store_true",
        help="a router process on --zenoh with every service its client, as across hosts",
    )
    up.add_argument(
        "--secure",
        type=Path,
        metavar="DIR",
        help="routed over TLS with a password per role and the ACL of `secure-setup DIR`",
    )
    up.add_argument("--planners", type=int, default=host_planners(), help=PLANNERS, metavar="N")

    demo = commands.add_parser(
        "demo", help="start the services, one grasp-and-complete run, the iteration table"
    )
    demo.add_argument("--port", type=int, default=8000, help="REST API port", metavar="PORT")
    demo.add_argument("--zenoh", default=DEFAULT_ENDPOINT, metavar="ENDPOINT")
    demo.add_argument("--data-dir", type=Path, default=Path("runs"), metavar="DIR")

    run = commands.add_parser("run", help="one grasp-and-complete run, as POST /runs does")
    run.add_argument(
        "--object",
        required=True,
        action="append",
        help="mesh (OBJ/STL/PLY) or URDF; again for more objects on the table, placed apart",
        metavar="PATH",
    )
    run.add_argument(
        "--target",
        default="1",
        help="the object to grasp by its id (1: nearest the workspace's centre), or all: "
        "clear the table",
        metavar="ID|all",
    )
    _simulated_robot_arguments(run)
    run.add_argument(
        "--max-iters", type=int, default=5, help="R, the most grasp attempts", metavar="R"
    )
    run.add_argument(
        "--explore",
        type=int,
        default=0,
        help="touches after the hold where the shape is least certain, for a better shape",
        metavar="N",
    )
    run.add_argument(
        "--sources",
        nargs="+",
        default=[s.value for s in DEFAULT_SOURCES],
        help="what feeds completion: visual camera_free_space gripper_free_space tactile wrist "
        f"(default: {' '.join(DEFAULT_SOURCES)})",
        metavar="SOURCE",
    )
    run.add_argument("--seed", type=int, default=0, metavar="S")
    run.add_argument(
        "--yaw", type=float, default=0.0, help="object yaw on the table, rad", metavar="RAD"
    )
    run.add_argument("--samples", type=int, default=60, help="planner surface samples", metavar="N")
    run.add_argument("--json", type=Path, help="the run's final status as JSON", metavar="OUT")
    run.add_argument(
        "--api", help="the API of a running cluster (default: start one here)", metavar="URL"
    )
    run.add_argument("--data-dir", type=Path, default=Path("runs"), metavar="DIR")

    bench = commands.add_parser("bench", help="the paper's tables, in simulation, on mesh files")
    bench.add_argument(
        "--objects",
        nargs="+",
        required=True,
        metavar="OBJECT",
        help="OBJ/STL/PLY/URDF files, or sets: household-test, household-train, urdfs-test",
    )
    _simulated_robot_arguments(bench)
    bench.add_argument(
        "--runs", type=int, default=2, help="runs per object (seeds 0..N-1)", metavar="N"
    )
    bench.add_argument(
        "--scene-size",
        type=int,
        default=0,
        help="scenes of N objects drawn from the set, each cleared from the table (target all) "
        "instead of runs on one object",
        metavar="N",
    )
    bench.add_argument(
        "--scenes", type=int, default=10, help="scenes, with --scene-size", metavar="K"
    )
    bench.add_argument("--max-iters", type=int, default=3, help="R, attempts per run", metavar="R")
    bench.add_argument(
        "--samples", type=int, default=60, help="planner surface samples", metavar="N"
    )
    bench.add_argument("--out", type=Path, required=True, help="results, summary.md, plots")
    bench.add_argument(
        "--api", help="the API of a running cluster (default: start one here)", metavar="URL"
    )
    bench.add_argument(
        "--planners",
        type=int,
        default=host_planners(),
        help="planner workers of the cluster it starts (default: one per CPU core, at most 8: "
        "%(default)s here)",
        metavar="N",
    )
    bench.add_argument(
        "--against",
        type=Path,
        help="an earlier bench's --out, compared run for run in summary.md",
        metavar="DIR",
    )
    bench.add_argument(
        "--report", type=Path, metavar="DIR", help="also write the headline for the docs here"
    )

    render = commands.add_parser(
        "render", help="a PNG of the simulated hand closed at a grasp on an object"
    )
    render.add_argument(
        "--object", type=Path, required=True, help="mesh (OBJ/STL/PLY) or URDF", metavar="PATH"
    )
    render.add_argument(
        "--scale", type=float, default=1.0, help="mesh units to metres", metavar="S"
    )
    render.add_argument(
        "--yaw", type=float, default=0.0, help="object yaw on the table, rad", metavar="RAD"
    )
    render.add_argument(
        "--gripper", default="robotiq_2f85", help="robotiq_2f85, barrett or a spec", metavar="G"
    )
    render.add_argument(
        "--grasp",
        type=Path,
        help="GraspRequest JSON (default: a top grasp over the object)",
        metavar="JSON",
    )
    render.add_argument("--lift", action="store_true", help="picture after lifting 0.10 m")
    render.add_argument("--out", type=Path, required=True, help="PNG file to write")

    complete = commands.add_parser(
        "complete", help="complete one shape from a cloud, or from a depth image in a bag"
    )
    seen = complete.add_mutually_exclusive_group(required=True)
    seen.add_argument("--cloud", type=Path, help="PLY (normals optional)", metavar="PLY")
    seen.add_argument(
        "--bag",
        type=Path,
        help="a ROS 2 bag (folder, .mcap or .db3) or ROS 1 .bag: one depth image and its camera "
        "info; segmented as in a run",
        metavar="BAG",
    )
    complete.add_argument(
        "--camera",
        type=Path,
        metavar="CAMERA.json",
        help="the camera that saw the cloud (look-at or K and pose, in the cloud's frame): its "
        "free space bounds the shape, as in a run",
    )
    complete.add_argument(
        "--viewpoint",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        help="with --cloud and no --camera: where the sensor stood (default: the PLY's "
        "`comment viewpoint`, else where the normals face)",
    )
    complete.add_argument(
        "--no-viewpoint",
        action="store_true",
        help="with --cloud: complete from the points alone, without the space before them",
    )
    complete.add_argument(
        "--depth-topic", help="with --bag: sensor_msgs/Image, 16UC1 or 32FC1", metavar="TOPIC"
    )
    complete.add_argument(
        "--info-topic", help="with --bag: its sensor_msgs/CameraInfo", metavar="TOPIC"
    )
    complete.add_argument(
        "--image-index", type=int, default=0, help="with --bag: which image, from 0", metavar="N"
    )
    complete.add_argument(
        "--world-frame",
        default="world",
        help="with --bag: the tf frame to complete in, z up, table top at z = 0; where the "
        "bag's transforms do not link it to the image, the table seen defines the frame",
        metavar="FRAME",
    )
    complete.add_argument(
        "--free-space",
        type=Path,
        action="append",
        default=[],
        help="PLY of points outside",
        metavar="PLY",
    )
    complete.add_argument("--method", default="igr", choices=["igr", "convex_hull", "mirror"])
    complete.add_argument("--out", type=Path, required=True, help="mesh file (OBJ or PLY)")
    complete.add_argument("--json", type=Path, help="result and timing as JSON", metavar="OUT")

    plan = commands.add_parser("plan", help="Algorithm 1 on a mesh: sorted grasps and timing")
    plan.add_argument("mesh", type=Path, help="watertight mesh (OBJ/STL/PLY), z up, metres")
    plan.add_argument("--gripper", default="robotiq_2f85", metavar="G")
    plan.add_argument(
        "--workers", type=int, default=2, help="local workers to start if none run", metavar="N"
    )
    plan.add_argument(
        "--samples", type=int, default=300, help="surface points sampled", metavar="N"
    )
    plan.add_argument(
        "--rotations", type=int, default=1, help="turns about the approach axis", metavar="N"
    )
    plan.add_argument("--seed", type=int, default=0, metavar="S")
    plan.add_argument(
        "--first-k", type=int, help="answer once k good grasps are known", metavar="K"
    )
    plan.add_argument("--connect", help="join this Zenoh endpoint instead of starting workers")
    plan.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="JSON5",
        help="with --connect: a Zenoh configuration (e.g. secure-setup's operator.json5)",
    )
    plan.add_argument("--json", type=Path, metavar="OUT")

    metrics = commands.add_parser("metrics", help="CD, HD, JS, precision/recall/F1 of a mesh")
    metrics.add_argument("--pred", type=Path, required=True, help="predicted mesh", metavar="MESH")
    metrics.add_argument("--gt", type=Path, required=True, help="ground-truth mesh", metavar="MESH")
    metrics.add_argument("--json", type=Path, metavar="OUT")

    train = commands.add_parser(
        "train-completion", help="train the shape prior (checkpoints and resumes in --work)"
    )
    train.add_argument("--work", type=Path, default=Path("runs/train-completion"), metavar="DIR")
    train.add_argument("--out", type=Path, help="weights file (default: the shipped prior.pt)")
    train.add_argument(
        "--steps", type=int, default=2_000, help="steps (cosine schedule)", metavar="N"
    )
    train.add_argument("--procedural", type=int, default=480, help="procedural shapes", metavar="N")
    train.add_argument(
        "--urdfs", type=int, default=240, help="pybullet_data random_urdfs", metavar="N"
    )
    train.add_argument(
        "--household-copies",
        type=int,
        default=8,
        help="instances per household train object",
        metavar="N",
    )
    train.add_argument("--seed", type=int, default=7, metavar="S")
    train.add_argument(
        "--device", default=None, help="default: cuda when available, else cpu", metavar="DEVICE"
    )

    worker = commands.add_parser("worker", help="one service process joining a cluster")
    worker.add_argument("service", choices=sorted(SERVICES))
    worker.add_argument("--instance-id", help="default: service-host-random", metavar="ID")
    worker.add_argument(
        "--robot-id", default="sim", help="robot_bridge: the robot's id", metavar="ID"
    )
    worker.add_argument(
        "--settings", type=Path, metavar="FILE", help="the service's settings, JSON or TOML"
    )
    worker.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="one setting, over the file and SHAPEGRASP_<SERVICE>_<FIELD> (repeatable)",
    )
    _network_options(worker)

    router = commands.add_parser(
        "router",
        help="a Zenoh router for services on several hosts (default listen tcp/0.0.0.0:7447)",
    )
    _network_options(router, modes=False)

    secure = commands.add_parser(
        "secure-setup",
        help="CA, router certificate, a password per role, router ACL and "
        "one Zenoh configuration per role",
    )
    secure.add_argument("out", type=Path, help="directory to write (keys are mode 600)")
    secure.add_argument(
        "--router",
        action="append",
        required=True,
        metavar="NAME",
        help="DNS name or IP address clients reach the router by (repeatable)",
    )
    secure.add_argument("--port", type=int, default=7447, metavar="PORT")

    viewer = commands.add_parser("viewer", help="the live 3D view of every run, in the browser")
    viewer.add_argument(
        "--host", default="127.0.0.1", help="address the viewer listens on", metavar="HOST"
    )
    viewer.add_argument("--port", type=int, default=8080, metavar="PORT")
    _network_options(viewer)

    api = commands.add_parser("api", help="the REST control plane alone")
    api.add_argument("--host", default="127.0.0.1", metavar="HOST")
    api.add_argument("--port", type=int, default=8000, metavar="PORT")
    api.add_argument(
        "--token-file",
        type=Path,
        help="bearer token for mutating requests (default: $SHAPEGRASP_API_TOKEN); required "
        "beyond loopback",
        metavar="FILE",
    )
    _network_options(api)

    schemas = commands.add_parser("schemas", help="the message schemas")
    schemas_commands = schemas.add_subparsers(dest="schemas_command", required=True)
    export = schemas_commands.add_parser("export", help="write JSON Schema files")
    export.add_argument("directory", type=Path)
    return parser


def _simulated_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """The hand, the arm under it and the cameras of a simulated run (`run`, `bench`)."""
    parser.add_argument(
        "--gripper", default="robotiq_2f85", help="robotiq_2f85, barrett or a spec", metavar="G"
    )
    parser.add_argument(
        "--arm",
        default="kuka_iiwa",
        choices=ARMS,
        help="the arm under the hand (none: the hand alone)",
    )
    parser.add_argument(
        "--depth",
        default="perfect",
        choices=["perfect", "active_stereo"],
        help="the simulated cameras' depth (active_stereo: RealSense D435-like)",
    )
    parser.add_argument(
        "--camera",
        type=Path,
        metavar="CAMERA.json",
        help="where the simulated table camera stands (a camera file: look-at or K and pose; "
        "default: 0.6 m from the object, 0.3 m up)",
    )


def _placement(args: argparse.Namespace) -> CameraPlacement | None:
    from shapegrasp.geometry.camera_file import read_placement

    return read_placement(args.camera) if args.camera else None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ShapeGraspError as error:
        print(f"shapegrasp {args.command}: {error.code.value}: {error.message}", file=sys.stderr)
        return 2


def _up(args: argparse.Namespace) -> int:
    from shapegrasp.cluster.supervisor import Cluster, run_up, with_planners
    from shapegrasp.platform.logs import configure_logging

    configure_logging("up", "supervisor")
    cluster = Cluster(
        args.data_dir,
        args.zenoh,
        args.host,
        args.port,
        services=with_planners(args.planners),
        routed=args.routed,
        secure_dir=args.secure,
    )
    return run_up(cluster)


def _demo(args: argparse.Namespace) -> int:
    from shapegrasp.app.demo import run_demo
    from shapegrasp.cluster.supervisor import Cluster, with_planners
    from shapegrasp.platform.logs import configure_logging

    configure_logging("demo", "supervisor", logging.WARNING)
    return run_demo(
        Cluster(
            args.data_dir,
            args.zenoh,
            api_port=args.port,
            log_dir=args.data_dir / "logs",
            services=with_planners(host_planners()),
        )
    )


def _worker(args: argparse.Namespace) -> int:
    from shapegrasp.platform.runtime import run_service

    return run_service(
        args.service,
        _network(args),
        args.data_dir,
        args.instance_id,
        args.robot_id,
        args.settings,
        args.set,
    )


def _router(args: argparse.Namespace) -> int:
    from shapegrasp.cluster.router import run_router

    return run_router(_network(args))


def _secure_setup(args: argparse.Namespace) -> int:
    from shapegrasp.cluster.security import write_secure_setup

    written = write_secure_setup(args.out, args.router, args.port)
    print(f"wrote {len(written)} configurations to {args.out}: {', '.join(sorted(written))}")
    return 0


def _viewer(args: argparse.Namespace) -> int:
    from shapegrasp.platform.runtime import run_service

    overrides = [f"host={args.host}", f"port={args.port}"]
    return run_service("viewer", _network(args), args.data_dir, overrides=overrides)


def _api(args: argparse.Namespace) -> int:
    import os

    from shapegrasp.platform.logs import configure_logging
    from shapegrasp.services.orchestrator.api import ApiSettings, serve

    configure_logging("api", f"{args.host}:{args.port}")
    token = os.environ.get("SHAPEGRASP_API_TOKEN") or None
    if args.token_file:
        token = args.token_file.read_text().strip()
    settings = ApiSettings(data_dir=args.data_dir, network=_network(args), token=token)
    return serve(settings, args.host, args.port)


def _train_completion(args: argparse.Namespace) -> int:
    import torch

    from shapegrasp.services.completion.train import SHIPPED, TrainConfig, train

    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    config = TrainConfig(args.steps, args.procedural, args.urdfs, args.household_copies, args.seed)
    out = train(args.work, args.out or SHIPPED, config, device=device)
    print(f"wrote {out}")
    return 0


def _schemas(args: argparse.Namespace) -> int:
    from shapegrasp.platform.export import export_json_schemas

    *schemas, table = export_json_schemas(args.directory)
    print(f"wrote {len(schemas)} JSON Schema files and {table.name} to {args.directory}")
    return 0


def _object_id(text: str) -> int:
    from shapegrasp.platform.errors import InvalidRequest

    try:
        return int(text)
    except ValueError:
        raise InvalidRequest(f"--target must be an object id or all, got {text!r}") from None


def _run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from shapegrasp.app.client import follow, iteration_table, object_table
    from shapegrasp.app.demo import local_run
    from shapegrasp.cluster.supervisor import Cluster, with_planners
    from shapegrasp.geometry.meshes import object_file_problem
    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.platform.logs import configure_logging
    from shapegrasp.schemas import PlacedObject, RunRequest, RunState

    first, *more = (str(Path(path).expanduser().resolve()) for path in args.object)
    try:
        request = RunRequest(
            object=first,
            others=[PlacedObject(object=path) for path in more],
            target=args.target if args.target == "all" else _object_id(args.target),
            gripper=args.gripper,
            arm=args.arm,
            max_iters=args.max_iters,
            explore=args.explore,
            sources=args.sources,
            seed=args.seed,
            object_yaw=args.yaw,
            planner_samples=args.samples,
            depth=args.depth,
            camera=_placement(args),
        )
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, "run request") from None
    for path in [request.object, *(o.object for o in request.others)]:
        if problem := object_file_problem(Path(path)):
            raise InvalidRequest(problem)
    if args.api:
        status = follow(args.api, request)
    else:
        configure_logging("run", "supervisor", logging.WARNING)
        cluster = Cluster.on_free_ports(
            args.data_dir, log_dir=args.data_dir / "logs", services=with_planners(host_planners())
        )
        status, _, _ = local_run(cluster, request)
    print(iteration_table(status))
    if status.objects:
        print(object_table(status))
    if args.json:
        args.json.write_text(status.model_dump_json(indent=2) + "\n")
    print(f"run {status.run_id}: {status.state.value}, {'held' if status.success else 'not held'}")
    if status.error:
        print(f"error: {status.error}", file=sys.stderr)
    return 0 if status.state is RunState.succeeded else 1


def _bench(args: argparse.Namespace) -> int:
    import shlex
    import time

    from shapegrasp.app.bench import (
        BenchConfig,
        finished_runs,
        grasp_report,
        objects_of,
        planned_runs,
        run_bench,
    )
    from shapegrasp.evaluation.report import machine, save
    from shapegrasp.evaluation.tables import result_of, write_summary
    from shapegrasp.geometry.meshes import object_file_problem
    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.schemas.robot import DepthModel

    objects = objects_of(args.objects)
    for path in objects:
        if problem := object_file_problem(path.expanduser().resolve()):
            raise InvalidRequest(problem)
    if args.scene_size:
        return _scene_bench(args, objects)
    earlier = (args.against, finished_runs(args.against)) if args.against else None
    config = BenchConfig(
        objects,
        args.gripper,
        args.runs,
        args.max_iters,
        args.out,
        args.samples,
        args.arm,
        DepthModel(args.depth),
        _placement(args),
    )
    planned_runs(config)  # refuses a bad gripper or count before a cluster starts
    started = time.perf_counter()
    done = _on_a_cluster(args, lambda api: run_bench(config, api))
    results = [result_of(status) for _, status in done]
    command = "shapegrasp " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    written = write_summary(results, args.out, command, machine(), earlier, config.sensing())
    if args.report:
        written.append(save(grasp_report(config, results, command), args.report))
    print(
        f"bench: {len(done)} runs in {time.perf_counter() - started:.0f} s; wrote "
        f"{', '.join(str(p) for p in written)} and {args.out / 'results.json'}"
    )
    return 0


T = TypeVar("T")


def _on_a_cluster(args: argparse.Namespace, work: Callable[[str], T]) -> T:
    """`work` on the API of `args.api`, or of a cluster started here for it (with
    `args.planners` workers, its store and logs in `args.out`)."""
    from shapegrasp.app.demo import START_TIMEOUT_S
    from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services, with_planners
    from shapegrasp.platform.logs import configure_logging

    if args.api:
        return work(args.api)
    configure_logging("bench", "supervisor", logging.WARNING)
    cluster = Cluster.on_free_ports(
        args.out / "store", log_dir=args.out / "logs", services=with_planners(args.planners)
    )
    with running(cluster) as (node, _):
        wait_for_services(node, cluster.announced(), START_TIMEOUT_S)
        return work(f"http://{cluster.api_host}:{cluster.api_port}")


def _scene_bench(args: argparse.Namespace, objects: list[Path]) -> int:
    import shlex
    import time

    from shapegrasp.app.scenes import SceneConfig, planned_scenes, run_scenes, scene_report
    from shapegrasp.evaluation.report import save
    from shapegrasp.schemas.robot import DepthModel

    config = SceneConfig(
        objects,
        args.scene_size,
        args.scenes,
        args.gripper,
        args.max_iters,
        args.out,
        args.samples,
        args.arm,
        DepthModel(args.depth),
    )
    planned_scenes(config)  # refuses a bad size or gripper before a cluster starts
    started = time.perf_counter()
    done = _on_a_cluster(args, lambda api: run_scenes(config, api))
    command = "shapegrasp " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = scene_report(config, done, command)
    summary = args.out / "scenes.md"
    summary.write_text(f"# {next(iter(report.rows))}\n\n`{command}`\n\n{report.details}\n")
    for label, row in report.rows.items():
        print(f"{label}: " + ", ".join(f"{k} {v}" for k, v in row.items()))
    print(report.details)
    written = [summary]
    if args.report:
        written.append(save(report, args.report))
    print(
        f"bench: {len(done)} scenes in {time.perf_counter() - started:.0f} s; wrote "
        f"{', '.join(str(p) for p in written)}"
    )
    return 0


def _render(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.schemas import GraspRequest, SceneRequest
    from shapegrasp.services.robot_bridge.picture import grasp_picture, save_png

    try:
        scene = SceneRequest(
            object=str(args.object), scale=args.scale, yaw=args.yaw, gripper=args.gripper
        )
        grasp = GraspRequest.model_validate_json(args.grasp.read_bytes()) if args.grasp else None
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, "render request") from None
    except OSError as error:
        raise InvalidRequest(f"cannot read --grasp: {error}") from None
    picture, held = grasp_picture(scene, grasp, args.lift)
    path = save_png(picture, args.out)
    print(f"wrote {path} ({'held' if held else 'not held'})")
    return 0


def _read(path: Path, what: str):
    import trimesh

    from shapegrasp.platform.errors import InvalidRequest

    try:
        return trimesh.load(path, process=False)
    except Exception as error:
        raise InvalidRequest(f"cannot read {what} {str(path)!r}: {error}") from None


def _complete(args: argparse.Namespace) -> int:
    import json

    from shapegrasp.geometry.camera_file import read_camera
    from shapegrasp.geometry.files import read_cloud, write_mesh
    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.schemas import CompletionRequest, FreeSpace
    from shapegrasp.services.completion.complete import complete
    from shapegrasp.services.completion.infer import Completer

    if args.bag is not None:
        cloud, camera, seen = _bag_view(args)
    else:
        if args.depth_topic or args.info_topic:
            raise InvalidRequest("--depth-topic and --info-topic go with --bag, not --cloud")
        cloud, seen = read_cloud(args.cloud), {}
        camera = read_camera(args.camera) if args.camera else None
    if camera is not None and (args.viewpoint is not None or args.no_viewpoint):
        raise InvalidRequest(
            "--viewpoint and --no-viewpoint go with a bare cloud: the camera says where it stood"
        )
    viewpoint = None if camera is not None else _viewpoint(args, cloud, seen)
    request = CompletionRequest(
        cloud=cloud,
        camera=camera,
        viewpoint=viewpoint,
        free_space=[FreeSpace(source="camera", cloud=read_cloud(p)) for p in args.free_space],
        method=args.method,
    )
    result = complete(request, Completer() if args.method == "igr" else None)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_mesh(result.mesh, args.out)
    summary = {
        "mesh": str(args.out),
        "method": result.method,
        "watertight": result.watertight,
        "vertices": len(result.mesh.vertices),
        "faces": len(result.mesh.faces),
        "warnings": [*seen.pop("warnings", []), *result.warnings],
        **seen,
        "timing": result.timing.model_dump(),
    }
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"wrote {args.out} ({result.method}, {result.timing.total_s:.2f} s)")
    return 0


def _viewpoint(
    args: argparse.Namespace, cloud: PointCloud, said: dict[str, object]
) -> tuple[float, float, float] | None:
    """Where the bare cloud's sensor stood, and what said so (into `said`)."""
    from shapegrasp.geometry.files import read_viewpoint
    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.services.completion.viewpoint import implied_viewpoint

    if args.viewpoint is not None and args.no_viewpoint:
        raise InvalidRequest("--viewpoint and --no-viewpoint contradict each other")
    if args.no_viewpoint:
        return None
    found, source = args.viewpoint, "--viewpoint"
    if found is None and (found := read_viewpoint(args.cloud)) is not None:
        source = "the cloud file"
    if found is None and cloud.normals is not None:
        found, source = implied_viewpoint(cloud.points, cloud.normals), "the normals"
    if found is None:
        said.setdefault("warnings", []).append(
            "no viewpoint (no normals, none in the file, no --viewpoint): completed from the "
            "points alone"
        )
        return None
    said["viewpoint"], said["viewpoint_from"] = [float(v) for v in found], source
    return tuple(float(v) for v in found)


def _bag_view(args: argparse.Namespace) -> tuple[PointCloud, CameraView, dict[str, object]]:
    """The object's cloud and the camera of one depth image of a bag, and what to say of
    them: the frame they are in and how it was found."""
    from shapegrasp.platform.errors import InvalidRequest
    from shapegrasp.ros2.bags import read_depth_frame
    from shapegrasp.schemas import RGBDFrame
    from shapegrasp.services.perception.segment import camera_pose_on_table, segment

    if not (args.depth_topic and args.info_topic):
        raise InvalidRequest("--bag needs --depth-topic and --info-topic")
    if args.camera:
        raise InvalidRequest("--camera goes with --cloud: a bag's camera is its camera info")
    found = read_depth_frame(
        args.bag, args.depth_topic, args.info_topic, args.image_index, args.world_frame
    )
    pose, frame = found.camera_pose, args.world_frame
    if pose is None:
        pose, frame = camera_pose_on_table(found.depth, found.intrinsics), "table"
    rgbd = RGBDFrame(depth=found.depth, intrinsics=found.intrinsics, camera_pose=pose)
    segmented = segment(rgbd)
    said = {
        "frame": frame,
        "camera_frame": found.frame_id,
        "camera_pose": pose.model_dump(mode="json"),
        "stamp_ns": found.stamp_ns,
        "warnings": found.warnings,
    }
    cloud = PointCloud(points=segmented.points, normals=segmented.normals)
    return cloud, rgbd.view(), said


def _metrics(args: argparse.Namespace) -> int:
    import json
    import time

    from shapegrasp.evaluation.metrics import shape_metrics

    started = time.perf_counter()
    values = shape_metrics(_read(args.pred, "mesh"), _read(args.gt, "mesh"))
    summary = values.model_dump() | {"timing": {"total_s": time.perf_counter() - started}}
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


def _plan(args: argparse.Namespace) -> int:
    import tempfile
    import time
    import uuid
    from contextlib import ExitStack

    import trimesh
    from pydantic import ValidationError

    from shapegrasp.cluster.supervisor import Cluster, running
    from shapegrasp.platform import keys
    from shapegrasp.platform.errors import InvalidRequest, Unreachable
    from shapegrasp.platform.transport import Node
    from shapegrasp.schemas import PlanJob, PlannerParams, TriangleMesh
    from shapegrasp.services.planner.jobs import plan_on_workers

    mesh = _read(args.mesh, "mesh")
    if not isinstance(mesh, trimesh.Trimesh):
        raise InvalidRequest(f"{str(args.mesh)!r} holds no single triangle mesh")
    try:
        job = PlanJob(
            job_id=uuid.uuid4().hex[:12],
            gripper=args.gripper,
            first_k=args.first_k,
            mesh=TriangleMesh(vertices=mesh.vertices, faces=mesh.faces),
            params=PlannerParams(samples=args.samples, rotations=args.rotations, seed=args.seed),
        )
    except ValidationError as error:
        raise InvalidRequest.from_validation(error, "plan request") from None
    with ExitStack() as stack:
        if args.connect:
            network = NetworkConfig(connect=[args.connect], config_file=args.zenoh_config)
            node = stack.enter_context(Node(network))
        else:
            scratch = stack.enter_context(tempfile.TemporaryDirectory())
            cluster = Cluster.on_free_ports(
                Path(scratch), services=("planner",) * args.workers, api=False
            )
            node, _ = stack.enter_context(running(cluster))
            deadline = time.monotonic() + 60
            while len(node.members("planner", 1.0)) < args.workers:
                if time.monotonic() > deadline:
                    raise Unreachable(f"{args.workers} planner workers did not start in 60 s")
        if not node.reachable(keys.PLANNER_PREPARE, 30.0):
            raise Unreachable("no planner answers on the network")
        result = plan_on_workers(node, job)
    if args.json:
        args.json.write_text(result.model_dump_json(indent=1) + "\n")
    t = result.timing
    print(
        f"{result.candidates_generated} candidates, {result.candidates_simulated} simulated "
        f"in {t.total_s:.1f} s ({result.candidates_simulated / max(t.total_s, 1e-9):.1f}/s) "
        f"on {len(result.chunks_by_worker)} workers; rejected: {result.rejected_by_reason}"
    )
    for grasp in result.grasps[:5]:
        print(
            f"  q {grasp.quality:8.2f}  position {[round(v, 3) for v in grasp.pose.position]}"
            f"  d {grasp.approach_distance:.2f}  {grasp.preshape}  by {grasp.worker}"
        )
    if result.reason:
        print(f"no grasps: {result.reason}")
    return 0


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "up": _up,
    "demo": _demo,
    "run": _run,
    "bench": _bench,
    "render": _render,
    "complete": _complete,
    "plan": _plan,
    "metrics": _metrics,
    "train-completion": _train_completion,
    "worker": _worker,
    "router": _router,
    "secure-setup": _secure_setup,
    "viewer": _viewer,
    "api": _api,
    "schemas": _schemas,
}
"""Each subcommand of `build_parser` and the function that runs it."""
