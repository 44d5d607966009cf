"""SQLite persistence under the data directory: plans, jobs and idempotency keys.

* One writer connection (guarded by a lock; every write is one transaction, ``BEGIN IMMEDIATE``),
  WAL journal, ``synchronous=FULL`` (job state changes and plans survive a power cut once committed).
  Readers use their own per-thread read-only connections, so reads never wait for a writer.
* A plan row is written with its idempotency key in one transaction, with ``json_valid`` checks on
  every JSON column: there is never a half-written plan, and nothing is written for a rejected request.
* Job states: ``queued -> running -> succeeded | failed``; ``queued | running -> cancelled | interrupted``;
  ``running -> queued`` when a graceful stop hands unfinished work back (or a worker died and the task
  runs again). Updates from workers are guarded by the current state (a late progress message never
  revives a finished job). ``insert_job`` bounds the active (queued + running) jobs per kind.
* :meth:`Storage.recover` runs once at start-up: jobs left ``running`` by a crash are marked
  ``interrupted`` (the work is gone with the process that did it); ``queued`` jobs are returned to be
  submitted again; idempotency keys claimed by plans that were never stored are released. No job is
  ever left running forever.
* Idempotency keys are claimed *before* the work (:meth:`claim_key`); a plan is then stored under the
  claim, or the claim is released if the computation failed.
* Every refused write (``sqlite3.Error``: disk full, read-only file, I/O error) is a
  :class:`StorageWriteError` (``full`` set for SQLITE_FULL); errors opening the database are one
  :class:`StorageError` line naming the path.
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

SCHEMA_VERSION = 2  # 2: job status "cancelled"
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled", "interrupted")
FINAL_JOB_STATUSES = ("succeeded", "failed", "cancelled", "interrupted")
ACTIVE_JOB_STATUSES = ("queued", "running")

_JOBS_TABLE = f"""
CREATE TABLE IF NOT EXISTS {{name}} (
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
"""
_JOB_COLUMNS = "seq, id, kind, status, progress, message, inputs, result, error, attempts, created, started, " \
               "finished, updated"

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
{_JOBS_TABLE.format(name="jobs").strip()}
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


class StorageWriteError(StorageError):
    """A write was refused by SQLite (``full``: the disk or the database size limit is full)."""

    def __init__(self, message: str, full: bool) -> None:
        super().__init__(message)
        self.full = full


class ActiveLimit(Exception):
    """``insert_job``: the kind already has ``limit`` queued or running jobs."""

    def __init__(self, kind: str, active: int, limit: int) -> None:
        super().__init__(f"{active} {kind} jobs are queued or running (limit {limit})")
        self.kind = kind
        self.active = active
        self.limit = limit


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
        try:
            self._lock_file = (self.data_dir / "server.lock").open("a+")
        except OSError as exc:
            raise StorageError(f"data_dir = {str(self.data_dir)!r}: the lock file cannot be opened "
                               f"({exc.strerror}); the directory must be writable") from exc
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
        try:
            self._writer = self._connect(read_only=False)
            self._writer.executescript(_SCHEMA)  # idempotent DDL (executescript commits by itself)
            with self._tx() as c:
                c.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)",
                          (str(SCHEMA_VERSION),))
                self._migrate(c)
        except (sqlite3.Error, StorageError) as exc:
            fcntl.flock(self._lock_file.fileno(), fcntl.LOCK_UN)
            self._lock_file.close()
            msg = str(exc) if not isinstance(exc, StorageError) else str(exc).split(": ", 1)[-1]
            raise StorageError(f"database {str(self.path)!r} cannot be opened for writing: {msg}") from None

    @staticmethod
    def _migrate(c: sqlite3.Connection) -> None:
        """Schema 1 -> 2: the jobs table's status CHECK gains 'cancelled' (table rebuilt, rows kept)."""
        sql = c.execute("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'jobs'").fetchone()[0]
        if "'cancelled'" not in sql:
            c.execute(_JOBS_TABLE.format(name="jobs_v2"))
            c.execute(f"INSERT INTO jobs_v2 ({_JOB_COLUMNS}) SELECT {_JOB_COLUMNS} FROM jobs")
            c.execute("DROP TABLE jobs")
            c.execute("ALTER TABLE jobs_v2 RENAME TO jobs")
            c.execute("CREATE INDEX IF NOT EXISTS jobs_status ON jobs (status)")
        c.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))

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
            try:
                c.execute("BEGIN IMMEDIATE")
                try:
                    yield c
                except BaseException:
                    if c.in_transaction:
                        c.execute("ROLLBACK")
                    raise
                else:
                    c.execute("COMMIT")
            except sqlite3.Error as exc:
                if c.in_transaction:
                    try:
                        c.execute("ROLLBACK")
                    except sqlite3.Error:
                        pass
                full = getattr(exc, "sqlite_errorname", "") == "SQLITE_FULL" or "full" in str(exc)
                raise StorageWriteError(f"the database {str(self.path)!r} refused a write: {exc}", full) from exc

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

    def claim_key(self, scope: str, key: str, body_hash: str, rtype: str, rid: str) -> IdempotencyRecord | None:
        """Claim ``key`` for ``rid`` before any work: None if claimed now, else the record already there
        (IdempotencyConflict if that one has a different body)."""
        with self._tx() as c:
            r = c.execute("SELECT scope, key, body_hash, resource_type, resource_id FROM idempotency_keys "
                          "WHERE scope = ? AND key = ?", (scope, key)).fetchone()
            if r is not None:
                if r["body_hash"] != body_hash:
                    raise IdempotencyConflict(key, r["resource_id"])
                return IdempotencyRecord(*r)
            c.execute("INSERT INTO idempotency_keys (scope, key, body_hash, resource_type, resource_id, created) "
                      "VALUES (?, ?, ?, ?, ?, ?)", (scope, key, body_hash, rtype, rid, utc_now()))
        return None

    def release_key(self, scope: str, key: str, rid: str) -> None:
        """Give a claimed key back (its computation failed): only if it still names ``rid`` and no plan."""
        with self._tx() as c:
            c.execute("DELETE FROM idempotency_keys WHERE scope = ? AND key = ? AND resource_id = ? "
                      "AND resource_id NOT IN (SELECT id FROM plans)", (scope, key, rid))

    def reassign_key(self, scope: str, key: str, old: str, new: str) -> None:
        with self._tx() as c:
            c.execute("UPDATE idempotency_keys SET resource_id = ? WHERE scope = ? AND key = ? AND resource_id = ?",
                      (new, scope, key, old))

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
            if existing is not None and existing != plan_id:  # == plan_id: claimed at admission by this plan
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
                   idempotency_key: str | None, max_active: int | None = None) -> tuple[str, bool]:
        """Store a queued job (and its key) atomically; ``(id, created)`` -- created False on a key replay.
        ActiveLimit (nothing stored) if ``max_active`` jobs of the kind are already queued or running."""
        text = dumps(inputs)
        now = utc_now()
        with self._tx() as c:
            existing = self._claim_key(c, f"jobs:{kind}", idempotency_key, request_hash, "job", job_id)
            if existing is not None:
                return existing, False
            if max_active is not None:
                active = int(c.execute("SELECT COUNT(*) FROM jobs WHERE kind = ? AND status IN ('queued', 'running')",
                                       (kind,)).fetchone()[0])
                if active >= max_active:
                    raise ActiveLimit(kind, active, max_active)  # rolls the key back too
            c.execute("INSERT INTO jobs (id, kind, status, progress, message, inputs, created, updated) "
                      "VALUES (?, ?, 'queued', 0, 'queued', ?, ?, ?)", (job_id, kind, text, now, now))
        return job_id, True

    def active_jobs(self, kind: str) -> int:
        """Queued + running jobs of ``kind`` (a read: ``insert_job`` makes the binding check)."""
        r = self._reader().execute("SELECT COUNT(*) FROM jobs WHERE kind = ? AND status IN ('queued', 'running')",
                                   (kind,)).fetchone()
        return int(r[0])

    def get_job(self, job_id: str) -> JobRow | None:
        r = self._reader().execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if r is None else _job_row(r)

    def jobs_with_status(self, *statuses: str) -> list[JobRow]:
        marks = ", ".join("?" for _ in statuses)
        rows = self._reader().execute(f"SELECT * FROM jobs WHERE status IN ({marks}) ORDER BY seq", statuses)
        return [_job_row(r) for r in rows.fetchall()]

    def mark_job_running(self, job_id: str, message: str = "running") -> bool:
        """A worker started the job (again, after a dead worker: ``attempts`` counts the starts)."""
        now = utc_now()
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET status = 'running', started = ?, updated = ?, attempts = attempts + 1, "
                            "message = ? WHERE id = ? AND status IN ('queued', 'running')",
                            (now, now, message[:500], job_id))
        return cur.rowcount == 1

    def requeue_job(self, job_id: str, message: str) -> bool:
        """Hand an unfinished job back (graceful stop): ``queued`` again, run at the next start."""
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET status = 'queued', message = ?, updated = ? "
                            "WHERE id = ? AND status IN ('queued', 'running')", (message[:500], utc_now(), job_id))
        return cur.rowcount == 1

    def requeue_running(self, message: str) -> int:
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET status = 'queued', message = ?, updated = ? WHERE status = 'running'",
                            (message[:500], utc_now()))
        return int(cur.rowcount)

    def count_jobs(self, kind: str, *statuses: str) -> int:
        marks = ", ".join("?" for _ in statuses)
        return int(self._reader().execute(f"SELECT COUNT(*) FROM jobs WHERE kind = ? AND status IN ({marks})",
                                          (kind, *statuses)).fetchone()[0])

    def update_job_progress(self, job_id: str, progress: float, message: str) -> bool:
        p = min(1.0, max(0.0, float(progress))) if progress == progress else 0.0
        with self._tx() as c:
            cur = c.execute("UPDATE jobs SET progress = MAX(progress, ?), message = ?, updated = ? "
                            "WHERE id = ? AND status = 'running'", (p, message[:500], utc_now(), job_id))
        return cur.rowcount == 1

    def finish_job(self, job_id: str, status: str, result: dict[str, Any] | None,
                   error: dict[str, Any] | None, message: str) -> bool:
        """Terminal state (succeeded / failed / interrupted) from an active one; False if already final."""
        if status not in FINAL_JOB_STATUSES:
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
            c.execute("DELETE FROM idempotency_keys WHERE resource_type = 'plan' "
                      "AND resource_id NOT IN (SELECT id FROM plans)")  # claims of plans never stored
        return self.jobs_with_status("queued")
