"""This planner against the authors' (`pybullet-grasper` 0.0.2), on the same meshes, the same
surface points and the same two cores: time to a good verified top-1, time to the full
ranked set, and whether each planner's top-1 holds in the robot bridge's world.

    .venv/bin/python bench/planner_vs_peer.py [--yaws 3] [--out runs/planner-vs-peer.jsonl] \\
        [--peer-venv /tmp/peer] [--report docs/results]

The peer's virtual environment is made at `--peer-venv` when it is missing
(`bench/peer_planner.py --setup`).

Meshes: the household test split (`services/completion/household.py`, never trained on; one
of each identical file), two held-out random_urdfs (12 cm) and the bundled bottle, each set on
the bridge's table at `--yaws` yaws; both planners plan on the true mesh as it stands there.
Ours samples as many surface points as the peer does (its rule: area × 10⁴ per m², clamped to
250–500) and runs on a cluster of two planner workers, started once (as `shapegrasp up`
does), with three jobs per placement: `first_k` 1, `first_k` 5 and the full ranked set. The
peer runs in its own virtual environment (it pins numpy<2) with two processes.

"Good top-1 at" is the wall time of the first of those three answers whose top-1 has a q at
least the 10th-best q of our full ranked set (the full set's own top-1 always does). A top-1
"holds" when the bridge finds that planner's best feasible grasp feasible, executes it and
the object is still held after the 0.10 m lift. The peer's poses are its hand's base at the
start pose (0.10 m out); its grasp is that pose moved 0.10 m along the hand's z, which is this
project's palm frame (the same URDF rooted at the hand).

Each finished placement is appended to `--out` as one JSON line; a rerun skips those already
there, so an interrupted benchmark resumes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from collections import Counter
from pathlib import Path

import numpy as np
import trimesh

from shapegrasp.app.demo import DEMO_OBJECT
from shapegrasp.cluster.supervisor import Cluster, running
from shapegrasp.evaluation.report import BenchReport, save
from shapegrasp.platform.transport import Node
from shapegrasp.schemas import (
    GraspRequest,
    GroundTruthRequest,
    LiftRequest,
    PlanJob,
    PlannerParams,
    PlanResult,
    Pose,
    SceneRequest,
    TriangleMesh,
)
from shapegrasp.services.completion import household
from shapegrasp.services.completion.dataset import upright_mesh, urdf_mesh
from shapegrasp.services.planner.jobs import plan_on_workers
from shapegrasp.services.robot_bridge.backend import SimulatedRobot

ROOT = Path(__file__).resolve().parents[1]
PEER = ROOT / "bench" / "peer_planner.py"
PEER_GRIPPER = {"robotiq_2f85": "robotiq", "barrett": "barrett"}
APPROACH = 0.10
"""the peer's hand moves this far along its z from the pose it reports to the grasp"""
HELD_OUT_URDFS = (906, 912)
TOP = 10
"""a good top-1 is one of this many best of our full ranked set"""
WORKERS = 2


def peer_points(mesh: trimesh.Trimesh) -> int:
    """The number of surface points the peer samples on `mesh` (its own rule)."""
    return int(np.clip(int(mesh.area * 10_000), 250, 500))


def objects(folder: Path) -> dict[str, Path]:
    """Object files by name: the household test split (one per distinct file), two held-out
    random_urdfs and the bundled bottle."""
    out: dict[str, Path] = {"bottle": DEMO_OBJECT}
    seen: set[str] = set()
    for name in household.names("test"):
        path = household.HOUSEHOLD / f"{name}.ply"
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        if digest not in seen:
            seen.add(digest)
            out[name] = path
    for index in HELD_OUT_URDFS:
        mesh = urdf_mesh(index)
        if mesh is not None:
            out[f"urdf_{index}"] = folder / f"urdf_{index}.obj"
            upright_mesh(mesh, 0.12).export(out[f"urdf_{index}"])
    return out


def world_mesh(robot: SimulatedRobot, scene: SceneRequest) -> trimesh.Trimesh:
    """The object set on the bridge's table: its true mesh in world coordinates."""
    robot.scene(scene)
    truth = robot.ground_truth(GroundTruthRequest()).mesh
    return trimesh.Trimesh(truth.vertices, truth.faces)


def ours(node: Node, mesh: trimesh.Trimesh, gripper: str, points: int) -> dict[str, PlanResult]:
    """Our three answers on `mesh`: `first_k` 1, `first_k` 5 and the full ranked set."""
    out = {}
    for mode, first_k in (("first_k=1", 1), ("first_k=5", 5), ("full", None)):
        job = PlanJob(
            job_id=uuid.uuid4().hex[:12],
            mesh=TriangleMesh(vertices=mesh.vertices, faces=mesh.faces),
            gripper=gripper,
            params=PlannerParams(samples=points),
            first_k=first_k,
        )
        out[mode] = plan_on_workers(node, job)
    return out


def peer(python: str, mesh: Path, gripper: str, out: Path) -> tuple[dict, list[GraspRequest]]:
    command = [python, str(PEER), str(mesh), PEER_GRIPPER[gripper], "--procs", str(WORKERS)]
    subprocess.run(
        [*command, "--json", str(out), "--top", "50"],
        check=True,
        capture_output=True,
        text=True,
    )
    result = json.loads(out.read_text())
    grasps = []
    for grasp in result["best"]:
        if grasp["quality"] <= 0:
            continue
        start = Pose(position=grasp["position"], orientation=grasp["quaternion_xyzw"]).matrix()
        start[:3, 3] += APPROACH * start[:3, 2]
        grasps.append(GraspRequest(pose=Pose.from_matrix(start)))
    return result, grasps


def top1_holds(robot: SimulatedRobot, scene: SceneRequest, grasps: list[GraspRequest]) -> bool:
    """Execute the best grasp the bridge finds feasible; whether the lift holds the object."""
    for request in grasps:
        robot.scene(scene)
        if robot.check_grasp(request).feasible:
            robot.execute_grasp(request)
            return robot.lift(LiftRequest()).held
    return False


def good_top1_at(answers: dict[str, PlanResult]) -> tuple[str, float]:
    """The first answer whose top-1 is among the TOP best of the full set, and its time."""
    full = [g.quality for g in answers["full"].grasps]
    bar = sorted(full, reverse=True)[min(TOP, len(full)) - 1] if full else 0.0
    for mode, answer in answers.items():
        best = answer.grasps[0].quality if answer.grasps else 0.0
        if best > 0 and best >= bar:
            return mode, answer.timing.total_s
    return "full", answers["full"].timing.total_s


def placement(
    node: Node, robot: SimulatedRobot, python: str, gripper: str, name: str, path: Path, yaw: float
) -> dict:
    scene = SceneRequest(object=str(path), gripper=gripper, yaw=yaw)
    mesh = world_mesh(robot, scene)
    points = peer_points(mesh)
    answers = ours(node, mesh, gripper, points)
    with tempfile.TemporaryDirectory() as scratch:
        mesh_path = Path(scratch) / "object.obj"
        mesh.export(mesh_path)
        theirs, their_grasps = peer(python, mesh_path, gripper, Path(scratch) / "peer.json")
    full = answers["full"]
    my_grasps = [
        GraspRequest(pose=g.pose, preshape=g.preshape) for g in full.grasps if g.quality > 0
    ]
    good_mode, good_s = good_top1_at(answers)
    return {
        "object": name,
        "yaw": yaw,
        "points": points,
        "ours": {
            mode: {
                "total_s": a.timing.total_s,
                "generated": a.candidates_generated,
                "simulated": a.candidates_simulated,
                "top1_q": a.grasps[0].quality if a.grasps else 0.0,
            }
            for mode, a in answers.items()
        },
        "ours_q10": sorted((g.quality for g in full.grasps), reverse=True)[:TOP][-1]
        if full.grasps
        else 0.0,
        "good_top1": {"mode": good_mode, "s": good_s},
        "peer": {
            "total_s": theirs["total_s"],
            "generated": theirs["candidates"],
            "simulated": theirs["simulated_to_end"],
        },
        "ours_holds": top1_holds(robot, scene, my_grasps),
        "peer_holds": top1_holds(robot, scene, their_grasps),
    }


def report(rows: list[dict], gripper: str) -> tuple[str, dict[str, str]]:
    """The per-placement and per-object tables and the totals, as Markdown; and the headline."""
    header = [
        "object", "yaw", "points", "ours generated / simulated", "peer generated / simulated",
        "ours good top-1 s (answer)", "ours first_k=1 s", "first_k=5 s", "full s", "peer s",
        "good/peer", "full/peer", "ours holds", "peer holds",
    ]  # fmt: skip
    lines = [
        f"{gripper}, {WORKERS} planner workers each, the peer's number of surface points.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for r in rows:
        o, p = r["ours"], r["peer"]
        lines.append(
            f"| {r['object']} | {r['yaw']:.1f} | {r['points']} | "
            f"{o['full']['generated']} / {o['full']['simulated']} | "
            f"{p['generated']} / {p['simulated']} | "
            f"{r['good_top1']['s']:.2f} ({r['good_top1']['mode']}) | "
            f"{o['first_k=1']['total_s']:.2f} | {o['first_k=5']['total_s']:.2f} | "
            f"{o['full']['total_s']:.1f} | {p['total_s']:.1f} | "
            f"{r['good_top1']['s'] / p['total_s']:.3f} | "
            f"{o['full']['total_s'] / p['total_s']:.2f} | "
            f"{'yes' if r['ours_holds'] else 'no'} | {'yes' if r['peer_holds'] else 'no'} |"
        )
    header = [
        "object", "points", "ours simulated", "peer simulated", "ours good top-1 s",
        "ours full s", "peer s", "good/peer", "full/peer", "top-1 held ours / peer",
    ]  # fmt: skip
    lines += [
        "",
        f"Per object, the median over its {len({r['yaw'] for r in rows})} yaws:",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for name in dict.fromkeys(r["object"] for r in rows):
        mine = [r for r in rows if r["object"] == name]

        def median(value) -> float:
            return statistics.median(value(r) for r in mine)  # noqa: B023

        lines.append(
            f"| {name} | {mine[0]['points']} | "
            f"{median(lambda r: r['ours']['full']['simulated']):.0f} | "
            f"{median(lambda r: r['peer']['simulated']):.0f} | "
            f"{median(lambda r: r['good_top1']['s']):.2f} | "
            f"{median(lambda r: r['ours']['full']['total_s']):.1f} | "
            f"{median(lambda r: r['peer']['total_s']):.1f} | "
            f"{median(lambda r: r['good_top1']['s'] / r['peer']['total_s']):.3f} | "
            f"{median(lambda r: r['ours']['full']['total_s'] / r['peer']['total_s']):.2f} | "
            f"{sum(r['ours_holds'] for r in mine)}/{len(mine)} / "
            f"{sum(r['peer_holds'] for r in mine)}/{len(mine)} |"
        )
    good = [r["good_top1"]["s"] for r in rows]
    full = [r["ours"]["full"]["total_s"] for r in rows]
    peer_s = [r["peer"]["total_s"] for r in rows]
    good_ratio = statistics.median(g / p for g, p in zip(good, peer_s, strict=True))
    full_ratio = statistics.median(f / p for f, p in zip(full, peer_s, strict=True))
    mine = sum(r["ours_holds"] for r in rows)
    theirs = sum(r["peer_holds"] for r in rows)
    early = Counter(r["good_top1"]["mode"] for r in rows)
    lines += [
        "",
        f"{len(rows)} placements. Median wall time: good top-1 {statistics.median(good):.2f} s, "
        f"our full set {statistics.median(full):.1f} s, peer {statistics.median(peer_s):.1f} s. "
        f"Median of per-placement ratios: good top-1 / peer {good_ratio:.3f}, full / peer "
        f"{full_ratio:.2f}. Top-1 held in the bridge: ours {mine}/{len(rows)}, peer "
        f"{theirs}/{len(rows)}. The first answer with a top-1 among our {TOP} best: "
        f"{dict(early)}.",
    ]
    headline = {
        "placements": str(len(rows)),
        "peer s": f"{statistics.median(peer_s):.1f}",
        "good top-1 s": f"{statistics.median(good):.2f}",
        "good top-1 / peer": f"{good_ratio:.3f}",
        "full set / peer": f"{full_ratio:.2f}",
        "top-1 held, ours": f"{mine}/{len(rows)}",
        "top-1 held, peer": f"{theirs}/{len(rows)}",
    }
    return "\n".join(lines) + "\n", headline


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer-venv", type=Path, default=Path("/tmp/peer"))
    parser.add_argument("--gripper", default="robotiq_2f85", choices=sorted(PEER_GRIPPER))
    parser.add_argument("--yaws", type=int, default=3, help="placements per object")
    parser.add_argument("--only", nargs="*", help="these objects only")
    parser.add_argument("--out", type=Path, default=ROOT / "runs" / "planner-vs-peer.jsonl")
    parser.add_argument("--report", type=Path, metavar="DIR", help="write the headline here")
    args = parser.parse_args()
    setup = [sys.executable, str(PEER), "--setup", str(args.peer_venv)]
    args.peer_python = subprocess.run(setup, check=True, capture_output=True, text=True).stdout
    args.peer_python = args.peer_python.strip()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    rows = (
        [json.loads(line) for line in args.out.read_text().splitlines()]
        if args.out.is_file()
        else []
    )
    done = {(r["object"], round(r["yaw"], 3)) for r in rows}
    yaws = [round(0.3 + 2.0 * np.pi * k / args.yaws, 3) for k in range(args.yaws)]
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        todo = [
            (name, path, yaw)
            for name, path in objects(folder).items()
            if not args.only or name in args.only
            for yaw in yaws
            if (name, yaw) not in done
        ]
        if todo:
            rows += run_placements(todo, folder, args)
    tables, headline = report(rows, args.gripper)
    print(tables)
    if args.report:
        command = "python bench/planner_vs_peer.py " + " ".join(sys.argv[1:])
        rows_by_label = {f"{args.gripper}, {WORKERS} workers each": headline}
        found = BenchReport(
            area="planner", name=args.gripper, rows=rows_by_label, details=tables, command=command
        )
        print(f"wrote {save(found, args.report)}")


def run_placements(
    todo: list[tuple[str, Path, float]], folder: Path, args: argparse.Namespace
) -> list[dict]:
    """Each placement on one cluster of WORKERS planners, appended to `args.out` when done."""
    rows = []
    robot = SimulatedRobot()
    cluster = Cluster.on_free_ports(folder, services=("planner",) * WORKERS, api=False)
    with running(cluster) as (node, _):
        deadline = time.monotonic() + 60
        while len(node.members("planner", 1.0)) < WORKERS and time.monotonic() < deadline:
            time.sleep(0.2)
        for name, path, yaw in todo:
            row = placement(node, robot, args.peer_python, args.gripper, name, path, yaw)
            with args.out.open("a") as out:
                out.write(json.dumps(row) + "\n")
            rows.append(row)
            print(json.dumps(row), flush=True)
    robot.close()
    return rows


if __name__ == "__main__":
    main()
