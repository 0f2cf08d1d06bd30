"""The planner: its score q, grasps that hold in the robot's world, and its worker pool."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import trimesh

from shapegrasp.app.demo import DEMO_OBJECT
from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.platform import keys
from shapegrasp.platform.errors import InvalidRequest
from shapegrasp.schemas import (
    ChunkResult,
    Empty,
    GraspCandidate,
    GraspRequest,
    LiftRequest,
    PlanChunk,
    PlanJob,
    PlannerParams,
    PlanResult,
    Pose,
    PreparedJob,
    QualityTerms,
    SceneRequest,
    TriangleMesh,
)
from shapegrasp.services.planner.board import JobBoard
from shapegrasp.services.planner.candidates import FROM_ABOVE
from shapegrasp.services.planner.jobs import plan_on_workers
from shapegrasp.services.planner.plan import (
    ANOTHER_VARIANT,
    CLOSE_TO_BETTER,
    SAME_APPROACH,
    best_per_point,
    candidates_to_simulate,
    plan_locally,
    spread_out,
)
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file, quality
from shapegrasp.services.robot_bridge.backend import SimulatedRobot
from shapegrasp.sim.gripper import SimGripper
from shapegrasp.sim.gripper_spec import resolve_gripper
from shapegrasp.sim.world import SimWorld

from .conftest import wait_until


def test_quality_adds_the_inverse_motion_and_the_three_indicators():
    terms = QualityTerms(dh_r=-0.002, dl=0.003, dh=0.005, f=1.0, s=1.0, t=0.25)
    assert quality(terms) == pytest.approx(1 / (0.002 + 0.003 + 0.005) + 1 + 1 + 0.25)
    still = QualityTerms(dh_r=0.0, dl=0.0, dh=0.0, f=0.0, s=1.0)
    assert quality(still) == pytest.approx(1000.0 + 1.0)  # the motion floor, 1 mm


def left_out_before_physics(plan: PlanResult) -> int:
    """Candidates rejected by geometry, or for a better-scoring variant of their point."""
    return sum(
        n
        for reason, n in plan.rejected_by_reason.items()
        if "hand hits" in reason or reason in (ANOTHER_VARIANT, CLOSE_TO_BETTER)
    )


@pytest.mark.slow(seconds=110)
@pytest.mark.parametrize("gripper", ["robotiq_2f85", "barrett"])
@pytest.mark.parametrize("shape", ["box", "cylinder"])
def test_the_top_planned_grasp_holds_the_object_in_the_robots_world(tmp_path, gripper, shape):
    mesh = (
        trimesh.creation.box((0.05, 0.06, 0.10))
        if shape == "box"
        else trimesh.creation.cylinder(radius=0.03, height=0.10, sections=48)
    )
    mesh.apply_translation([0, 0, 0.05])
    params = PlannerParams(samples=20, seed=1)
    plan = plan_locally(mesh, gripper, params)
    preshapes = resolve_gripper(gripper).spec.preshapes  # beside `open`, at its own distances
    distances = len(params.approach_distances) + sum(len(p.approach_distances) for p in preshapes)
    assert plan.candidates_generated == 20 * distances
    assert (
        plan.candidates_simulated + left_out_before_physics(plan) == plan.candidates_generated
    )  # every candidate is accounted for
    best = plan.grasps[0]
    assert best.quality > 0 and best.rejected is None
    path = tmp_path / f"{shape}.obj"
    mesh.export(path)
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), gripper=gripper))
        robot.execute_grasp(GraspRequest(pose=best.pose, preshape=best.preshape))
        assert robot.lift(LiftRequest()).held
        robot.release(Empty())
    finally:
        robot.close()


def test_a_low_lying_box_gets_enough_top_grasps_that_stop_over_the_table_and_hold(tmp_path):
    box = trimesh.creation.box((0.18, 0.04, 0.035))  # a banana-sized bar, lying
    box.apply_translation([0, 0, 0.0175])
    params = PlannerParams(samples=20, seed=1, min_candidates=30)
    plan = plan_locally(box, "robotiq_2f85", params)
    assert plan.candidates_simulated >= 30
    assert plan.candidates_generated > 60  # sampled again until the floor was reached
    best = plan.grasps[0]
    assert best.quality > 0
    assert best.pose.matrix()[2, 2] < -0.9  # from above
    path = tmp_path / "bar.obj"
    box.export(path)
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), gripper="robotiq_2f85"))
        assert robot.check_grasp(GraspRequest(pose=best.pose)).feasible
        robot.execute_grasp(GraspRequest(pose=best.pose))
        assert robot.lift(LiftRequest()).held
    finally:
        robot.close()


def test_every_grasp_planned_on_a_small_ball_clears_the_table_as_the_robot_checks_it(tmp_path):
    # the claw's curved fingertips reach below the lowest of the hand's surface samples: a
    # plan that stopped them over the table by those refused a third of its grasps here
    ball = trimesh.creation.icosphere(3, 0.03)  # a plum
    ball.apply_translation([0, 0, 0.03])
    params = PlannerParams(samples=10, seed=1, min_candidates=20, rotations=4)
    plan = plan_locally(ball, "barrett", params)
    path = tmp_path / "ball.obj"
    ball.export(path)
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), gripper="barrett"))
        refused = [
            reason
            for g in plan.grasps
            if (reason := robot.check_grasp(GraspRequest(pose=g.pose, preshape=g.preshape)).reason)
            and "table" in reason
        ]
    finally:
        robot.close()
    assert len(plan.grasps) >= 20 and refused == []


def test_the_barretts_claw_holds_a_flat_bar_its_spread_fingers_cannot(tmp_path):
    bar = trimesh.creation.box((0.16, 0.05, 0.022))  # a remote control, lying
    bar.apply_translation([0, 0, 0.011])
    params = PlannerParams(samples=20, seed=1, min_candidates=30, rotations=4)
    plan = plan_locally(bar, "barrett", params)
    held = [g for g in plan.grasps if g.quality > 0]
    # the spread fingers would sweep into the table as they close: none of theirs is simulated
    assert {g.preshape for g in plan.grasps} == {"claw"}
    assert plan.rejected_by_reason["hand hits the table"] > 0 and held
    best = plan.grasps[0]
    path = tmp_path / "bar.obj"
    bar.export(path)
    robot = SimulatedRobot()
    try:
        robot.scene(SceneRequest(object=str(path), gripper="barrett"))
        grasp = GraspRequest(pose=best.pose, preshape=best.preshape)
        assert robot.check_grasp(grasp).feasible
        assert robot.execute_grasp(grasp).contact
        assert robot.lift(LiftRequest()).held
    finally:
        robot.close()


def claw_over_the_table(hand: SimGripper, height: float) -> np.ndarray:
    """A palm pose from straight above whose open claw's lowest point is `height` up."""
    palm = np.eye(4)
    palm[:3, :3] = np.diag([1.0, -1.0, -1.0])
    palm[2, 3] = 0.3
    hand.use_preshape("claw")
    hand.teleport(palm)
    palm[2, 3] -= hand.sensing.lowest() - height
    hand.teleport(palm)
    return palm


def test_a_barrett_closing_near_the_table_is_pressed_down_as_far_as_its_fingertips_rise(
    tmp_path,
):
    # the claw's fingertips curl 6 cm up as they close: the arm lowers the hand as far, so
    # they sweep along the table (and pinch a low object at its foot, not over its top)
    spec = resolve_gripper("barrett")
    stiff = spec.spec.model_copy(
        update={"press_to_table_while_closing": False, "urdf": str(spec.urdf)}
    )
    (tmp_path / "stiff.json").write_text(stiff.model_dump_json())
    world = SimWorld()
    try:
        pressed = SimGripper(world.client, spec, world.TIME_STEP)
        palm = claw_over_the_table(pressed, 0.003)
        depth = pressed.press_depth(palm)
        assert 0.03 < depth <= 0.06
        pressed.close()
        assert abs(pressed.sensing.lowest() - 0.003) < 0.003
        lowered = palm[2, 3] - pressed.palm_pose()[2, 3]
        assert abs(lowered - depth) < 0.005  # where the robot's check said it would end
        pressed.park()
        # spread flat, its fingertips first swing down, then curl up, and close_time ends
        # before they are fully closed: the check follows the same motion
        pressed.use_preshape("open")
        flat = palm.copy()
        with pressed.trial():
            lowest = []
            for closure in np.linspace(0.0, 1.0, 101):
                pressed.teleport(flat, closure)
                lowest.append(pressed.sensing.lowest())
        flat[2, 3] -= min(lowest) - 0.003
        depth = pressed.press_depth(flat)
        pressed.teleport(flat)
        pressed.close()
        assert depth > 0.02
        assert abs(flat[2, 3] - pressed.palm_pose()[2, 3] - depth) < 0.005
        pressed.park()
        rigid = SimGripper(
            world.client, resolve_gripper(str(tmp_path / "stiff.json")), world.TIME_STEP
        )
        rigid_palm = claw_over_the_table(rigid, 0.003)
        assert rigid.press_depth(rigid_palm) == 0.0
        rigid.close()
        assert rigid.sensing.lowest() > 0.03  # closed over a low object's top
        # high above the table, or from the side, nothing presses
        assert pressed.press_depth(claw_over_the_table(pressed, 0.05)) == 0.0
        side = palm.copy()
        side[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
        assert pressed.press_depth(side) == 0.0
    finally:
        world.close()


def test_a_barrett_grasp_stops_where_its_closing_fingers_stay_clear_of_the_table():
    # half-closed, its fingers reach 7 cm further along the approach than open: a grasp from
    # above stopped by the open hand alone drives them into the table as they close
    low = trimesh.creation.box((0.05, 0.05, 0.04))
    low.apply_translation([0, 0, 0.02])
    kept = candidates_to_simulate(low, PlannerParams(samples=30, seed=0), "barrett")
    from_above = [i for i, pose in enumerate(kept.poses) if pose[2, 2] < -FROM_ABOVE]
    assert len(from_above) >= 5
    world = SimWorld()
    try:
        hand = SimGripper(world.client, resolve_gripper("barrett"), world.TIME_STEP)
        for i in from_above:
            hand.use_preshape(kept.preshapes[i])
            for closure in np.linspace(0.0, 1.0, 21):  # finer than the planner's hulls
                hand.teleport(kept.poses[i], closure)
                assert hand.sensing.lowest() > 0.0, (kept.preshapes[i], closure)
    finally:
        world.close()


@pytest.mark.parametrize("shape", ["convex can", "compound mug"])
def test_a_candidate_scores_the_same_whatever_its_worker_simulated_before_it(tmp_path, shape):
    if shape == "compound mug":  # collides as many V-HACD parts
        mesh = closed_mesh(trimesh.load(DEMO_OBJECT.with_name("mug.obj"), force="mesh"))
    else:
        mesh = closed_mesh(trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48))
        mesh.apply_translation([0, 0, 0.06])
    world = PlannerWorld(mesh_file(mesh, tmp_path), resolve_gripper("barrett"), 0.2, 0.5)
    try:
        poses = candidates_to_simulate(mesh, PlannerParams(samples=20, seed=2), "barrett").poses
        poses = poses[:8]  # each scored after a different one, backwards
        forward = [world.score(pose, side_preference=False) for pose in poses]
        backward = [world.score(pose, side_preference=False) for pose in poses[::-1]]
    finally:
        world.close()
    assert len(poses) == 8
    assert sum(s.quality > 0 for s in forward) >= 3  # holding grasps, not only zeros
    assert forward == backward[::-1]  # quality, terms and reason alike


def test_each_surface_point_keeps_its_best_variant_and_neighbours_keep_their_distance():
    points = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 0, 0]], dtype=float)
    scores = np.array([0.2, 0.9, 0.1, 0.5, 0.3])
    assert best_per_point(points, scores, 1).tolist() == [1, 4]  # in input order
    assert best_per_point(points, scores, 2).tolist() == [1, 2, 3, 4]
    assert best_per_point(points, scores, None).tolist() == [0, 1, 2, 3, 4]

    mesh = trimesh.creation.box((0.05, 0.06, 0.10))
    mesh.apply_translation([0, 0, 0.05])
    kept = candidates_to_simulate(mesh, PlannerParams(samples=60, seed=3), "robotiq_2f85")
    poses = np.array(kept.poses)
    gaps = np.linalg.norm(poses[:, None, :3, 3] - poses[None, :, :3, 3], axis=2)
    alike = np.einsum("ik,jk->ij", poses[:, :3, 2], poses[:, :3, 2]) > SAME_APPROACH
    np.fill_diagonal(alike, False)
    assert len(poses) > 10 and gaps[alike].min() >= PlannerParams().min_spacing
    assert kept.rejected[CLOSE_TO_BETTER] > 0 and kept.rejected[ANOTHER_VARIANT] > 0
    assert len(spread_out(poses, 0.5)) < len(poses) // 2
    # never below the floor: the best of those left out make up the number
    floor = PlannerParams(samples=60, seed=3, min_candidates=len(poses) + 20)
    assert len(candidates_to_simulate(mesh, floor, "robotiq_2f85").poses) >= len(poses) + 20


def test_an_early_answer_is_the_same_whichever_chunks_finished_first():
    qualities = [0.0, 5.0, 0.0, 7.0, 9.0, 3.0, 8.0, 6.0]  # one candidate per chunk

    def answer(order: list[int], k: int = 2, share: float = 0.0, usable=None) -> list[float] | None:
        board = JobBoard(
            "j",
            [np.eye(4)] * len(qualities),
            [0.1] * len(qualities),
            ["open"] * len(qualities),
            1,
            60.0,
        )
        early = None
        for chunk in order:
            grasp = GraspCandidate(pose=Pose(), approach_distance=0.1, quality=qualities[chunk])
            board.finish(
                ChunkResult(job_id="j", chunk_id=chunk, worker="w", grasps=[grasp], simulate_s=0.0)
            )
            early = early or board.first_good(k, share, usable)
        return early and [g.quality for g in early]

    in_order = answer(list(range(8)))
    assert in_order == [7.0, 5.0, 0.0, 0.0]  # chunks 0-3: the shortest prefix with 2 good
    assert answer([4, 6, 7, 3, 1, 0, 2, 5]) == in_order  # 9 and 8 came first, yet are not in it
    assert answer([7, 6, 5, 4, 3, 2, 1, 0]) == in_order
    # one good grasp is in chunk 1, but half the job must be simulated before answering
    assert answer(list(range(8)), k=1, share=0.5) == [7.0, 5.0, 0.0, 0.0]
    assert answer([7, 6, 5, 4, 3, 2, 1, 0], k=1, share=0.5) == [7.0, 5.0, 0.0, 0.0]
    # the robot refuses 5 and 7 (out of its arm's reach): the answer waits for two it can use
    reachable = {9.0, 3.0, 6.0, 8.0}
    for order in (list(range(8)), [7, 6, 5, 4, 3, 2, 1, 0]):
        early = answer(order, usable=lambda g: g.quality in reachable)
        assert early == [9.0, 7.0, 5.0, 3.0, 0.0, 0.0]  # chunks 0-5: 9 and 3 are usable


def test_a_gated_board_simulates_only_what_the_robot_accepts_and_answers_as_an_ungated_one():
    qualities = [0.0, 5.0, 0.0, 7.0, 9.0, 3.0, 8.0, 6.0]
    poses = [np.eye(4) for _ in qualities]
    for i, pose in enumerate(poses):
        pose[0, 3] = i  # the candidate's index, as the robot sees it
    unreachable = {1, 4, 5}

    def refusal(candidate: GraspCandidate) -> str | None:
        return "out of reach" if round(candidate.pose.position[0]) in unreachable else None

    def board(gated: bool) -> JobBoard:
        return JobBoard("j", poses, [0.1] * 8, ["open"] * 8, 2, 60.0, gated=gated)

    def simulated(chunk: PlanChunk) -> ChunkResult:
        grasps = [
            GraspCandidate(pose=p, approach_distance=0.1, quality=qualities[round(p.position[0])])
            for p in chunk.poses
        ]
        return ChunkResult(
            job_id="j", chunk_id=chunk.chunk_id, worker="w", grasps=grasps, simulate_s=0.0
        )

    gated = board(gated=True)
    assert gated.lease("w") is None and gated.ready == 0  # nothing is asked yet
    while gated.undecided:
        gated.decide(refusal)
    assert gated.refusals == {"out of reach": 3} and gated.ready == 3  # chunk 2: all refused
    leased = []
    while (chunk := gated.lease("w")) is not None:
        leased += [round(p.position[0]) for p in chunk.poses]
        gated.finish(simulated(chunk))
    assert leased == [0, 2, 3, 6, 7] and gated.done

    ungated = board(gated=False)
    while (chunk := ungated.lease("w")) is not None:
        ungated.finish(simulated(chunk))
    usable = lambda g: refusal(g) is None  # noqa: E731
    for k, share in ((2, 0.0), (1, 0.75), (3, 0.0)):
        want = [g.quality for g in ungated.first_good(k, share, usable) if usable(g)]
        assert [g.quality for g in gated.first_good(k, share)] == want


def test_meshes_that_cannot_be_closed_are_refused():
    tube = trimesh.creation.annulus(r_min=0.03, r_max=0.031, height=0.1, sections=32)
    walls = tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5]
    open_tube = trimesh.Trimesh(tube.vertices, walls)  # no ends: 32-edge holes stay open
    with pytest.raises(InvalidRequest, match="not watertight"):
        plan_locally(open_tube, "robotiq_2f85", PlannerParams(samples=10))


def bar_job(
    job_id: str, samples: int, seed: int, chunk_size: int, every_candidate: bool = False
) -> PlanJob:
    """A plan job on a 5 × 6 × 10 cm box; `every_candidate` simulates each variant of each
    surface point (no thinning), for a long job."""
    thinning = {"variants_per_point": None, "min_spacing": 0.0} if every_candidate else {}
    box = trimesh.creation.box((0.05, 0.06, 0.10))
    box.apply_translation([0, 0, 0.05])
    return PlanJob(
        job_id=job_id,
        mesh=TriangleMesh(vertices=box.vertices, faces=box.faces),
        gripper="robotiq_2f85",
        params=PlannerParams(samples=samples, seed=seed, **thinning),
        chunk_size=chunk_size,
    )


class GivenUp(Exception):
    """What the test's check raises to give its plan up."""


def test_a_requester_that_gives_up_its_plan_ends_at_once_and_withdraws_the_job(hub):
    """A cancelled run, or an orchestrator told to stop, does not wait out its job."""
    job = bar_job("given-up", samples=4, seed=0, chunk_size=1)
    prepared = PreparedJob(
        job_id=job.job_id,
        poses=[Pose()] * 3,
        approach_distances=[0.1] * 3,
        preshapes=["open"] * 3,
        candidates_generated=3,
    )
    polls: list[int] = []

    def check() -> None:
        polls.append(len(polls))
        if len(polls) == 3:
            raise GivenUp

    with pytest.raises(GivenUp):
        plan_on_workers(hub, job, prepared, check=check)  # no planner worker takes its chunks
    assert len(polls) == 3  # asked at every poll, and the third ended the wait
    assert hub.call_all(keys.PLANNER_JOB_OPEN, Empty(), job_id=job.job_id, timeout=1.0) == []


@pytest.mark.slow(seconds=110)
@pytest.mark.parametrize("doomed", ["first", "second"])
def test_a_plan_completes_with_every_candidate_when_a_planner_process_is_killed(
    hub, endpoint, spawn, tmp_path, caplog, doomed
):
    """`first` prepares the job (it is the only planner when the plan is asked for), then
    works on it; `second` joins later and only works."""
    common = ("--connect", endpoint, "--data-dir", str(tmp_path))
    workers = {"first": spawn("worker", "planner", *common, log_name="first")}
    assert hub.reachable(keys.PLANNER_PREPARE, 60.0)
    [(_, first)] = wait_until(lambda: hub.members("planner", 1.0), 60.0, "the first worker")
    job = bar_job("kill-test", samples=16, seed=2, chunk_size=3, every_candidate=True)
    answer: dict[str, PlanResult] = {}
    asking = threading.Thread(target=lambda: answer.update(result=plan_on_workers(hub, job)))
    asking.start()
    announced = lambda: hub.call_all(keys.PLANNER_JOB_OPEN, Empty(), job_id=job.job_id)  # noqa: E731
    wait_until(announced, 60.0, "the job to open")
    workers["second"] = spawn("worker", "planner", *common, log_name="second")
    wait_until(lambda: len(hub.members("planner", 1.0)) == 2, 60.0, "the second worker")
    [second] = {instance for _, instance in hub.members("planner", 1.0)} - {first}
    instance = {"first": first, "second": second}[doomed]
    holds = lambda: any(j.leased.get(instance) for j in announced())  # noqa: E731
    wait_until(holds, 120.0, f"the {doomed} worker to hold a chunk")
    workers[doomed].kill()
    asking.join(300)
    result = answer["result"]
    rejected_early = left_out_before_physics(result)
    assert result.complete
    assert result.candidates_simulated + rejected_early == result.candidates_generated == 48
    simulated = [(g.pose.position, g.approach_distance) for g in result.grasps]
    assert len(set(simulated)) == len(simulated)  # each candidate exactly once
    survivor = "second" if doomed == "first" else "first"
    assert workers[survivor].poll() is None
    assert "chunk requeued" in caplog.text  # the dead worker's lease went back to the queue


@pytest.mark.slow(seconds=110)
def test_sixteen_plans_asked_at_once_of_one_planner_all_complete_and_are_right(
    hub, endpoint, spawn, tmp_path
):
    spawn("worker", "planner", "--connect", endpoint, "--data-dir", str(tmp_path))
    assert hub.reachable(keys.PLANNER_PREPARE, 60.0)
    jobs = [bar_job(f"at-once-{i}", samples=4, seed=i, chunk_size=4) for i in range(16)]
    with ThreadPoolExecutor(len(jobs)) as pool:
        results = list(pool.map(lambda job: plan_on_workers(hub, job), jobs))
    for job, result in zip(jobs, results, strict=True):
        rejected_early = left_out_before_physics(result)
        assert result.job_id == job.job_id and result.complete
        assert result.candidates_simulated + rejected_early == result.candidates_generated
    assert sum(r.candidates_simulated for r in results) >= 16
    box = trimesh.Trimesh(jobs[0].mesh.vertices, jobs[0].mesh.faces)
    for i in (0, -1):
        alone = plan_locally(box, "robotiq_2f85", jobs[i].params)  # the job in one process
        assert [g.quality for g in results[i].grasps] == [g.quality for g in alone.grasps]
