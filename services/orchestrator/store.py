"""Durable run storage: one SQLite file in the data directory, artifacts as files beside it.

The control plane and the orchestrator open the same file (WAL mode, so readers never
block the writer); a run's status is stored as its `RunStatus` JSON, its events in order.
"""

from __future__ import annotations

import sqlite3
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from shapegrasp.platform.errors import NotFound
from shapegrasp.schemas import (
    EventKind,
    RunCheckpoint,
    RunEvent,
    RunRequest,
    RunState,
    RunStatus,
)

DATABASE = "shapegrasp.sqlite3"
CHECKPOINT = "checkpoint.json"

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    created_at REAL NOT NULL,
    state TEXT NOT NULL,
    owner TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    status TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS runs_by_state ON runs (state, created_at);
CREATE TABLE IF NOT EXISTS events (
    run_id TEXT NOT NULL REFERENCES runs (run_id),
    seq INTEGER NOT NULL,
    event TEXT NOT NULL,
    PRIMARY KEY (run_id, seq)
);
"""


class RunStore:
    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir).resolve()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.data_dir / DATABASE
        with self._connect() as db:
            db.execute("PRAGMA journal_mode=WAL")
            db.executescript(SCHEMA)

    @contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            db.execute("PRAGMA busy_timeout=30000")
            yield db
        finally:
            db.close()

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            try:
                yield db
            except BaseException:
                db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")

    def artifacts_dir(self, run_id: str) -> Path:
        path = self.data_dir / run_id
        path.mkdir(parents=True, exist_ok=True)
        return path

    def save_checkpoint(self, checkpoint: RunCheckpoint) -> None:
        """What a run has gathered, written whole or not at all."""
        path = self.artifacts_dir(checkpoint.run_id) / CHECKPOINT
        partial = path.with_suffix(".partial")
        partial.write_text(checkpoint.model_dump_json())
        partial.replace(path)

    def checkpoint(self, run_id: str) -> RunCheckpoint | None:
        """The run's last stored checkpoint, if it has one."""
        path = self.artifacts_dir(run_id) / CHECKPOINT
        return RunCheckpoint.model_validate_json(path.read_text()) if path.is_file() else None

    def create(self, request: RunRequest) -> RunStatus:
        now = time.time()
        status = RunStatus(
            run_id=uuid.uuid4().hex[:12],
            state=RunState.queued,
            request=request,
            created_at=now,
            updated_at=now,
        )
        with self._transaction() as db:
            db.execute(
                "INSERT INTO runs (run_id, created_at, state, status) VALUES (?, ?, ?, ?)",
                (status.run_id, now, status.state.value, status.model_dump_json()),
            )
            self._append(db, status.run_id, EventKind.created, "run stored", state=status.state)
        return status

    def get(self, run_id: str) -> RunStatus:
        with self._connect() as db:
            row = db.execute("SELECT status FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        if row is None:
            raise NotFound(f"no run {run_id!r}")
        return RunStatus.model_validate_json(row[0])

    def list(self, state: RunState | None = None, limit: int = 1000) -> list[RunStatus]:
        """Runs, oldest first."""
        query = "SELECT status FROM runs"
        args: tuple = ()
        if state is not None:
            query += " WHERE state = ?"
            args = (state.value,)
        query += " ORDER BY created_at, run_id LIMIT ?"
        with self._connect() as db:
            rows = db.execute(query, (*args, limit)).fetchall()
        return [RunStatus.model_validate_json(row[0]) for row in rows]

    def count(self) -> int:
        with self._connect() as db:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]

    def save(self, status: RunStatus) -> RunStatus:
        """Store a new version of a run's status (its `updated_at` is set here)."""
        status = status.model_copy(update={"updated_at": time.time()})
        with self._transaction() as db:
            changed = db.execute(
                "UPDATE runs SET state = ?, status = ? WHERE run_id = ?",
                (status.state.value, status.model_dump_json(), status.run_id),
            ).rowcount
        if not changed:
            raise NotFound(f"no run {status.run_id!r}")
        return status

    def claim(self, run_id: str, owner: str) -> bool:
        """Make `owner` the orchestrator of a run nobody (or `owner` itself) holds."""
        with self._transaction() as db:
            return bool(
                db.execute(
                    "UPDATE runs SET owner = ? WHERE run_id = ? AND (owner IS NULL OR owner = ?)",
                    (owner, run_id, owner),
                ).rowcount
            )

    def orphans(self, alive: set[str]) -> list[tuple[str, str | None]]:
        """(run, owner) of queued or running runs held by no orchestrator in `alive`, oldest
        first."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT run_id, owner FROM runs WHERE state IN (?, ?) ORDER BY created_at, run_id",
                (RunState.queued.value, RunState.running.value),
            ).fetchall()
        return [(run_id, owner) for run_id, owner in rows if owner not in alive]

    def take_over(self, run_id: str, owner: str, previous: str | None) -> bool:
        """Make `owner` the orchestrator of a run still held by `previous` (a dead one)."""
        with self._transaction() as db:
            return bool(
                db.execute(
                    "UPDATE runs SET owner = ? WHERE run_id = ? AND owner IS ?",
                    (owner, run_id, previous),
                ).rowcount
            )

    def request_cancel(self, run_id: str) -> None:
        with self._transaction() as db:
            if not db.execute(
                "UPDATE runs SET cancel_requested = 1 WHERE run_id = ?", (run_id,)
            ).rowcount:
                raise NotFound(f"no run {run_id!r}")

    def cancel_requested(self, run_id: str) -> bool:
        with self._connect() as db:
            row = db.execute(
                "SELECT cancel_requested FROM runs WHERE run_id = ?", (run_id,)
            ).fetchone()
        if row is None:
            raise NotFound(f"no run {run_id!r}")
        return bool(row[0])

    def append_event(
        self, run_id: str, kind: EventKind, message: str = "", **fields: object
    ) -> RunEvent:
        with self._transaction() as db:
            if db.execute("SELECT 1 FROM runs WHERE run_id = ?", (run_id,)).fetchone() is None:
                raise NotFound(f"no run {run_id!r}")
            return self._append(db, run_id, kind, message, **fields)

    @staticmethod
    def _append(
        db: sqlite3.Connection, run_id: str, kind: EventKind, message: str, **fields: object
    ) -> RunEvent:
        (last,) = db.execute(
            "SELECT COALESCE(MAX(seq), 0) FROM events WHERE run_id = ?", (run_id,)
        ).fetchone()
        event = RunEvent(
            run_id=run_id, seq=last + 1, time=time.time(), kind=kind, message=message, **fields
        )
        db.execute(
            "INSERT INTO events (run_id, seq, event) VALUES (?, ?, ?)",
            (run_id, event.seq, event.model_dump_json()),
        )
        return event

    def events(self, run_id: str, after: int = 0) -> list[RunEvent]:
        """Events of a run with seq > `after`, in order."""
        with self._connect() as db:
            rows = db.execute(
                "SELECT event FROM events WHERE run_id = ? AND seq > ? ORDER BY seq",
                (run_id, after),
            ).fetchall()
        return [RunEvent.model_validate_json(row[0]) for row in rows]
