"""The service layer: everything the route handlers do, and the registries other layers fill.

Route handlers in ``api/server.py`` only translate HTTP to calls of :class:`PlanService` and back.

Registries (no mutable globals: one :class:`Registry` per app, built by ``analytics.registry.default_registry``)
------------------------------------------------------------------------------------------------
* **Strategies** ``(PlanRequest) -> PlanOutcome``: ``kuga``, ``nlp``, ``milp``, ``galski`` and ``constant`` from
  ``analytics/strategies.py`` (the registry and the plan path live in ``analytics/plan_path.py``). A
  registry may lack some (a request naming one that is not registered gets 422 "strategy X is not
  available in this build"); the registration points::

      registry.register_strategy("nlp", fn)       # adapter over planner.nlp.plan_optimal -> Plan
      registry.register_strategy("milp", fn)      # convex / mixed-integer planner
      registry.register_strategy("galski", fn)    # planner/galski.py variable-amplitude law
      registry.register_strategy("constant", fn)  # constant-amplitude law

  An adapter builds the case with ``analytics.case.build_case`` (satellite, reference, profile,
  initial mean state, reference track), calls its planner and returns ``PlanOutcome(plan, scenario)``;
  propellant, burn epochs, the fuel-budget check, provenance and the response are done by the plan path
  (``analytics.plan_result``), the same for every strategy.
* **Verifier** ``(PlanRequest, PlanOutcome) -> VerificationOut``: the closed-loop check of a plan
  (``registry.set_verifier(fn)``, e.g. over analytics.closed_loop.simulate). Without one, a plan's
  ``verification.status`` is ``not-available`` -- it is never faked.
* **Job kinds** ``(inputs: dict, ctx: JobContext) -> dict``: built in ``budget`` and ``comparison``
  (``analytics/jobs.py``, plan-level); analytics may replace ``comparison`` with a
  closed-loop one or add kinds (``registry.register_job_kind(name, fn, replace=True)``).
* **Plugins**: ``Settings.plugins`` lists modules whose ``register(registry)`` is called at start-up.

Every registered callable must be a module-level function: it is sent to the worker processes by
reference (module and name), so the worker imports its module itself.
"""

from __future__ import annotations

import atexit
import logging
import math
import threading
import uuid
from collections.abc import Callable, Sequence
from datetime import datetime
from typing import Any

from pydantic import BaseModel

from analytics.outcome import JobContext, JobFn, StrategyFn
from analytics.plan_path import Registry, execute_plan, run_strategy
from analytics.plan_result import API_VERSION, request_hash
from analytics.registry import default_registry
from api.jobs import Admission, Conflict, JobRunner, PlanGate, QueueFull, WorkLost, check_case
from api.schemas import (
    DAYS_PER_YEAR,
    MIN_HORIZON_DAYS,
    STRATEGY_NAMES,
    BudgetRequest,
    ComparisonRequest,
    ErrorItem,
    HealthResponse,
    JobError,
    JobResponse,
    Links,
    PlanListItem,
    PlanPage,
    PlanRequest,
    PlanResponse,
    PlanResult,
    field_of_message,
)
from api.settings import Settings
from api.storage import ActiveLimit, IdempotencyConflict, JobRow, PlanRow, Storage, utc_now
from models.errors import InputError

log = logging.getLogger("trackkeeper.service")



# ==================================================================================================
# errors the server maps to HTTP
# ==================================================================================================
class ServiceError(Exception):
    status_code = 500
    code = "error"

    def __init__(self, message: str, detail: Sequence[ErrorItem] = ()) -> None:
        super().__init__(message)
        self.message = message
        self.detail = list(detail)


class NotFound(ServiceError):
    status_code = 404
    code = "not_found"


class Rejected(ServiceError):
    """422: the request cannot be served as given (field, value and allowed range in ``detail``)."""

    status_code = 422
    code = "validation_error"


class Unavailable(ServiceError):
    status_code = 503
    code = "unavailable"


def _rejected(field: str, loc: Sequence[str | int], value: Any, allowed: Any, message: str, kind: str) -> Rejected:
    return Rejected(message, [ErrorItem(field=field, loc=list(loc), value=value, allowed=allowed, message=message,
                                        type=kind)])


def input_error_rejection(exc: InputError, loc_prefix: Sequence[str | int] = ("body",)) -> Rejected:
    msg = str(exc)
    fld = field_of_message(msg)
    return _rejected(fld, [*loc_prefix, *fld.split(".")] if fld else list(loc_prefix), None, None, msg, "input_error")


# ==================================================================================================
# the service (server side)
# ==================================================================================================
def _plan_links(plan_id: str) -> Links:
    base = f"/v1/plans/{plan_id}"
    return Links(self=base, report=f"{base}/report", opm=f"{base}/opm")


def _plan_response(row: PlanRow) -> PlanResponse:
    return PlanResponse.model_validate({**row.result, "id": row.id, "created": row.created, "request": row.inputs,
                                        "links": _plan_links(row.id).model_dump()})


def _job_response(row: JobRow) -> JobResponse:
    return JobResponse(
        id=row.id, kind=row.kind, status=row.status, progress=row.progress,  # type: ignore[arg-type]
        message=row.message, created=datetime.fromisoformat(row.created),
        started=None if row.started is None else datetime.fromisoformat(row.started),
        finished=None if row.finished is None else datetime.fromisoformat(row.finished), attempts=row.attempts,
        result=row.result, error=None if row.error is None else JobError.model_validate(row.error),
        links=Links(self=f"/v1/jobs/{row.id}"),
    )


class PlanService:
    """Plans, jobs and health over one data directory. ``start()`` before use, ``stop()`` after."""

    def __init__(self, settings: Settings, registry: Registry | None = None) -> None:
        self.settings = settings
        self.registry = registry or default_registry()
        self.registry.load_plugins(settings.plugins)
        self._storage: Storage | None = None
        self._runner: JobRunner | None = None
        self._gate: PlanGate | None = None
        self._admission: Admission | None = None  # the case checks, in admission processes (api/jobs.py)
        self.recovered: dict[str, int] = {"interrupted": 0, "requeued": 0}

    # --- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Open the database (recovery after a crash), start the engine; queued jobs run again."""
        storage = Storage(self.settings.data_dir)
        before = len(storage.jobs_with_status("running"))
        queued = storage.recover()
        self.recovered = {"interrupted": before, "requeued": len(queued)}
        if before or queued:
            log.warning("start-up recovery: %d interrupted job(s) marked, %d queued job(s) submitted again",
                        before, len(queued))
        try:
            runner = JobRunner(storage, workers=self.settings.workers, scheduler=self.settings.scheduler,
                               task_retries=self.settings.task_retries, job_slots=self.settings.job_slots,
                               resolve=self._resolve)
        except BaseException:
            storage.close()
            raise
        self._storage = storage
        self._runner = runner
        self._gate = PlanGate(runner, storage, self.settings.max_queued_jobs, self.settings.retry_after_s)
        self._admission = Admission(self.settings.admission_processes)
        runner.wake()
        atexit.register(self._hand_back_at_exit)

    def begin_drain(self) -> None:
        """Graceful shutdown has begun (SIGTERM): refuse new work (503), let work in flight finish within
        ``shutdown_grace_s``; queued jobs stay queued for the next start."""
        if self._gate is not None:
            self._gate.drain(self.settings.shutdown_grace_s)
        if self._runner is not None:
            self._runner.drain()

    def stop(self) -> None:
        """Stop: running jobs get what is left of the grace period, then are handed back (``queued``)."""
        grace = self.settings.shutdown_grace_s
        if self._gate is not None:
            grace = self._gate.grace_left(grace)
            self._gate.stopping.set()
        if self._admission is not None:
            self._admission.close()
            self._admission = None
        if self._runner is not None:
            handed = self._runner.shutdown(grace)
            if handed:
                log.warning("stop: %d running job(s) handed back, queued for the next start", len(handed))
            self._runner = None
        if self._storage is not None:
            self._storage.requeue_running("handed back at a server stop; runs again at the next start")
            self._storage.close()
            self._storage = None
        atexit.unregister(self._hand_back_at_exit)

    def _hand_back_at_exit(self) -> None:
        """A forced exit (a second signal skips the lifespan shutdown): never leave ``running`` rows."""
        if self._storage is not None:
            try:
                self._storage.requeue_running("handed back at a forced server exit; runs again at the next start")
                self._storage.close()
            except Exception:  # pragma: no cover - best effort at interpreter exit
                pass

    def _resolve(self, row: JobRow) -> tuple[JobFn, dict[str, Any]] | None:
        jk = self.registry.job_kinds.get(row.kind)
        if jk is None:
            return None
        return jk.fn, {"strategies": dict(self.registry.strategies), "verifier": self.registry.verifier}

    @property
    def storage(self) -> Storage:
        if self._storage is None:
            raise Unavailable("the service is not started")
        return self._storage

    @property
    def runner(self) -> JobRunner:
        if self._runner is None:
            raise Unavailable("the service is not started")
        return self._runner

    @property
    def gate(self) -> PlanGate:
        if self._gate is None:
            raise Unavailable("the service is not started")
        return self._gate

    # --- checks ------------------------------------------------------------------------------------
    def _strategy(self, name: str, loc: Sequence[str | int]) -> StrategyFn:
        fn = self.registry.strategies.get(name)
        if fn is None:
            avail = sorted(self.registry.strategies)
            raise _rejected(".".join(str(p) for p in loc[1:]), loc, name, avail,
                            f"strategy {name} is not available in this build (available: {', '.join(avail)})",
                            "strategy_unavailable")
        return fn

    def _check_plan_limits(self, req: PlanRequest, loc: Sequence[str | int]) -> None:
        lim = self.settings.max_horizon_days
        if req.horizon_days > lim:
            where = [*loc, "horizon_days"]
            raise _rejected(".".join(str(p) for p in where[1:]), where, req.horizon_days, f"(0, {lim:g}] days",
                            f"horizon_days = {req.horizon_days:g} days is beyond this server's limit {lim:g} days",
                            "limit_exceeded")

    # --- plans -------------------------------------------------------------------------------------
    def create_plan(self, req: PlanRequest, idempotency_key: str | None,
                    gone: threading.Event | None = None) -> tuple[PlanResponse, bool]:
        """Plan (on the engine), store and return ``(plan, replayed)``; nothing is stored if rejected.

        Admission before work: limits, strategy, a plan slot (429 beyond ``max_queued_jobs``) and the
        Idempotency-Key claim (422 at once for a different body; a request with the key of a plan in
        progress waits for that one). The computation is stopped on ``plan_timeout_s`` (503) or when
        ``gone`` is set (the client disconnected)."""
        self._check_plan_limits(req, ["body"])
        fn = self._strategy(req.strategy, ["body", "strategy"])
        h = request_hash(req)
        gate = self.gate
        plan_id = f"pln_{uuid.uuid4().hex}"

        def compute() -> str:
            try:
                raw = gate.run(execute_plan, (fn, self.registry.verifier, req.model_dump_json()),
                               self.settings.plan_timeout_s, gone)
            except InputError as exc:
                raise input_error_rejection(exc) from exc
            result = PlanResult.model_validate(raw)
            return self.storage.insert_plan(plan_id, utc_now(), req.strategy, result.status,
                                            req.model_dump(mode="json"), result.model_dump(mode="json"),
                                            result.provenance, h, idempotency_key)

        if idempotency_key is not None:  # a stored plan is replayed without taking a slot
            try:
                rec = self.storage.idempotency_lookup("plans", idempotency_key)
            except IdempotencyConflict as exc:  # pragma: no cover - lookup never raises it
                raise self._conflict(exc) from exc
            if rec is not None:
                if rec.body_hash != h:
                    raise self._conflict(IdempotencyConflict(idempotency_key, rec.resource_id))
                if self.storage.get_plan(rec.resource_id) is not None:
                    return self.get_plan(rec.resource_id), True
        gate.admit()  # a slot first (429 at once when full), then the case checks that cost
        try:
            self._admit(req, req.horizon_days, ["body"])
            if idempotency_key is None:
                stored, replayed = compute(), False
            else:
                stored, replayed = gate.once("plans", idempotency_key, h, plan_id, compute, (Rejected,))
        except IdempotencyConflict as exc:
            raise self._conflict(exc) from exc
        finally:
            gate.release()
        return self.get_plan(stored), replayed

    def _replay(self, scope: str, key: str, body_hash: str) -> str | None:
        rec = self.storage.idempotency_lookup(scope, key)
        if rec is None:
            return None
        if rec.body_hash != body_hash:
            raise self._conflict(IdempotencyConflict(key, rec.resource_id))
        return rec.resource_id

    @staticmethod
    def _conflict(exc: IdempotencyConflict) -> Rejected:
        return _rejected("Idempotency-Key", ["header", "Idempotency-Key"], exc.key, "a new key for a different body",
                         f"Idempotency-Key {exc.key!r} was already used with a different request body "
                         f"(resource {exc.resource_id})", "idempotency_key_reused")

    def get_plan(self, plan_id: str) -> PlanResponse:
        row = self.storage.get_plan(plan_id)
        if row is None:
            raise NotFound(f"plan {plan_id} not found")
        return _plan_response(row)

    def list_plans(self, limit: int, offset: int) -> PlanPage:
        rows, total = self.storage.list_plans(limit, offset)
        items = [PlanListItem(id=r["id"], created=datetime.fromisoformat(r["created"]), strategy=r["strategy"],
                              status=r["status"], maneuver_count=int(r["maneuver_count"] or 0),
                              propellant_kg=float(r["propellant_kg"] or 0.0),
                              horizon_days=float(r["horizon_days"] or 0.0),
                              links=_plan_links(r["id"])) for r in rows]
        nxt = f"/v1/plans?limit={limit}&offset={offset + limit}" if offset + limit < total else None
        return PlanPage(items=items, total=total, limit=limit, offset=offset, next=nxt)

    def plan_report(self, plan_id: str) -> str:
        from api.report import render_report

        return render_report(self.get_plan(plan_id))

    def plan_opm(self, plan_id: str) -> str:
        from api.opm import plan_to_opm, validate_opm

        text = plan_to_opm(self.get_plan(plan_id))
        problems = validate_opm(text)
        if problems:  # a bug, never a user error
            raise RuntimeError(f"generated OPM does not validate: {'; '.join(problems)}")
        return text

    # --- jobs --------------------------------------------------------------------------------------
    def submit_budget(self, req: BudgetRequest, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        self._check_plan_limits(req.scenario, ["body", "scenario"])
        if req.samples >= 1:  # the Monte Carlo runs the fast model's law, not a registered strategy
            cap = self.settings.max_monte_carlo_samples
            if req.samples > cap:
                raise _rejected("samples", ["body", "samples"], req.samples, f"[0, {cap}]",
                                f"samples = {req.samples} is beyond this server's limit {cap}", "limit_exceeded")
        else:
            self._strategy(req.scenario.strategy, ["body", "scenario", "strategy"])
        lim = self.settings.max_budget_years
        if req.years > lim:
            raise _rejected("years", ["body", "years"], req.years, f"(0, {lim}] years",
                            f"years = {req.years:g} is beyond this server's limit {lim} years", "limit_exceeded")
        periods = math.ceil(req.years * DAYS_PER_YEAR / req.scenario.horizon_days)
        if periods > 1000:
            raise _rejected("scenario.horizon_days", ["body", "scenario", "horizon_days"], req.scenario.horizon_days,
                            f">= {req.years * DAYS_PER_YEAR / 1000:.2f} days",
                            f"{periods} planning periods of horizon_days; at most 1000", "limit_exceeded")
        return self._submit_job("budget", req, idempotency_key)

    def submit_comparison(self, req: ComparisonRequest, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        self._check_plan_limits(req.scenario, ["body", "scenario"])
        for k, name in enumerate(req.strategies):
            self._strategy(name, ["body", "strategies", k])
        return self._submit_job("comparison", req, idempotency_key)

    def _queue_full(self, kind: str, limit: int) -> QueueFull:
        return QueueFull(f"{limit} {kind} jobs are queued or running, the limit of this server "
                         f"(max_queued_jobs = {limit}); retry later or cancel one (DELETE /v1/jobs/{{id}})",
                         self.settings.retry_after_s)

    def _submit_job(self, kind: str, req: BaseModel, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        """Queue a job (202): the key and the row in one transaction, at most ``max_queued_jobs`` per kind."""
        jk = self.registry.job_kinds.get(kind)
        if jk is None:
            raise _rejected("kind", ["path"], kind, sorted(self.registry.job_kinds),
                            f"job kind {kind} is not available in this build", "job_kind_unavailable")
        h = request_hash(req)
        if idempotency_key is not None:
            replay = self._replay(f"jobs:{kind}", idempotency_key, h)
            if replay is not None:
                return self.get_job(replay), True
        limit = self.settings.max_queued_jobs
        if self.storage.active_jobs(kind) >= limit:  # a full queue answers at once, before the case checks
            raise self._queue_full(kind, limit)
        if isinstance(req, BudgetRequest):
            total_days = req.years * DAYS_PER_YEAR
            if not total_days >= MIN_HORIZON_DAYS:
                lo = MIN_HORIZON_DAYS / DAYS_PER_YEAR
                raise _rejected("years", ["body", "years"], req.years, f"[{lo:.3g}, {self.settings.max_budget_years}] "
                                f"years", f"years = {req.years:g} is shorter than one planning step "
                                f"({MIN_HORIZON_DAYS:g} days = {lo:.3g} years)", "limit_exceeded")
            self._admit(req.scenario, total_days, ["body", "scenario"])
        elif isinstance(req, ComparisonRequest):
            self._admit(req.scenario, req.scenario.horizon_days, ["body", "scenario"])
        if self.gate.draining:
            raise WorkLost("the server is shutting down; retry shortly", self.settings.retry_after_s)
        job_id = f"job_{uuid.uuid4().hex}"
        try:
            stored, created = self.storage.insert_job(job_id, kind, {"request": req.model_dump(mode="json")}, h,
                                                      idempotency_key, max_active=limit)
        except IdempotencyConflict as exc:
            raise self._conflict(exc) from exc
        except ActiveLimit as exc:
            raise self._queue_full(kind, limit) from exc
        if created:
            self.runner.wake()
        return self.get_job(stored), not created

    def _admit(self, spec: PlanRequest, span_days: float, loc: Sequence[str | int]) -> None:
        """The checks the worker would make on the case (profile data cover the span, initial state near
        the reference node...), made here so a bad request is a 422 before any work or stored job. They run
        in an admission process (``api.jobs.Admission``), not in this one: health and reads never wait."""
        try:
            if self._admission is not None:
                self._admission.check(spec, span_days)
            else:  # not started (a service driven in-process): the same check here
                msg = check_case(type(spec), spec.model_dump_json(), span_days)
                if msg is not None:
                    raise InputError(msg)
        except InputError as exc:
            raise input_error_rejection(exc, loc) from exc

    def get_job(self, job_id: str) -> JobResponse:
        row = self.storage.get_job(job_id)
        if row is None:
            raise NotFound(f"job {job_id} not found")
        return _job_response(row)

    def _budget_result(self, job_id: str) -> dict[str, Any]:
        row = self.storage.get_job(job_id)
        if row is None:
            raise NotFound(f"job {job_id} not found")
        res = row.result
        if row.kind != "budget" or not isinstance(res, dict) or res.get("method") != "monte_carlo":
            raise NotFound(f"job {job_id} has no fan chart: it is a {row.kind} job, {row.status}"
                           + ("" if row.kind != "budget" or res is None else ", not a Monte Carlo budget (samples 0)"))
        return res

    def budget_fan_png(self, job_id: str) -> bytes:
        """``GET /v1/jobs/{id}/fan.png``: the fan chart of a finished Monte Carlo budget."""
        from analytics.budget import fan_chart_png

        return fan_chart_png(self._budget_result(job_id))

    def budget_report(self, job_id: str) -> str:
        """``GET /v1/jobs/{id}/report``: the HTML page of a finished Monte Carlo budget."""
        from analytics.budget import budget_report_html

        return budget_report_html(self._budget_result(job_id), title=f"Fuel budget {job_id}")

    def cancel_job(self, job_id: str) -> JobResponse:
        """``DELETE /v1/jobs/{id}``: a queued job never runs, a running one is stopped (its worker restarted)."""
        row = self.storage.get_job(job_id)
        if row is None:
            raise NotFound(f"job {job_id} not found")
        if not self.runner.cancel(job_id):
            done = self.storage.get_job(job_id)
            raise Conflict(f"job {job_id} is already {done.status if done else row.status}; only queued or "
                           "running jobs can be cancelled")
        return self.get_job(job_id)

    # --- health ------------------------------------------------------------------------------------
    def health(self) -> HealthResponse:
        ok = self._storage is not None and self._storage.ping()
        avail = sorted(self.registry.strategies)
        return HealthResponse(
            status="ok" if ok else "degraded", version=API_VERSION, database="ok" if ok else "unavailable",
            strategies_available=avail, strategies_unavailable=[s for s in STRATEGY_NAMES if s not in avail],
            job_kinds=sorted(self.registry.job_kinds),
            verifier=None if self.registry.verifier is None else self.registry.verifier.__qualname__,
            limits=self.settings.limits(), auth_required_for_writes=self.settings.token is not None,
        )


# ==================================================================================================
# in-process use (command line, notebooks): the same request, no server
# ==================================================================================================
def plan_local(req: PlanRequest, registry: Registry | None = None, *,
               max_horizon_days: float | None = None) -> PlanResponse:
    """Plan in this process (no storage, no worker pool): what ``trackkeeper plan`` calls.

    Raises :class:`Rejected` (field, value, allowed range in ``.detail``) for requests the service
    would answer with 422, :class:`models.errors.InputError` never escapes.
    """
    reg = registry or default_registry()
    if max_horizon_days is not None and req.horizon_days > max_horizon_days:
        raise _rejected("horizon_days", ["body", "horizon_days"], req.horizon_days, f"(0, {max_horizon_days:g}] days",
                        f"horizon_days = {req.horizon_days:g} days is beyond the limit {max_horizon_days:g}",
                        "limit_exceeded")
    fn = reg.strategies.get(req.strategy)
    if fn is None:
        avail = sorted(reg.strategies)
        raise _rejected("strategy", ["body", "strategy"], req.strategy, avail,
                        f"strategy {req.strategy} is not available in this build", "strategy_unavailable")
    try:
        result = run_strategy(fn, reg.verifier, req)
    except InputError as exc:
        raise input_error_rejection(exc) from exc
    pid = f"local_{request_hash(req)[:16]}"
    return PlanResponse.model_validate({**result.model_dump(mode="json"), "id": pid, "created": utc_now(),
                                        "request": req.model_dump(mode="json"), "links": _plan_links(pid).model_dump()})


def _noop_progress(fraction: float, message: str = "") -> None:
    return None


def run_job_local(kind: str, req: BudgetRequest | ComparisonRequest,
                  progress: Callable[[float, str], None] | None = None,
                  registry: Registry | None = None) -> dict[str, Any]:
    """Run a job kind in this process (``trackkeeper budget`` / ``compare``): the job's result dict.

    ``progress(fraction, message)`` is called as the job advances (e.g. a rich progress bar).
    :class:`Rejected` for a strategy or job kind this build lacks; ``InputError`` is turned into it too.
    """
    reg = registry or default_registry()
    jk = reg.job_kinds.get(kind)
    if jk is None:
        raise _rejected("kind", ["kind"], kind, sorted(reg.job_kinds),
                        f"job kind {kind} is not available in this build", "job_kind_unavailable")
    names = [req.scenario.strategy] if isinstance(req, BudgetRequest) else list(req.strategies)
    for name in names:
        if name not in reg.strategies:
            raise _rejected("strategy", ["body", "strategy"], name, sorted(reg.strategies),
                            f"strategy {name} is not available in this build", "strategy_unavailable")
    ctx = JobContext(job_id=f"local_{kind}", progress=progress or _noop_progress, strategies=dict(reg.strategies),
                     verifier=reg.verifier)
    try:
        return jk.fn({"request": req.model_dump(mode="json")}, ctx)
    except InputError as exc:
        raise input_error_rejection(exc) from exc
