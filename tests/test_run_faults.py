"""Runs through faults: a dead orchestrator, a cancel, a missing or dying service, a new API.

The cluster supervises its children as `shapegrasp up` does: each process killed here is
started again by the supervisor, not by the test."""

from __future__ import annotations

import time

import httpx
import pytest

from shapegrasp.cluster.supervisor import Cluster
from shapegrasp.services.orchestrator.store import RunStore

from .conftest import SMALL, answers, event_messages, finished, start_run, wait_until

pytestmark = pytest.mark.slow(seconds=50)  # every test here runs real service processes


def test_a_killed_orchestrator_is_replaced_and_the_run_resumes_after_its_last_iteration(
    cluster, api, box
):
    body = {"object": str(box), "failing_lifts": 1, "seed": 3, **SMALL}
    run_id = start_run(api, body)
    wait_until(lambda: len(api.get(f"/runs/{run_id}").json()["iterations"]) >= 1, 180, "iter 1")
    kill(cluster, api, "orchestrator")
    status = finished(api, run_id)
    assert status.state == "succeeded", status.error
    assert [it.iteration for it in status.iterations] == list(range(1, len(status.iterations) + 1))
    assert len(status.iterations) >= 2
    messages = [e["message"] for e in event_messages(api, run_id)]
    assert any("which is gone" in m for m in messages)
    assert any(m.startswith("resuming after iteration") for m in messages)


def test_cancel_stops_a_running_run_at_the_next_stage_and_the_next_run_works(cluster, api, box):
    run_id = start_run(api, {"object": str(box), **SMALL})
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    assert api.post(f"/runs/{run_id}/cancel").status_code == 200
    status = finished(api, run_id, timeout=60)
    assert status.state == "cancelled"
    assert len(status.iterations) <= 1
    following = finished(api, start_run(api, {"object": str(box), "seed": 4, **SMALL}))
    assert following.state == "succeeded", following.error


def alive(api: httpx.Client, service: str) -> bool:
    return any(w["service"] == service for w in api.get("/workers").json()["workers"])


def kill(cluster: Cluster, api: httpx.Client, service: str) -> None:
    """SIGKILL the service's process and wait until the network no longer lists it."""
    killed = cluster.children[service]
    killed.kill()
    killed.wait(10)
    wait_until(lambda: not alive(api, service), 30, f"{service} to leave the network")


def test_with_the_completion_service_stopped_a_run_waits_its_bound_then_fails_naming_it(
    cluster, api, box
):
    cluster.supervised = False  # it stays down, as on a host where it cannot start
    kill(cluster, api, "completion")
    try:
        health = api.get("/health").json()
        assert not health["ready"] and health["missing"] == ["completion"]
        started = time.monotonic()
        run_id = start_run(api, {"object": str(box), "ready_wait_s": 3, **SMALL})
        status = finished(api, run_id, 60)
        assert time.monotonic() - started >= 3
        assert status.state == "failed"
        assert "completion not ready" in status.error, status.error
        messages = [e["message"] for e in event_messages(api, run_id)]
        assert any("completion not ready yet: waiting up to 3 s" in m for m in messages)
    finally:
        cluster.supervised = True
        wait_until(lambda: alive(api, "completion"), 120, "completion restarted")


def test_a_run_in_flight_when_completion_dies_goes_on_once_it_is_restarted(cluster, api, box):
    """Killed while the run plans, completion is restarted by the supervisor; the run's
    next completion waits for it if it is not back yet (`service_wait_s`)."""
    wait_until(lambda: alive(api, "completion"), 120, "completion up")
    run_id = start_run(api, {"object": str(box), "failing_lifts": 1, **SMALL})
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    kill(cluster, api, "completion")
    status = finished(api, run_id, 300)
    assert status.state == "succeeded", status.error
    assert len(status.iterations) >= 2, "the failed lift's iteration was completed after all"
    assert all(it.mesh is not None for it in status.iterations)
    workers = api.get("/workers").json()["workers"]
    (completion,) = [w["info"] for w in workers if w["service"] == "completion"]
    assert completion["restarts"] >= 1 and completion["last_exit_code"] == -9


def test_restarting_the_api_during_a_run_loses_nothing(cluster, api, box):
    run_id = start_run(api, {"object": str(box), "seed": 5, **SMALL})
    store = RunStore(cluster.data_dir)
    wait_until(lambda: any(e.stage == "plan" for e in store.events(run_id)), 120, "planning")
    cluster.children["api"].kill()
    cluster.children["api"].wait(10)
    wait_until(lambda: answers(api), 30, "the restarted API")
    status = finished(api, run_id, 300)
    assert status.state == "succeeded", status.error
    assert run_id in [r["run_id"] for r in api.get("/runs").json()]
