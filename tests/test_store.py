"""The run store on a real SQLite file."""

import pytest

from shapegrasp.platform.errors import NotFound
from shapegrasp.schemas import EventKind, RunRequest, RunState
from shapegrasp.services.orchestrator.store import DATABASE, RunStore


def test_runs_and_events_survive_reopening_the_file(tmp_path):
    store = RunStore(tmp_path)
    run = store.create(RunRequest(object="/objects/box.obj", max_iters=3))
    store.append_event(run.run_id, EventKind.info, "hello")
    store.save(run.model_copy(update={"state": RunState.failed, "error": "robot fell over"}))

    reopened = RunStore(tmp_path)
    assert (tmp_path / DATABASE).is_file()
    [back] = reopened.list()
    assert back.run_id == run.run_id
    assert back.request.max_iters == 3
    assert (back.state, back.error) == (RunState.failed, "robot fell over")
    assert [e.kind for e in reopened.events(run.run_id)] == [EventKind.created, EventKind.info]
    assert [e.seq for e in reopened.events(run.run_id, after=1)] == [2]


def test_list_filters_by_state_oldest_first(tmp_path):
    store = RunStore(tmp_path)
    first, second, third = (store.create(RunRequest(object=f"{i}.obj")) for i in range(3))
    store.save(second.model_copy(update={"state": RunState.running}))
    assert [r.run_id for r in store.list()] == [first.run_id, second.run_id, third.run_id]
    assert [r.run_id for r in store.list(RunState.queued)] == [first.run_id, third.run_id]


def test_only_one_orchestrator_can_claim_a_run(tmp_path):
    store = RunStore(tmp_path)
    run = store.create(RunRequest(object="a.obj"))
    assert store.claim(run.run_id, "orchestrator-a")
    assert store.claim(run.run_id, "orchestrator-a")
    assert not RunStore(tmp_path).claim(run.run_id, "orchestrator-b")


def test_unknown_run_is_a_typed_not_found(tmp_path):
    store = RunStore(tmp_path)
    with pytest.raises(NotFound, match="no run 'nope'"):
        store.get("nope")
    with pytest.raises(NotFound):
        store.append_event("nope", EventKind.info, "x")
