"""Long work in worker processes, job state and progress in the database.

* :class:`WorkerPool` — a ``ProcessPoolExecutor`` with the *spawn* context (IPOPT's MUMPS is not
  thread-safe, and forking a threaded server is unsafe). Plans and jobs both run there, never in a
  request thread. Each worker gets, through the pool initializer, a queue for progress events and a
  watchdog that ends the worker when the server process is gone (after a SIGKILL nobody else would).
* :class:`JobRunner` — the server side of a job: submits it, turns the workers' events into database
  updates (through the storage's single writer) and books the outcome. Progress and state changes are
  written to SQLite, which is where ``GET /v1/jobs/{id}`` reads them.
* Job functions have the signature ``fn(inputs: dict, ctx: JobContext) -> dict`` (JSON in, JSON out)
  and must be module-level (they are sent to the worker by reference, never as pickled data).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import queue
import threading
import time
import traceback
from collections.abc import Callable, Mapping
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from analytics.outcome import JobContext, JobFn
from api.storage import Storage, StorageError

log = logging.getLogger("trackkeeper.jobs")

T = TypeVar("T")

# Modules imported by every worker at start so the first request does not pay for them.
WARM_MODULES = ("numpy", "scipy.integrate", "models.truth", "models.mean_elements", "planner.kuga")
PROGRESS_MIN_INTERVAL_S = 0.25  # s, at most ~4 progress writes per second per job




# --------------------------------------------------------------------------------------------------
# worker side
# --------------------------------------------------------------------------------------------------
class _WorkerState:
    """The progress queue of *this worker process* (set once by the pool initializer)."""

    events: Any = None


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent_pid:
            os._exit(3)  # the server is gone: nobody will read our result


def _worker_init(events: Any, parent_pid: int, warm: tuple[str, ...]) -> None:
    _WorkerState.events = events
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watchdog", daemon=True).start()
    import importlib

    for name in warm:
        try:
            importlib.import_module(name)
        except ImportError:  # pragma: no cover - a missing optional module only costs the warm-up
            pass


def _emit(kind: str, job_id: str, progress: float, message: str) -> None:
    q = _WorkerState.events
    if q is not None:
        q.put((kind, job_id, progress, message))


def run_job(job_id: str, fn: JobFn, inputs: dict[str, Any], strategies: Mapping[str, Callable[..., Any]],
            verifier: Callable[..., Any] | None) -> dict[str, Any]:
    """Worker entry point of a job: announces the start, runs ``fn`` with a throttled progress reporter."""
    _emit("started", job_id, 0.0, "running")
    last = [0.0]

    def progress(fraction: float, message: str = "") -> None:
        f = float(fraction)
        f = 0.0 if not math.isfinite(f) else min(1.0, max(0.0, f))
        now = time.monotonic()
        if f >= 1.0 or now - last[0] >= PROGRESS_MIN_INTERVAL_S:
            last[0] = now
            _emit("progress", job_id, f, str(message))

    return fn(inputs, JobContext(job_id=job_id, progress=progress, strategies=dict(strategies), verifier=verifier))


# --------------------------------------------------------------------------------------------------
# server side
# --------------------------------------------------------------------------------------------------
EventFn = Callable[[str, str, float, str], None]


class WorkerPool:
    """Spawned worker processes plus the thread that drains their progress events."""

    def __init__(self, workers: int, on_event: EventFn) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._workers = int(workers)
        self._on_event = on_event
        self._events: Any = self._ctx.Queue()
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._executor = self._new_executor()
        self._drain = threading.Thread(target=self._drain_events, name="job-events", daemon=True)
        self._drain.start()

    @property
    def stopping(self) -> bool:
        return self._stopping.is_set()

    def _new_executor(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self._workers, mp_context=self._ctx, initializer=_worker_init,
                                   initargs=(self._events, os.getpid(), WARM_MODULES))

    def submit(self, fn: Callable[..., T], *args: Any) -> Future[T]:
        with self._lock:
            if self._stopping.is_set():
                raise BrokenProcessPool("the worker pool is shutting down")
            try:
                return self._executor.submit(fn, *args)
            except BrokenProcessPool:
                log.warning("worker pool broken (a worker died); starting a new one")
                self._executor.shutdown(wait=False, cancel_futures=True)
                self._executor = self._new_executor()
                return self._executor.submit(fn, *args)

    def _drain_events(self) -> None:
        while True:
            try:
                item = self._events.get(timeout=0.2)
            except queue.Empty:
                if self._stopping.is_set():
                    return
                continue
            except (EOFError, OSError, ValueError):
                return
            try:
                kind, job_id, progress, message = item
                self._on_event(str(kind), str(job_id), float(progress), str(message))
            except Exception:  # never let one bad event stop progress reporting
                log.exception("job event %r could not be recorded", item)

    def shutdown(self) -> None:
        """Stop now: cancel what has not started, end the running workers (their jobs are interrupted)."""
        with self._lock:
            self._stopping.set()
            ex = self._executor
        procs = list(getattr(ex, "_processes", {}).values())  # the pool's own children (started by us)
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=5.0)
        ex.shutdown(wait=True)  # the pool's manager thread sees its workers gone and releases its queues
        self._drain.join(timeout=2.0)
        self._events.close()
        self._events.join_thread()
        self._events = None  # releases its semaphores now (the resource tracker would warn at exit)


class JobRunner:
    """Submits jobs to the pool and books their progress and outcome in the database."""

    def __init__(self, storage: Storage, workers: int) -> None:
        self.storage = storage
        self.pool = WorkerPool(workers, self._on_event)

    def _on_event(self, kind: str, job_id: str, progress: float, message: str) -> None:
        try:
            if kind == "started":
                self.storage.mark_job_running(job_id)
            elif kind == "progress":
                self.storage.update_job_progress(job_id, progress, message)
        except StorageError:
            pass  # closing

    def submit(self, job_id: str, fn: JobFn, inputs: dict[str, Any], strategies: Mapping[str, Callable[..., Any]],
               verifier: Callable[..., Any] | None) -> None:
        try:
            fut = self.pool.submit(run_job, job_id, fn, inputs, dict(strategies), verifier)
        except BrokenProcessPool:
            return  # stopping: the job stays queued and is submitted again at the next start
        fut.add_done_callback(lambda f: self._done(job_id, f))

    def _done(self, job_id: str, fut: Future[dict[str, Any]]) -> None:
        try:
            if fut.cancelled():
                return  # never started: stays 'queued', resubmitted at the next start
            exc = fut.exception()
            if exc is None:
                result = fut.result()
                try:
                    self.storage.finish_job(job_id, "succeeded", result, None, "succeeded")
                except (ValueError, TypeError) as e:  # NaN/inf or not JSON: never stored as a success
                    self.storage.finish_job(job_id, "failed", None,
                                            {"type": "numerical", "message": f"result is not finite JSON: {e}"},
                                            "failed")
                return
            if isinstance(exc, BrokenProcessPool):
                if self.pool.stopping:
                    self.storage.finish_job(job_id, "interrupted", None,
                                            {"type": "interrupted", "message": "the server stopped while it ran"},
                                            "interrupted by a server stop")
                else:
                    self.storage.finish_job(job_id, "failed", None,
                                            {"type": "worker_died", "message": f"the worker process died: {exc}"},
                                            "failed")
                return
            from models.errors import InputError

            etype = "input_error" if isinstance(exc, InputError) else type(exc).__name__
            if not isinstance(exc, InputError):
                log.error("job %s failed: %s", job_id, "".join(traceback.format_exception(exc)))
            self.storage.finish_job(job_id, "failed", None, {"type": etype, "message": str(exc)[:2000]}, "failed")
        except StorageError:
            pass  # storage closed during shutdown: recovery at the next start books the job

    def shutdown(self) -> None:
        self.pool.shutdown()
