"""The `shapegrasp` command line."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from shapegrasp import __version__
from shapegrasp.errors import ShapeGraspError
from shapegrasp.runtime import SERVICES
from shapegrasp.transport import DEFAULT_ENDPOINT, NetworkConfig


def _network_options(parser: argparse.ArgumentParser) -> None:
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
    )


def _network(args: argparse.Namespace) -> NetworkConfig:
    config = NetworkConfig(connect=args.connect, config_file=args.zenoh_config)
    if args.listen:
        config.listen = args.listen
    return config


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="shapegrasp", description="Visuo-haptic shape completion and grasping services."
    )
    parser.add_argument("--version", action="version", version=f"shapegrasp {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    up = commands.add_parser("up", help="every service on this host plus the REST API")
    up.add_argument("--host", default="127.0.0.1", help="REST API address")
    up.add_argument("--port", type=int, default=8000, help="REST API port")
    up.add_argument(
        "--zenoh",
        default=DEFAULT_ENDPOINT,
        metavar="ENDPOINT",
        help="the endpoint of this host's peer network",
    )
    up.add_argument("--data-dir", type=Path, default=Path("runs"))

    demo = commands.add_parser("demo", help="start the services, see and segment an object")
    demo.add_argument("--port", type=int, default=8000, help="REST API port")
    demo.add_argument("--zenoh", default=DEFAULT_ENDPOINT, metavar="ENDPOINT")
    demo.add_argument("--data-dir", type=Path, default=Path("runs"))

    render = commands.add_parser(
        "render", help="a PNG of the simulated hand closed at a grasp on an object"
    )
    render.add_argument("--object", type=Path, required=True, help="mesh (OBJ/STL/PLY) or URDF")
    render.add_argument("--scale", type=float, default=1.0, help="mesh units to metres")
    render.add_argument("--yaw", type=float, default=0.0, help="object yaw on the table, rad")
    render.add_argument("--gripper", default="robotiq_2f85", help="robotiq_2f85, barrett or a spec")
    render.add_argument(
        "--grasp", type=Path, help="GraspRequest JSON (default: a top grasp over the object)"
    )
    render.add_argument("--lift", action="store_true", help="picture after lifting 0.10 m")
    render.add_argument("--out", type=Path, required=True, help="PNG file to write")

    worker = commands.add_parser("worker", help="one service process joining a cluster")
    worker.add_argument("service", choices=sorted(SERVICES))
    worker.add_argument("--instance-id", help="default: service-host-random")
    worker.add_argument("--robot-id", default="sim", help="robot_bridge: the robot's id")
    _network_options(worker)

    api = commands.add_parser("api", help="the REST control plane alone")
    api.add_argument("--host", default="127.0.0.1")
    api.add_argument("--port", type=int, default=8000)
    _network_options(api)

    schemas = commands.add_parser("schemas", help="the message schemas")
    schemas_commands = schemas.add_subparsers(dest="schemas_command", required=True)
    export = schemas_commands.add_parser("export", help="write JSON Schema files")
    export.add_argument("directory", type=Path)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except ShapeGraspError as error:
        print(f"shapegrasp {args.command}: {error.code.value}: {error.message}", file=sys.stderr)
        return 2


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "up":
        from shapegrasp.logs import configure_logging
        from shapegrasp.supervisor import Cluster, run_up

        configure_logging("up", "supervisor")
        return run_up(Cluster(args.data_dir, args.zenoh, args.host, args.port))
    if args.command == "demo":
        from shapegrasp.demo import run_demo
        from shapegrasp.logs import configure_logging
        from shapegrasp.supervisor import Cluster

        configure_logging("demo", "supervisor", logging.WARNING)
        return run_demo(Cluster(args.data_dir, args.zenoh, api_port=args.port))
    if args.command == "worker":
        from shapegrasp.runtime import run_service

        return run_service(
            args.service, _network(args), args.data_dir, args.instance_id, args.robot_id
        )
    if args.command == "api":
        from shapegrasp.logs import configure_logging
        from shapegrasp.services.orchestrator.api import ApiSettings, serve

        configure_logging("api", f"{args.host}:{args.port}")
        return serve(
            ApiSettings(data_dir=args.data_dir, network=_network(args)), args.host, args.port
        )
    if args.command == "render":
        return _render(args)
    if args.command == "schemas":
        from shapegrasp.schemas.export import export_json_schemas

        written = export_json_schemas(args.directory)
        print(f"wrote {len(written)} JSON Schema files to {args.directory}")
        return 0
    raise AssertionError(args.command)


def _render(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from shapegrasp.errors import InvalidRequest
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
