"""A secured cluster: a router over TLS, a password per role and its ACL; real processes."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from shapegrasp.cluster.security import write_secure_setup
from shapegrasp.cluster.supervisor import Cluster, running, wait_for_services
from shapegrasp.platform import keys
from shapegrasp.platform.errors import Unreachable
from shapegrasp.platform.transport import NetworkConfig, Node
from shapegrasp.schemas import GroundTruthRequest, Lease, LeaseRequest, SceneRequest
from shapegrasp.services.robot_bridge.picture import top_grasp

from .conftest import SMALL, answers, finished, start_run, wait_until

pytestmark = pytest.mark.slow(seconds=15)  # every test here runs real service processes


ROBOT = "sim"


@pytest.fixture(scope="module")
def secure(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("secure")
    write_secure_setup(folder, ["127.0.0.1"])
    return folder


@pytest.fixture(scope="module")
def cluster(secure: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    folder = tmp_path_factory.mktemp("secured-cluster")
    cluster = Cluster.on_free_ports(folder / "runs", log_dir=folder / "logs", secure_dir=secure)
    with running(cluster) as (node, _):
        wait_for_services(node, cluster.announced(), 120)
        yield cluster


def joined(cluster: Cluster, config: Path) -> Node:
    return Node(NetworkConfig(connect=[cluster.zenoh_endpoint], config_file=config))


def test_no_session_joins_without_the_ca_and_a_valid_password(
    cluster: Cluster, secure: Path, tmp_path: Path
) -> None:
    role = json.loads(secure.joinpath("planner.json5").read_text().split("\n", 1)[1])
    wrong_password = role | {
        "transport": role["transport"]
        | {"auth": {"usrpwd": {"user": "planner", "password": "guessed"}}}
    }
    no_password = role | {"transport": {"link": role["transport"]["link"]}}
    no_ca = role | {"transport": {"auth": role["transport"]["auth"]}}
    for name, config in [("wrong", wrong_password), ("none", no_password), ("no-ca", no_ca)]:
        path = tmp_path / f"{name}.json5"
        path.write_text(json.dumps(config))
        with pytest.raises(Unreachable, match="cannot join"):
            joined(cluster, path)
    plain = cluster.zenoh_endpoint.replace("tls/", "tcp/")  # the TLS listener's own port
    with pytest.raises(Unreachable, match="cannot join"):
        Node(NetworkConfig(mode="client", connect=[plain]))


def test_planner_credentials_cannot_command_the_robot(
    cluster: Cluster, secure: Path, box: Path
) -> None:
    with (
        joined(cluster, secure / "orchestrator.json5") as orchestrator,
        joined(cluster, secure / "planner.json5") as planner,
    ):
        scene = SceneRequest(object=str(box))
        ready = orchestrator.call(keys.ROBOT_SCENE, scene, robot_id=ROBOT)
        before = orchestrator.call(keys.ROBOT_GROUND_TRUTH, GroundTruthRequest(), robot_id=ROBOT)
        grasp = top_grasp(ready.extents[2])
        with pytest.raises(Unreachable):
            planner.call(keys.ROBOT_EXECUTE_GRASP, grasp, 5, robot_id=ROBOT)
        wildcard = planner.session.get(f"{keys.PREFIX}/**", timeout=3.0)
        assert list(wildcard) == [], "a wildcard query reached queryables the planner may not"
        after = orchestrator.call(keys.ROBOT_GROUND_TRUTH, GroundTruthRequest(), robot_id=ROBOT)
        assert after.pose == before.pose


def test_only_planner_credentials_lease_the_chunks_of_a_requesters_job(
    cluster: Cluster, secure: Path
) -> None:
    job = {"job_id": "acl-probe"}
    with (
        joined(cluster, secure / "orchestrator.json5") as requester,
        joined(cluster, secure / "planner.json5") as worker,
        joined(cluster, secure / "api.json5") as intruder,
    ):
        requester.serve(keys.PLANNER_JOB_LEASE, lambda _: Lease(chunk=None), **job)
        assert worker.reachable(keys.PLANNER_JOB_LEASE, 10, **job)
        assert worker.call(keys.PLANNER_JOB_LEASE, LeaseRequest(worker="w"), **job).chunk is None
        with pytest.raises(Unreachable):
            intruder.call(keys.PLANNER_JOB_LEASE, LeaseRequest(worker="intruder"), 3, **job)


def test_after_the_router_dies_it_is_restarted_and_a_run_through_it_holds_the_box(
    cluster: Cluster, secure: Path, box: Path
) -> None:
    """Every service reconnects to the restarted router, and a run through the secured
    network (TLS, a password and the ACL per role) works end to end."""
    killed = cluster.children["router"]
    killed.kill()
    killed.wait(10)
    wait_until(lambda: cluster.children["router"] is not killed, 30, "the router's restart")
    cluster.wait_for_router()
    with joined(cluster, secure / "operator.json5") as operator:
        wait_for_services(operator, cluster.announced(), 60)
    with httpx.Client(base_url=f"http://127.0.0.1:{cluster.api_port}", timeout=30) as api:
        wait_until(lambda: answers(api), 30, "API")
        status = finished(api, start_run(api, {"object": str(box), **SMALL}), 180)
    assert status.state.value == "succeeded", status.error
    assert status.success


def test_no_role_can_announce_itself_as_another_service(cluster: Cluster, secure: Path) -> None:
    with (
        joined(cluster, secure / "viewer.json5") as viewer,
        joined(cluster, secure / "operator.json5") as operator,
    ):
        viewer.declare_alive("orchestrator", "impostor")
        viewer.declare_alive("viewer", "honest")
        wait_until(lambda: ("viewer", "honest") in operator.members(), 10, "the viewer's token")
        assert ("orchestrator", "impostor") not in operator.members()
