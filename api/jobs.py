"""Plans and jobs on Dask distributed; job state, progress and outcome in SQLite (the single source of truth).

* :class:`Engine` — a ``distributed.Client``: on an embedded ``LocalCluster`` of worker *processes*
  (``threads_per_worker=1``: IPOPT's MUMPS and the numba force model are not run in threads) by
  default, or on an existing scheduler (``TRACKKEEPER_SCHEDULER=tcp://HOST:8786``; its workers need
  trackkeeper importable). A worker that dies (SIGKILL, OOM) is restarted by its nanny and the
  scheduler runs its task again on a live worker; a task whose workers died more than
  ``task_retries`` times fails with ``KilledWorker`` and the job is marked ``failed`` / ``worker_died``
  (the scheduler's ``allowed-failures``). A worker process ends with the server (distributed's parent
  pipe), so a SIGKILLed server leaves no workers behind.
* :class:`JobRunner` — the server side of jobs. A queued job is a row in SQLite; the dispatcher
  thread hands at most ``job_slots`` of them to the engine at a time (the rest stay ``queued`` in the
  database, cancellable for free; by default one worker is left for plans, which also run at a
  higher priority). Workers report ``started`` / ``progress`` through Dask events
  (``Worker.log_event``), which the runner writes through the storage's single writer; the outcome
  is booked by the future's callback. Cancelling running work cancels its future and restarts the
  worker computing it (a Python thread cannot be stopped any other way); a plan past its timeout,
  or whose client went away, is stopped the same way.
* :class:`PlanGate` — synchronous plans: a bounded number in flight per server (429 beyond it) and
  the Idempotency-Key claimed in the database *before* any work, so concurrent requests with one key
  wait for the one computation and a different body is refused at once.
* :class:`Admission` — the case checks of admission (``analytics.case.build_case``: the initial state
  propagated against the reference, ~40 ms of CPU per request; profile data against the span) run in
  a small pool of admission *processes* (spawn, niced ``ADMISSION_NICE``), never in the server's
  threads: 80 admissions at once would otherwise hold the server's GIL for seconds, and ``/healthz``
  and reads wait behind them (measured: loop lag max 216 ms, health p99 ~200 ms; benchmarks/load.py).
  A verdict is cached per request (a retry with the same body is not checked twice).
* Job functions have the signature ``fn(inputs: dict, ctx: JobContext) -> dict`` (JSON in, JSON out)
  and must be module-level (they travel to the workers by reference, module and name).

Size (~780 lines, ~30 of them this docstring): the engine, the job runner, the plan gate and admission are one
module because they are one protocol: the gate and the runner share the engine's futures, the claim rows and the
cancel/stop path (a plan stopped for a timeout, a gone client or a cancel goes through the same worker restart),
and admission answers before the gate claims. Split, each part would import the others' private state.
"""

from __future__ import annotations

import importlib
import logging
import math
import multiprocessing
import os
import queue
import signal
import sqlite3
import threading
import time
import traceback
import uuid
from collections import OrderedDict
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from analytics.outcome import JobContext, JobFn
from api.storage import JobRow, Storage, StorageError, StorageWriteError
from models.errors import InputError

log = logging.getLogger("trackkeeper.jobs")


# Modules imported by every worker at start so the first request does not pay for them.
WARM_MODULES = ("numpy", "scipy.integrate", "models.truth", "models.mean_elements", "planner.kuga")
PROGRESS_MIN_INTERVAL_S = 0.25  # s, at most ~4 progress events per second per task
EVENT_TOPIC = "trackkeeper"
PLAN_PRIORITY = 10  # Dask priority of plans over jobs (a waiting request before a background job)
POLL_S = 0.2  # s, slice of a request thread's wait for its plan (cancellation and timeout checks)




# --------------------------------------------------------------------------------------------------
# errors the server maps to HTTP (status_code, code, optional Retry-After)
# --------------------------------------------------------------------------------------------------
class EngineError(Exception):
    status_code = 503
    code = "unavailable"

    def __init__(self, message: str, retry_after_s: float | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.retry_after_s = retry_after_s


class QueueFull(EngineError):
    status_code = 429
    code = "queue_full"


class Conflict(EngineError):
    status_code = 409
    code = "conflict"


class WorkLost(EngineError):
    """The computation could not be completed (its workers died, timeout, shutdown)."""


class ClientGone(EngineError):
    status_code = 499  # never sent: the client is gone
    code = "client_closed_request"


# --------------------------------------------------------------------------------------------------
# worker side
# --------------------------------------------------------------------------------------------------
def _emit(kind: str, task: str, job_id: str | None, progress: float = 0.0, message: str = "") -> None:
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):  # not on a Dask worker (in-process use): nothing to report to
        return
    w.log_event(EVENT_TOPIC, {"kind": kind, "task": task, "job_id": job_id, "progress": float(progress),
                              "message": str(message)[:500], "worker": w.address, "pid": os.getpid()})


class WarmUp(WorkerPlugin):
    """Worker plugin: imports the heavy modules when a worker (or its restart) comes up."""

    name = "trackkeeper-warm-up"

    def setup(self, worker: Any) -> None:
        for name in WARM_MODULES:
            try:
                importlib.import_module(name)
            except ImportError:  # pragma: no cover - a missing optional module only costs the warm-up
                pass


WORKER_NICE = 10  # embedded workers compute at nice +10: the HTTP event loop keeps the CPU when it needs it


class LowerPriority(WorkerPlugin):
    """Worker plugin of the embedded cluster: every thread of the worker process gets ``WORKER_NICE`` more
    niceness (threads started later inherit it), so on a machine with as many workers as cores the server's
    event loop (health checks, reads, admission) is scheduled ahead of the plans and jobs."""

    name = "trackkeeper-worker-priority"

    def setup(self, worker: Any) -> None:
        try:
            tids = [int(t) for t in os.listdir("/proc/self/task")]
        except OSError:  # pragma: no cover - not Linux: the whole process at once
            tids = [0]
        for tid in tids:
            try:
                os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + WORKER_NICE))
            except OSError:  # pragma: no cover - a thread that ended meanwhile
                pass


def run_job(task: str, job_id: str, fn: JobFn, inputs: dict[str, Any], strategies: Mapping[str, Callable[..., Any]],
            verifier: Callable[..., Any] | None) -> dict[str, Any]:
    """Worker entry point of a job: announces the start, runs ``fn`` with a throttled progress reporter."""
    _emit("started", task, job_id)
    last = [0.0]

    def progress(fraction: float, message: str = "") -> None:
        f = float(fraction)
        f = 0.0 if not math.isfinite(f) else min(1.0, max(0.0, f))
        now = time.monotonic()
        if f >= 1.0 or now - last[0] >= PROGRESS_MIN_INTERVAL_S:
            last[0] = now
            _emit("progress", task, job_id, f, str(message))

    return fn(inputs, JobContext(job_id=job_id, progress=progress, strategies=dict(strategies), verifier=verifier))


def run_plan(task: str, execute: Callable[..., dict[str, Any]], *args: Any) -> dict[str, Any]:
    """Worker entry point of a plan: announces where it runs (so a timeout can stop it), then plans."""
    _emit("started", task, None)
    return execute(*args)


# --------------------------------------------------------------------------------------------------
# the engine
# --------------------------------------------------------------------------------------------------
EventFn = Callable[[dict[str, Any]], None]


class Engine:
    """A Dask client on an embedded LocalCluster (``scheduler=None``) or an existing scheduler."""

    def __init__(self, workers: int, scheduler: str | None, task_retries: int, on_event: EventFn) -> None:
        dask: Any = importlib.import_module("dask")
        distributed: Any = importlib.import_module("distributed")
        self._on_event = on_event
        self.where: dict[str, tuple[str, int]] = {}  # task key -> (worker address, pid), from 'started' events
        self.cluster: Any = None
        self.client: Any = None
        cfg = {"distributed.scheduler.allowed-failures": int(task_retries),
               "distributed.scheduler.worker-saturation": 1.0}  # one task per worker thread, the rest wait
        with dask.config.set(cfg):
            if scheduler:
                try:
                    self.client = distributed.Client(scheduler, timeout="10s", set_as_default=False)
                except (OSError, TimeoutError) as exc:
                    raise StorageError(f"scheduler = {scheduler!r}: cannot connect ({exc})") from exc
            else:
                self.cluster = distributed.LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                                        dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                                                        scheduler_kwargs={"dashboard": False},
                                                        scheduler_port=0, host="127.0.0.1")
                self.client = distributed.Client(self.cluster, set_as_default=False)
        self.client.register_plugin(WarmUp(), name=WarmUp.name)
        if self.cluster is not None:  # an external cluster's workers are its operator's to schedule
            self.client.register_plugin(LowerPriority(), name=LowerPriority.name)
        self.client.subscribe_topic(EVENT_TOPIC, self._event)

    def _event(self, event: Any) -> None:  # on the client's event loop: record and hand on, never block
        try:
            _, msg = event
            if msg.get("kind") == "started":
                self.where[str(msg["task"])] = (str(msg["worker"]), int(msg.get("pid", 0)))
            self._on_event(msg)
        except Exception:  # never let one bad event stop the event stream
            log.exception("engine event %r could not be handled", event)

    def threads(self) -> int:
        info = self.client.scheduler_info(n_workers=-1)
        return sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())

    def submit(self, fn: Callable[..., Any], *args: Any, key: str, priority: int = 0) -> Any:
        return self.client.submit(fn, *args, key=key, priority=priority, pure=False)

    def stop_task(self, fut: Any, key: str) -> None:
        """Cancel a task; if a worker is computing it, end that worker (its nanny starts a new one).

        A worker of the embedded cluster is SIGKILLed (a graceful worker close waits for its running
        task, which is what must stop); a worker of an external cluster is restarted through its nanny."""
        where = self.where.pop(key, None)
        addr = None if where is None else where[0]
        pid = 0 if where is None else where[1]
        if addr is None:
            try:
                proc = self.client.processing()
                addr = next((w for w, keys in proc.items() if list(keys) == [key]), None)  # alone: computing it
            except Exception:  # the scheduler is gone: nothing is computing
                addr = None
        try:
            fut.cancel(force=True)
        except Exception:
            pass
        if pid and self.cluster is not None and _is_descendant(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            return
        if addr is not None:
            threading.Thread(target=self._restart, args=(addr,), name="restart-worker", daemon=True).start()

    def _restart(self, addr: str) -> None:
        try:
            self.client.restart_workers([addr], timeout=60, raise_for_error=False)
        except Exception as exc:  # the worker may already be gone
            log.warning("worker %s could not be restarted: %s", addr, exc)

    def close(self) -> None:
        try:
            self.client.close(timeout=10)
        finally:
            if self.cluster is not None:
                self.cluster.close(timeout=20)


def _is_descendant(pid: int) -> bool:
    """``pid`` is a process this server started (a worker of its embedded cluster)?"""
    me = os.getpid()
    for _ in range(8):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                pid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            return False
        if pid == me:
            return True
        if pid <= 1:
            return False
    return False


def _killed_worker(exc: BaseException) -> bool:
    return type(exc).__name__ == "KilledWorker"


def _cancelled(exc: BaseException) -> bool:
    return type(exc).__name__ in ("CancelledError", "FutureCancelledError")


# --------------------------------------------------------------------------------------------------
# jobs
# --------------------------------------------------------------------------------------------------
@dataclass
class _Dispatched:
    job_id: str
    kind: str
    key: str
    future: Any


class JobRunner:
    """Dispatches queued jobs from SQLite to the engine and books their progress and outcome."""

    def __init__(self, storage: Storage, *, workers: int, scheduler: str | None, task_retries: int,
                 job_slots: int | None, resolve: Callable[[JobRow], tuple[JobFn, dict[str, Any]] | None]) -> None:
        self.storage = storage
        self._resolve = resolve  # job row -> (fn, extra kwargs) or None (unknown kind: failed here)
        self._events: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self.engine = Engine(workers, scheduler, task_retries, self._events.put)
        self.slots = job_slots if job_slots is not None else max(1, self.engine.threads() - 1)
        self._lock = threading.Condition()
        self._dispatched: dict[str, _Dispatched] = {}
        self._unbooked: dict[str, tuple[str, dict[str, Any] | None, dict[str, Any] | None, str]] = {}
        self._draining = False
        self._closed = False
        self._drain = threading.Thread(target=self._drain_events, name="job-events", daemon=True)
        self._drain.start()
        self._dispatcher = threading.Thread(target=self._dispatch_loop, name="job-dispatch", daemon=True)
        self._dispatcher.start()

    # --- events from the workers -------------------------------------------------------------------
    def _drain_events(self) -> None:
        while True:
            msg = self._events.get()
            if msg is None:
                return
            job_id = msg.get("job_id")
            if not job_id:
                continue
            try:
                with self._lock:
                    d = self._dispatched.get(job_id)
                if d is None or d.key != msg.get("task"):
                    continue  # a cancelled or finished task's late event
                if msg["kind"] == "started":
                    self.storage.mark_job_running(job_id, f"running on {msg.get('worker', '?')}")
                elif msg["kind"] == "progress":
                    self.storage.update_job_progress(job_id, float(msg["progress"]), str(msg["message"]))
            except (StorageError, sqlite3.Error) as exc:
                log.warning("job %s: event not recorded (%s)", job_id, exc)

    # --- dispatch ----------------------------------------------------------------------------------
    def wake(self) -> None:
        with self._lock:
            self._lock.notify_all()

    def _dispatch_loop(self) -> None:
        while True:
            with self._lock:
                if self._closed:
                    return
                self._lock.wait(timeout=1.0)
                if self._closed:
                    return
                if self._draining:
                    continue
                free = self.slots - len(self._dispatched)
                busy = set(self._dispatched)
            self._retry_unbooked()
            if free <= 0:
                continue
            try:
                rows = [j for j in self.storage.jobs_with_status("queued") if j.id not in busy][:free]
            except (StorageError, sqlite3.Error):
                continue
            for row in rows:
                self._submit(row)

    def _submit(self, row: JobRow) -> None:
        resolved = self._resolve(row)
        if resolved is None:
            self._book(row.id, "failed", None, {"type": "job_kind_unavailable",
                                               "message": f"job kind {row.kind} is not in this build"}, "failed")
            return
        fn, extra = resolved
        key = f"job-{row.kind}-{row.id}-{uuid.uuid4().hex[:8]}"
        with self._lock:
            if self._closed or self._draining or row.id in self._dispatched:
                return
            now = self.storage.get_job(row.id)
            if now is None or now.status != "queued":
                return  # cancelled meanwhile
            fut = self.engine.submit(run_job, key, row.id, fn, row.inputs, extra.get("strategies", {}),
                                     extra.get("verifier"), key=key)
            self._dispatched[row.id] = _Dispatched(row.id, row.kind, key, fut)
        fut.add_done_callback(lambda f: self._done(row.id, key, f))

    def _done(self, job_id: str, key: str, fut: Any) -> None:
        with self._lock:
            d = self._dispatched.get(job_id)
            if d is None or d.key != key:
                return
            del self._dispatched[job_id]
            self.engine.where.pop(key, None)
            self._lock.notify_all()
        try:
            self._outcome(job_id, fut)
        except Exception as exc:  # an outcome that cannot even be read (e.g. not deserialisable)
            log.exception("job %s: outcome unreadable", job_id)
            self._book(job_id, "failed", None, {"type": type(exc).__name__, "message": str(exc)[:2000]}, "failed")

    def _outcome(self, job_id: str, fut: Any) -> None:
        if fut.status == "cancelled":  # not by us (we forget the task first): the scheduler lost it
            with self._lock:
                closed = self._closed
            if not closed:
                self.storage.requeue_job(job_id, "its task was lost by the scheduler; queued again")
                self.wake()
            return
        exc = fut.exception()
        if exc is None:
            self._book(job_id, "succeeded", fut.result(), None, "succeeded")
            return
        if _killed_worker(exc):
            self._book(job_id, "failed", None,
                       {"type": "worker_died", "message": f"the worker process died while running this job on each "
                                                          f"of its attempts ({exc})"}, "failed")
            return
        if _cancelled(exc):
            return
        etype = "input_error" if isinstance(exc, InputError) else type(exc).__name__
        if not isinstance(exc, InputError):
            log.error("job %s failed: %s", job_id, "".join(traceback.format_exception(exc)))
        self._book(job_id, "failed", None, {"type": etype, "message": str(exc)[:2000]}, "failed")

    def _book(self, job_id: str, status: str, result: dict[str, Any] | None, error: dict[str, Any] | None,
              message: str) -> None:
        """The final write; if the database refuses it, the job is failed with the reason (or retried later)."""
        try:
            self.storage.finish_job(job_id, status, result, error, message)
            return
        except (ValueError, TypeError) as exc:  # NaN/inf or not JSON: never stored as a success
            status, result, message = "failed", None, "failed"
            error = {"type": "numerical", "message": f"result is not finite JSON: {exc}"}
        except StorageWriteError as exc:
            log.error("job %s: the final write failed: %s", job_id, exc)
            status, result, message = "failed", None, "failed"
            error = {"type": "storage_full" if exc.full else "storage_error",
                     "message": f"the result could not be stored ({exc}); submit the job again"}
        except StorageError:
            return  # closing: the job stays as the database shows it (recovery at the next start books it)
        try:
            self.storage.finish_job(job_id, status, result, error, message)
        except (StorageError, sqlite3.Error) as exc:
            log.error("job %s: even the failure could not be stored (%s); retrying", job_id, exc)
            with self._lock:
                self._unbooked[job_id] = (status, result, error, message)

    def _retry_unbooked(self) -> None:
        with self._lock:
            pending = dict(self._unbooked)
        for job_id, (status, result, error, message) in pending.items():
            try:
                self.storage.finish_job(job_id, status, result, error, message)
            except (StorageError, sqlite3.Error):
                continue
            with self._lock:
                self._unbooked.pop(job_id, None)

    # --- cancel ------------------------------------------------------------------------------------
    def cancel(self, job_id: str) -> bool:
        """Cancel a queued or running job; False if it had already finished."""
        with self._lock:
            if not self.storage.finish_job(job_id, "cancelled", None,
                                           {"type": "cancelled", "message": "cancelled by DELETE /v1/jobs/{id}"},
                                           "cancelled"):
                return False
            d = self._dispatched.pop(job_id, None)
            self._lock.notify_all()
        if d is not None:
            self.engine.stop_task(d.future, d.key)
        return True

    def active(self) -> int:
        with self._lock:
            return len(self._dispatched)

    # --- shutdown ----------------------------------------------------------------------------------
    def drain(self) -> None:
        """Stop dispatching (graceful shutdown has begun): queued jobs stay queued for the next start."""
        with self._lock:
            self._draining = True

    def shutdown(self, grace_s: float) -> list[str]:
        """Wait up to ``grace_s`` for running jobs, then hand the rest back (``queued`` again); stop the engine.
        Returns the ids handed back."""
        self.drain()
        deadline = time.monotonic() + max(0.0, grace_s)
        with self._lock:
            while self._dispatched and time.monotonic() < deadline:
                self._lock.wait(timeout=min(0.2, max(0.0, deadline - time.monotonic())))
            left = list(self._dispatched.values())
            self._dispatched.clear()
            self._closed = True
            self._lock.notify_all()
        handed: list[str] = []
        for d in left:
            try:
                if self.storage.requeue_job(d.job_id, "handed back at a server stop; runs again at the next start"):
                    handed.append(d.job_id)
            except (StorageError, sqlite3.Error) as exc:
                log.error("job %s could not be handed back: %s", d.job_id, exc)
            try:
                d.future.cancel(force=True)
            except Exception:
                pass
        self._events.put(None)
        self._drain.join(timeout=5.0)
        self._dispatcher.join(timeout=5.0)
        try:
            self.engine.close()
        except Exception as exc:  # pragma: no cover - closing a broken cluster
            log.warning("engine did not close cleanly: %s", exc)
        return handed


# --------------------------------------------------------------------------------------------------
# plans (synchronous requests)
# --------------------------------------------------------------------------------------------------
@dataclass
class _Claim:
    done: threading.Event = field(default_factory=threading.Event)
    error: BaseException | None = None


class PlanGate:
    """Bounded plans in flight, idempotency keys claimed at admission, plans run and stopped on the engine."""

    def __init__(self, runner: JobRunner, storage: Storage, max_in_flight: int, retry_after_s: float) -> None:
        self.runner = runner
        self.storage = storage
        self.max_in_flight = int(max_in_flight)
        self.retry_after_s = float(retry_after_s)
        self._lock = threading.Lock()
        self._in_flight = 0
        self._claims: dict[tuple[str, str], _Claim] = {}
        self.stopping = threading.Event()  # stop now: plans in flight are stopped
        self._drain_deadline: float | None = None  # graceful shutdown: no new plans; in flight until then

    def drain(self, grace_s: float) -> None:
        with self._lock:
            if self._drain_deadline is None:
                self._drain_deadline = time.monotonic() + max(0.0, grace_s)

    @property
    def draining(self) -> bool:
        return self._drain_deadline is not None or self.stopping.is_set()

    def grace_left(self, grace_s: float) -> float:
        with self._lock:
            if self._drain_deadline is None:
                return grace_s
            return max(0.0, self._drain_deadline - time.monotonic())

    def _must_stop(self) -> bool:
        d = self._drain_deadline
        return self.stopping.is_set() or (d is not None and time.monotonic() > d)

    # --- admission ---------------------------------------------------------------------------------
    def admit(self) -> None:
        """Take a plan slot (QueueFull beyond the bound; WorkLost while shutting down); ``release`` after."""
        with self._lock:
            if self.draining:
                raise WorkLost("the server is shutting down; retry shortly", self.retry_after_s)
            if self._in_flight >= self.max_in_flight:
                raise QueueFull(f"{self._in_flight} plans are in progress, the limit of this server "
                                f"(max_queued_jobs = {self.max_in_flight}); retry later", self.retry_after_s)
            self._in_flight += 1

    def release(self) -> None:
        with self._lock:
            self._in_flight = max(0, self._in_flight - 1)

    def in_flight(self) -> int:
        with self._lock:
            return self._in_flight

    def once(self, scope: str, key: str, body_hash: str, plan_id: str, compute: Callable[[], str],
             shared: tuple[type[BaseException], ...]) -> tuple[str, bool]:
        """Run ``compute`` (returns the stored plan id) once per key: ``(plan id, replayed)``.

        The key is claimed in the database before any work (IdempotencyConflict at once for a different
        body). A request finding its key claimed by a computation in progress waits for it; if that
        computation fails with one of ``shared`` (a deterministic rejection) the waiter gets the same error,
        otherwise (timeout, a client that left) the waiter claims the key and computes itself.
        """
        while True:
            with self._lock:
                rec = self.storage.claim_key(scope, key, body_hash, "plan", plan_id)  # may raise the conflict
                if rec is None or rec.resource_id == plan_id:
                    claim = self._claims[(scope, key)] = _Claim()
                    owner = True
                elif self.storage.get_plan(rec.resource_id) is not None:
                    return rec.resource_id, True
                elif (scope, key) in self._claims:
                    claim = self._claims[(scope, key)]
                    owner = False
                else:  # a claim left by a crash: nobody computes it, take it over
                    self.storage.reassign_key(scope, key, rec.resource_id, plan_id)
                    claim = self._claims[(scope, key)] = _Claim()
                    owner = True
            if not owner:
                while not claim.done.wait(timeout=POLL_S):
                    if self._must_stop():
                        raise WorkLost("the server is shutting down; retry shortly", self.retry_after_s)
                if claim.error is not None and isinstance(claim.error, shared):
                    raise claim.error
                continue  # stored (replay on the next turn) or released (claim it)
            try:
                stored = compute()
            except BaseException as exc:
                with self._lock:
                    try:
                        self.storage.release_key(scope, key, plan_id)
                    except (StorageError, sqlite3.Error):
                        pass
                    claim.error = exc
                    self._claims.pop((scope, key), None)
                    claim.done.set()
                raise
            with self._lock:
                self._claims.pop((scope, key), None)
                claim.done.set()
            return stored, stored != plan_id

    # --- run ---------------------------------------------------------------------------------------
    def run(self, execute: Callable[..., dict[str, Any]], args: tuple[Any, ...], timeout_s: float,
            gone: threading.Event | None = None) -> dict[str, Any]:
        """Plan on the engine and wait; the computation is stopped on timeout, client gone or shutdown."""
        if gone is not None and gone.is_set():  # left during admission: the plan is not sent (a task cancelled
            raise ClientGone("the client closed the connection; the plan was not started")  # as it starts may run)
        key = f"plan-{uuid.uuid4().hex}"
        engine = self.runner.engine
        fut = engine.submit(run_plan, key, execute, *args, key=key, priority=PLAN_PRIORITY)
        deadline = time.monotonic() + timeout_s
        finished = threading.Event()
        fut.add_done_callback(lambda _: finished.set())
        try:
            while True:  # (Future.result(timeout=...) can fail inside distributed's sync on a timeout race)
                if finished.wait(timeout=POLL_S) or fut.done():
                    result: dict[str, Any] = fut.result()
                    return result
                if gone is not None and gone.is_set():
                    engine.stop_task(fut, key)
                    raise ClientGone("the client closed the connection; the plan was stopped")
                if self._must_stop():
                    engine.stop_task(fut, key)
                    raise WorkLost("the server is shutting down; the plan was stopped, retry shortly",
                                   self.retry_after_s)
                if time.monotonic() > deadline:
                    engine.stop_task(fut, key)
                    raise WorkLost(f"the plan did not finish within {timeout_s:g} s (plan_timeout_s) and was "
                                   "stopped; try a shorter horizon")
        except BaseException as exc:
            if _killed_worker(exc):
                raise WorkLost("the worker processes died on every attempt of this plan; retry",
                               self.retry_after_s) from exc
            if _cancelled(exc):
                raise WorkLost("the plan was cancelled (a worker restart or shutdown); retry",
                               self.retry_after_s) from exc
            raise
        finally:
            engine.where.pop(key, None)


# --------------------------------------------------------------------------------------------------
# admission checks (in their own processes: the server's GIL stays with health, reads and I/O)
# --------------------------------------------------------------------------------------------------
ADMISSION_NICE = 5  # admission processes: behind the event loop (nice 0), ahead of the workers (nice +10)
ADMISSION_CACHE = 1024  # verdicts kept (request JSON + span -> None or the InputError message)
ADMISSION_WARM = ("numpy", "scipy.integrate", "models.truth", "models.mean_elements", "analytics.case")


def _exit_with_parent(parent: int) -> None:
    """An admission process ends when the server does (a SIGKILLed server leaves no admission process)."""
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(0)


def _admission_init(server_pid: int) -> None:
    """Admission process start-up: a watch on the server (its pid given: it may be gone by now), lower
    priority, the heavy imports."""
    threading.Thread(target=_exit_with_parent, args=(server_pid,), name="parent-watch", daemon=True).start()
    try:
        os.nice(ADMISSION_NICE)
    except OSError:  # pragma: no cover - not allowed: the default priority
        pass
    for name in ADMISSION_WARM:
        try:
            importlib.import_module(name)
        except ImportError:  # pragma: no cover - a missing optional module only costs the warm-up
            pass


def check_case(spec_type: type[Any], spec_json: str, span_days: float) -> str | None:
    """The checks the worker would make on the case, in an admission process: ``None`` if the case can be
    built (profile data cover ``span_days``, initial state near the reference node...), else the
    InputError message (the exception itself is not sent back: its message is all the 422 needs)."""
    from analytics.case import build_case, build_profile
    from analytics.schema import PresetProfile

    spec = spec_type.model_validate_json(spec_json)
    try:
        build_case(spec, with_profile=False)
        if not isinstance(spec.solar_profile, PresetProfile):  # data that may end before the span does
            build_profile(spec, span_days)
    except InputError as exc:
        return str(exc)
    return None


class Admission:
    """A pool of ``processes`` admission processes (created at start, warmed up in the background)."""

    def __init__(self, processes: int) -> None:
        self.processes = max(1, int(processes))
        self._lock = threading.Lock()
        self._verdicts: OrderedDict[tuple[str, str, float], str | None] = OrderedDict()
        self._pool: ProcessPoolExecutor | None = None
        self._closed = False
        self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        pool = ProcessPoolExecutor(max_workers=self.processes, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_admission_init, initargs=(os.getpid(),))
        for _ in range(self.processes):  # start the processes now (imports), not at the first request
            pool.submit(os.getpid)
        self._pool = pool
        return pool

    def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` in an admission process (module-level ``fn``); a pool broken by a dead process is
        replaced and the call made once more."""
        for attempt in (0, 1):
            with self._lock:
                if self._closed:
                    raise WorkLost("the server is shutting down; retry shortly")
                pool = self._pool if self._pool is not None else self._new_pool()
            try:
                return pool.submit(fn, *args).result()
            except BrokenProcessPool:
                with self._lock:
                    if self._pool is pool:
                        self._pool = None
                pool.shutdown(wait=False, cancel_futures=True)
                if attempt:
                    raise WorkLost("the admission process died twice on this request; retry") from None
        raise AssertionError("unreachable")  # pragma: no cover

    def check(self, spec: Any, span_days: float) -> None:
        """InputError (the message the worker would raise) if the case of ``spec`` cannot be built."""
        key = (f"{type(spec).__module__}.{type(spec).__qualname__}", spec.model_dump_json(), float(span_days))
        with self._lock:
            hit = key in self._verdicts
            verdict = self._verdicts.get(key)
            if hit:
                self._verdicts.move_to_end(key)
        if not hit:
            verdict = self.run(check_case, type(spec), key[1], float(span_days))
            with self._lock:
                self._verdicts[key] = verdict
                while len(self._verdicts) > ADMISSION_CACHE:
                    self._verdicts.popitem(last=False)
        if verdict is not None:
            raise InputError(verdict)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)  # its processes end on their own
