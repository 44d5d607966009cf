"""SQLite persistence under the data directory: plans, jobs and idempotency keys.

* One writer connection (guarded by a lock; every write is one transaction, ``BEGIN IMMEDIATE``),
  WAL journal, ``synchronous=FULL`` (job state changes and plans survive a power cut once committed).
  Readers use their own per-thread read-only connections, so reads never wait for a writer.
* A plan row is written with its idempotency key in one transaction, with ``json_valid`` checks on
  every JSON column: there is never a half-written plan, and nothing is written for a rejected request.
* Job states: ``queued -> running -> succeeded | failed``; ``queued | running -> interrupted``. Updates
  from workers are guarded by the current state (a late progress message never revives a finished job).
* :meth:`Storage.recover` runs once at start-up: jobs left ``running`` by a crash are marked
  ``interrupted`` (the work is gone with the process that did it); ``queued`` jobs are returned to be
  submitted again. No job is ever left running forever.
* A lock file (``fcntl.flock``) stops a second server from using the same data directory.
"""

from __future__ import annotations

import fcntl
import json
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 1
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "interrupted")
ACTIVE_JOB_STATUSES = ("queued", "running")

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS plans (
    seq          INTEGER PRIMARY KEY AUTOINCREMENT,
    id           TEXT NOT NULL UNIQUE,
    created      TEXT NOT NULL,
    strategy     TEXT NOT NULL,
    status       TEXT NOT NULL,
    inputs       TEXT NOT NULL CHECK (json_valid(inputs)),
    result       TEXT NOT NULL CHECK (json_valid(result)),
    provenance   TEXT NOT NULL CHECK (json_valid(provenance)),
    request_hash TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS jobs (
    seq       INTEGER PRIMARY KEY AUTOINCREMENT,
    id        TEXT NOT NULL UNIQUE,
    kind      TEXT NOT NULL,
    status    TEXT NOT NULL CHECK (status IN ({", ".join(repr(s) for s in JOB_STATUSES)})),
    progress  REAL NOT NULL DEFAULT 0 CHECK (progress >= 0 AND progress <= 1),
    message   TEXT NOT NULL DEFAULT '',
    inputs    TEXT NOT NULL CHECK (json_valid(inputs)),
    result    TEXT CHECK (result IS NULL OR json_valid(result)),
    error     TEXT CHECK (error IS NULL OR json_valid(error)),
    attempts  INTEGER NOT NULL DEFAULT 0,
    created   TEXT NOT NULL,
    started   TEXT,
    finished  TEXT,
    updated   TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status);
CREATE TABLE IF NOT EXISTS idempotency_keys (
    scope         TEXT NOT NULL,
    key           TEXT NOT NULL,
    body_hash     TEXT NOT NULL,
    resource_type TEXT NOT NULL CHECK (resource_type IN ('plan', 'job')),
    resource_id   TEXT NOT NULL,
    created       TEXT NOT NULL,
    PRIMARY KEY (scope, key)
);
"""


def utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="microseconds")


def dumps(obj: Any) -> str:
    """Strict JSON (no NaN/inf: ``ValueError``), compact, stable key order."""
    return json.dumps(obj, allow_nan=False, separators=(",", ":"), sort_keys=True)


class StorageError(RuntimeError):
    """The database cannot be used (locked by another server, corrupt, unwritable)."""


class IdempotencyConflict(Exception):
    """The key was used before with a different request body."""

    def __init__(self, key: str, resource_id: str) -> None:
        super().__init__(key)
        self.key = key
        self.resource_id = resource_id


@dataclass(frozen=True)
class IdempotencyRecord:
    scope: str
    key: str
    body_hash: str
    resource_type: str
    resource_id: str


@dataclass(frozen=True)
class PlanRow:
    id: str
    created: str
    strategy: str
    status: str
    inputs: dict[str, Any]
    result: dict[str, Any]
    provenance: dict[str, Any]


@dataclass(frozen=True)
class JobRow:
    id: str
    kind: str
    status: str
    progress: float
    message: str
    inputs: dict[str, Any]
    result: dict[str, Any] | None
    error: dict[str, Any] | None
    attempts: int
    created: str
    started: str | None
    finished: str | None
    updated: str


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _plan_row(r: sqlite3.Row) -> PlanRow:
    return PlanRow(r["id"], r["created"], r["strategy"], r["status"], json.loads(r["inputs"]),
                   json.loads(r["result"]), json.loads(r["provenance"]))


def _job_row(r: sqlite3.Row) -> JobRow:
    return JobRow(r["id"], r["kind"], r["status"], float(r["progress"]), r["message"], json.loads(r["inputs"]),
                  _loads(r["result"]), _loads(r["error"]), int(r["attempts"]), r["created"], r["started"],
                  r["finished"], r["updated"])


class Storage:
    """The service's database. Thread-safe; one instance per process and data directory."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        try:
            self.data_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StorageError(f"data_dir = {str(self.data_dir)!r} cannot be created: {exc.strerror}") from exc
        self.path = self.data_dir / "trackkeeper.sqlite3"
        self._lock_file = (self.data_dir / "server.lock").open("a+")
        try:
            fcntl.flock(self._lock_file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._lock_file.close()
            raise StorageError(f"data_dir = {str(self.data_dir)!r} is in use by another trackkeeper server") from exc
        self._write_lock = threading.Lock()
        self._local = threading.local()
        self._readers: list[sqlite3.Connection] = []
        self._readers_lock = threading.Lock()
        self._closed = False
        self._writer = self._connect(read_only=False)
        self._writer.executescript(_SCHEMA)  # idempotent DDL (executescript commits by itself)
        with self._tx() as c:
            c.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))

    # --- connections -------------------------------------------------------------------------------
    def _connect(self, read_only: bool) -> sqlite3.Connection:
        if read_only:
            conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, check_same_thread=False,
                                   isolation_level=None, timeout=30.0)
            conn.execute("PRAGMA query_only = ON")
        else:
            conn = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None, timeout=30.0)
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StorageError(f"journal_mode = {mode!r}: the database needs WAL")
            conn.execute("PRAGMA synchronous = FULL")
            conn.execute("PRAGMA foreign_keys = ON")
        conn.execute("PRAGMA busy_timeout = 30000")
        conn.row_factory = sqlite3.Row
        return conn

    def _reader(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = self._connect(read_only=True)
            self._local.conn = conn
            with self._readers_lock:
                self._readers.append(conn)
        return conn

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One write transaction on the writer connection (rolled back on any exception)."""
        with self._write_lock:
            if self._closed:
                raise StorageError("storage is closed")
            c = self._writer
            c.execute("BEGIN IMMEDIATE")
            try:
                yield c
            except BaseException:
                c.execute("ROLLBACK")
                raise
            else:
                c.execute("COMMIT")

    def close(self) -> None:
        with self._write_lock:
            if self._closed:
                return
            self._closed = True
            self._writer.close()
        with self._readers_lock:
            for r in self._readers:
                try:
                    r.close()
                except sqlite3.Error:
                    pass
            self._readers.clear()
        try:
            fcntl.flock(self._lock_file.fileno(), fcntl.LOCK_UN)
        finally:
            self._lock_file.close()

    # --- health ------------------------------------------------------------------------------------
    def integrity_check(self) -> str:
        row = self._reader().execute("PRAGMA quick_check").fetchone()
        return str(row[0])

    def ping(self) -> bool:
        try:
            self._reader().execute("SELECT 1").fetchone()
        except sqlite3.Error:
            return False
        return True

    # --- idempotency -------------------------------------------------------------------------------
    def idempotency_lookup(self, scope: str, key: str) -> IdempotencyRecord | None:
        r = self._reader().execute(
            "SELECT scope, key, body_hash, resource_type, resource_id FROM idempotency_keys "
            "WHERE scope = ? AND key = ?",
            (scope, key),
        ).fetchone()
        return None if r is None else IdempotencyRecord(*r)

    @staticmethod
    def _claim_key(c: sqlite3.Connection, scope: str, key: str | None, body_hash: str, rtype: str,
                   rid: str) -> str | None:
        """Inside a write transaction: record the key, or return the id already stored for it."""
        if key is None:
            return None
        r = c.execute("SELECT body_hash, resource_id FROM idempotency_keys WHERE scope = ? AND key = ?",
                      (scope, key)).fetchone()
        if r is not None:
            if r["body_hash"] != body_hash:
                raise IdempotencyConflict(key, r["resource_id"])
            return str(r["resource_id"])
        c.execute("INSERT INTO idempotency_keys (scope, key, body_hash, resource_type, resource_id, created) "
                  "VALUES (?, ?, ?, ?, ?, ?)", (scope, key, body_hash, rtype, rid, utc_now()))
        return None

    # --- plans -------------------------------------------------------------------------------------
    def insert_plan(self, plan_id: str, created: str, strategy: str, status: str, inputs: dict[str, Any],
                    result: dict[str, Any], provenance: dict[str, Any], request_hash: str,
                    idempotency_key: str | None) -> str:
        """Store a plan (and its key) atomically; returns the id stored (an earlier one on a key replay)."""
        texts = (dumps(inputs), dumps(result), dumps(provenance))  # fail before the transaction
        with self._tx() as c:
            existing = self._claim_key(c, "plans", idempotency_key, request_hash, "plan", plan_id)
            if existing is not None:
                return existing
            c.execute("INSERT INTO plans (id, created, strategy, status, inputs, result, provenance, request_hash) "
                      "VALUES (?, ?, ?, ?, ?, ?, ?, ?)", (plan_id, created, strategy, status, *texts, request_hash))
        return plan_id

    def get_plan(self, plan_id: str) -> PlanRow | None:
        r = self._reader().execute("SELECT * FROM plans WHERE id = ?", (plan_id,)).fetchone()
        return None if r is None else _plan_row(r)

    def list_plans(self, limit: int, offset: int) -> tuple[list[dict[str, Any]], int]:
        conn = self._reader()
        total = int(conn.execute("SELECT COUNT(*) FROM plans").fetchone()[0])
        rows = conn.execute(
            "SELECT id, created, strategy, status, "
            "json_extract(result, '$.summary.maneuver_count') AS maneuver_count, "
            "json_extract(result, '$.summary.propellant_kg') AS propellant_kg, "
            "json_extract(result, '$.summary.horizon_days') AS horizon_days "
            "FROM plans ORDER BY seq DESC LIMIT ? OFFSET ?", (limit, offset)).fetchall()
        return [dict(r) for r in rows], total

    def count_plans(self) -> int:
        return int(self._reader().execute("SELECT COUNT(*) FROM plans").fetchone()[0])

    # --- jobs --------------------------------------------------------------------------------------
    def insert_job(self, job_id: str, kind: str, inputs: dict[str, Any], request_hash: str,
                   idempotency_key: str | None) -> tuple[str, bool]:
        """Store a queued job (and its key) atomically; ``(id, created)`` -- created False on a key replay."""
        text = dumps(inputs)
        now = utc_now()
        with self._tx() as c:
            existing = self._claim_key(c, f"jobs:{kind}", idempotency_key, request_hash, "job", job_id)
            if existing is not None:
                return existing, False
            c.execute("INSERT INTO jobs (id, kind, status, progress, message, inputs, created, updated) "
                      "VALUES (?, ?, 'queued', 0, 'queued', ?, ?, ?)", (job_id, kind, text, now, now))
        return job_id, True

    def get_job(self, job_id: str) -> JobRow | None:
        r = self._reader().execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if r is None else _job_row(r)

    def jobs_with_status(self, *statuses: str) -> list[JobRow]:
        marks = ", ".join("?" for _ in statuses)
        rows = self._reader().execute(f"SELECT * FROM jobs WHERE status IN ({marks}) ORDER BY seq", statuses)
        return [_job_row(r) for r in rows.fetchall()]

    def mark_job_running(self, job_id: str) -> bool:
        now = utc_now()
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET status = 'running', started = ?, updated = ?, attempts = attempts + 1, "
                            "message = 'running' WHERE id = ? AND status = 'queued'", (now, now, job_id))
        return cur.rowcount == 1

    def update_job_progress(self, job_id: str, progress: float, message: str) -> bool:
        p = min(1.0, max(0.0, float(progress))) if progress == progress else 0.0
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET progress = MAX(progress, ?), message = ?, updated = ? "
                            "WHERE id = ? AND status = 'running'", (p, message[:500], utc_now(), job_id))
        return cur.rowcount == 1

    def finish_job(self, job_id: str, status: str, result: dict[str, Any] | None,
                   error: dict[str, Any] | None, message: str) -> bool:
        """Terminal state (succeeded / failed / interrupted) from an active one; False if already final."""
        if status not in ("succeeded", "failed", "interrupted"):
            raise ValueError(f"status = {status!r} is not a terminal job status")
        rtext = None if result is None else dumps(result)
        etext = None if error is None else dumps(error)
        now = utc_now()
        with self._tx() as c:
            cur = c.execute(
                "UPDATE jobs SET status = ?, result = ?, error = ?, message = ?, finished = ?, updated = ?, "
                "progress = CASE WHEN ? = 'succeeded' THEN 1.0 ELSE progress END "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (status, rtext, etext, message[:500], now, now, status, job_id))
        return cur.rowcount == 1

    def recover(self) -> list[JobRow]:
        """Start-up: ``running`` -> ``interrupted``; returns the ``queued`` jobs to submit again."""
        now = utc_now()
        err = dumps({"type": "interrupted",
                     "message": "the server stopped while this job ran (crash or shutdown); submit it again"})
        with self._tx() as c:
            c.execute("UPDATE jobs SET status = 'interrupted', error = ?, finished = ?, updated = ?, "
                      "message = 'interrupted by a server stop' WHERE status = 'running'", (err, now, now))
        return self.jobs_with_status("queued")
