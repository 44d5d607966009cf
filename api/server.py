"""The HTTP service: ``create_app(settings)`` builds the FastAPI app, ``serve(...)`` runs it with uvicorn.

Endpoints (OpenAPI at ``/docs`` and ``/openapi.json``)::

    POST /v1/plans                plan now (in a worker process), store, 201 + the plan
    GET  /v1/plans                stored plans, newest first (limit, offset)
    GET  /v1/plans/{id}           one plan with maneuvers, prediction, verification, provenance
    GET  /v1/plans/{id}/report    self-contained HTML report (drift plot, maneuver table, fuel)
    GET  /v1/plans/{id}/opm       the maneuvers as a CCSDS OPM (KVN text)
    POST /v1/budgets              start a propellant-budget job, 202 + the job
    POST /v1/comparisons          start a strategy comparison job, 202 + the job
    GET  /v1/jobs/{id}            job status, progress, result or error
    GET  /v1/jobs/{id}/fan.png    a Monte Carlo budget's fan chart of cumulative propellant (PNG)
    GET  /v1/jobs/{id}/report     a Monte Carlo budget's HTML report (percentiles, per year, fan chart)
    DELETE /v1/jobs/{id}          cancel a queued or running job (the computation is stopped)
    GET  /healthz                 database, registered strategies and job kinds, limits (never waits)
    GET  /docs                    Swagger UI, its JavaScript and CSS served from ``/docs/assets/`` (no CDN)

Cross-cutting rules: request bodies above ``body_limit_bytes`` get 413 before any parsing (FastAPI
ignores Starlette's limit, so a middleware enforces it) and must arrive within ``body_timeout_s`` (408);
the request head within ``header_timeout_s`` (the connection is closed). With a token configured every
request but ``/healthz`` and the docs needs ``Authorization: Bearer <token>`` (401 without, 403 with a
wrong one; reads also take ``read_token``), declared as the OpenAPI ``bearer`` security scheme. POSTs
take an ``Idempotency-Key``; a full queue is 429 with ``Retry-After``; a full disk 507; every 4xx/5xx
body is an :class:`~api.schemas.ErrorResponse`, 422s listing field, value and allowed range (an unknown field
first, with the closest known name; long inputs described, not echoed); a body not sent as JSON is 415 naming
``Content-Type``. HEAD is answered on every GET route, OPTIONS with the path's ``Allow`` list. Handlers hold no
logic: they call :class:`api.service.PlanService`. Plans wait for their computation in their own thread pool, so health
and reads never queue behind them; their admission checks (case and profile, ~40 ms of CPU each) run in admission
processes (``api.jobs.Admission``), so a burst of plans does not hold this process's GIL either (benchmarks/load.py
``--engine``: ``/healthz`` p99 under an 80-plan burst); a plan whose client disconnects is stopped. The ASGI
middlewares (body limit, OPTIONS/HEAD) are in api/middleware.py.
"""

from __future__ import annotations

import argparse
import gc
import hmac
import json
import logging
import signal
import sys
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, PlainTextResponse
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from analytics.plan_path import Registry
from api.jobs import EngineError
from api.middleware import DOCS_ASSETS, BodyLimitMiddleware, MethodsMiddleware, allowed_methods
from api.schemas import (
    BudgetRequest,
    ComparisonRequest,
    ErrorItem,
    ErrorResponse,
    HealthResponse,
    JobResponse,
    PlanPage,
    PlanRequest,
    PlanResponse,
    error_items,
    explain,
    value_text,
)
from api.service import PlanService, ServiceError
from api.settings import Settings
from api.storage import Storage, StorageError, StorageWriteError

log = logging.getLogger("trackkeeper.server")
SWITCH_INTERVAL_S = 0.001  # s: the event loop (health, reads) gets the GIL back sooner from request threads

_BODY_MODELS: dict[str, type[BaseModel]] = {
    "/v1/plans": PlanRequest, "/v1/budgets": BudgetRequest, "/v1/comparisons": ComparisonRequest,
}


# --------------------------------------------------------------------------------------------------
# error bodies
# --------------------------------------------------------------------------------------------------
def _error_json(status: int, error: str, message: str, detail: list[ErrorItem] | None = None,
                headers: dict[str, str] | None = None) -> JSONResponse:
    body = ErrorResponse(error=error, message=message, detail=detail or [])
    return JSONResponse(status_code=status, content=body.model_dump(mode="json"), headers=headers)



_BODY_ALLOWED = "a UTF-8 encoded JSON document (RFC 8259)"


def _validation_items(request: Request, exc: RequestValidationError) -> list[ErrorItem]:
    return error_items(exc.errors(), _BODY_MODELS.get(request.url.path))


_JSON_MEDIA = "application/json"


def _unsupported_media(request: Request, exc: RequestValidationError) -> Response | None:
    """415 naming Content-Type when a body arrived that FastAPI did not read as JSON (it reads a body as JSON only
    under ``application/json`` or ``*/*+json``; without a Content-Type, or with another, the model sees bytes and
    would answer "Input should be a valid dictionary" without saying why)."""
    if request.url.path not in _BODY_MODELS or not isinstance(exc.body, bytes | bytearray) or not exc.body:
        return None
    given = request.headers.get("content-type")
    shown = "missing" if not given else json.dumps(given[:100])
    item = ErrorItem(field="Content-Type", loc=["header", "Content-Type"], value=None if not given else given[:100],
                     allowed=_JSON_MEDIA, type="unsupported_media_type",
                     message=f"Content-Type = {shown}: the request body is read only as JSON "
                             f"(allowed: {_JSON_MEDIA}; e.g. curl -H 'Content-Type: application/json')")
    return _error_json(415, "unsupported_media_type", item.message, [item])


def _install_error_handlers(app: FastAPI) -> None:
    async def on_validation(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        media = _unsupported_media(request, exc)
        if media is not None:
            return media
        items = _validation_items(request, exc)
        first = items[0].message if items else "invalid request"
        return _error_json(422, "validation_error", first, items)

    async def on_service(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, ServiceError)
        detail = [it.model_copy(update={"message": explain(it.field, it.message,
                                                           None if it.value is None else value_text(it.value),
                                                           it.allowed)})
                  for it in exc.detail]  # the field, the value and the allowed range named in every message
        return _error_json(exc.status_code, exc.code, detail[0].message if detail else exc.message, detail)

    async def on_http(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        if exc.status_code == 400 and request.url.path in _BODY_MODELS:
            # FastAPI's 400 for a body it cannot even decode (e.g. not UTF-8): the same 422 as bad JSON
            item = ErrorItem(field="body", loc=["body"], value=None, allowed=_BODY_ALLOWED, type="body_not_decodable",
                             message=f"body: the request body cannot be decoded ({exc.detail}); "
                                     f"allowed: {_BODY_ALLOWED}")
            return _error_json(422, "validation_error", item.message, [item])
        code = {401: "unauthorized", 403: "forbidden", 404: "not_found", 405: "method_not_allowed",
                413: "payload_too_large", 415: "unsupported_media_type"}.get(exc.status_code, "http_error")
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # every method of the path, not only the first matching route's
            headers["Allow"] = ", ".join(allowed_methods(request.app, request.scope))
        return _error_json(exc.status_code, code, str(exc.detail), headers=headers)

    async def on_engine(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, EngineError)
        headers = None if exc.retry_after_s is None else {"Retry-After": str(max(1, round(exc.retry_after_s)))}
        return _error_json(exc.status_code, exc.code, exc.message, headers=headers)

    async def on_storage(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StorageError)
        log.error("storage refused %s %s: %s", request.method, request.url.path, exc)
        if isinstance(exc, StorageWriteError) and exc.full:
            return _error_json(507, "insufficient_storage", f"the server's disk is full: {exc}")
        return _error_json(503, "storage_unavailable", f"the database cannot be written: {exc}",
                           headers={"Retry-After": "30"})

    async def on_unexpected(request: Request, exc: Exception) -> Response:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return _error_json(500, "internal_error", f"internal error ({type(exc).__name__}); see the server log")

    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(ServiceError, on_service)
    app.add_exception_handler(StarletteHTTPException, on_http)
    app.add_exception_handler(EngineError, on_engine)
    app.add_exception_handler(StorageError, on_storage)
    app.add_exception_handler(Exception, on_unexpected)


# --------------------------------------------------------------------------------------------------
# dependencies
# --------------------------------------------------------------------------------------------------
def get_service(request: Request) -> PlanService:
    svc: PlanService = request.app.state.service
    return svc


_bearer = HTTPBearer(auto_error=False, scheme_name="bearer",
                     description="TRACKKEEPER_TOKEN (every request) or TRACKKEEPER_READ_TOKEN (reads only); "
                                 "required only when the server has a token set")
BearerDep = Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]


def _check_token(request: Request, accepted: list[str], what: str) -> None:
    auth = request.headers.get("authorization")
    if not auth:
        raise StarletteHTTPException(401, f"a bearer token is required for {what} (Authorization: Bearer <token>)",
                                     headers={"WWW-Authenticate": 'Bearer realm="trackkeeper"'})
    scheme, _, cred = auth.partition(" ")
    ok = scheme.lower() == "bearer" and any(hmac.compare_digest(cred.strip().encode(), t.encode()) for t in accepted)
    if not ok:
        raise StarletteHTTPException(403, "the bearer token is not valid for this server",
                                     headers={"WWW-Authenticate": 'Bearer realm="trackkeeper", error="invalid_token"'})


def require_token(request: Request, _cred: BearerDep) -> None:
    """Writes need ``Authorization: Bearer <token>`` when a token is configured (401 missing, 403 wrong)."""
    settings: Settings = request.app.state.settings
    token = settings.token_value()
    if token is not None:
        _check_token(request, [token], "writes")


def require_read_token(request: Request, _cred: BearerDep) -> None:
    """With a token configured, reads need it too (or the read-only ``read_token``)."""
    settings: Settings = request.app.state.settings
    accepted = [t for t in (settings.token_value(), settings.read_token_value()) if t is not None]
    if accepted:
        _check_token(request, accepted, "reads")


ServiceDep = Annotated[PlanService, Depends(get_service)]
IdempotencyKey = Annotated[
    str | None,
    Header(alias="Idempotency-Key", min_length=1, max_length=255, pattern=r"^[\x21-\x7e]+$",
           description="repeat a POST safely: same key + same body returns the stored result"),
]
_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorResponse}, 403: {"model": ErrorResponse}, 408: {"model": ErrorResponse},
    413: {"model": ErrorResponse}, 415: {"model": ErrorResponse}, 422: {"model": ErrorResponse},
    429: {"model": ErrorResponse}, 503: {"model": ErrorResponse}, 507: {"model": ErrorResponse},
}
_READ_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorResponse}, 403: {"model": ErrorResponse}, 404: {"model": ErrorResponse},
    422: {"model": ErrorResponse},
}
_READ = [Depends(require_read_token)]


# --------------------------------------------------------------------------------------------------
# routers
# --------------------------------------------------------------------------------------------------
plans = APIRouter(prefix="/v1/plans", tags=["plans"])
jobs = APIRouter(prefix="/v1", tags=["jobs"])
health = APIRouter(tags=["health"])


def _plan_limiter(request: Request) -> anyio.CapacityLimiter:
    """The plans' own thread pool (reads and health never wait for a thread a plan holds)."""
    limiter: anyio.CapacityLimiter | None = getattr(request.app.state, "plan_limiter", None)
    if limiter is None:  # an app served without its lifespan (tests driving the service themselves)
        settings: Settings = request.app.state.settings
        limiter = request.app.state.plan_limiter = anyio.CapacityLimiter(settings.max_queued_jobs + 8)
    return limiter


@plans.post("", status_code=201, response_model=PlanResponse, responses=_ERRORS,
            dependencies=[Depends(require_token)], summary="Plan ground-track maintenance and store the plan")
async def create_plan(request: Request, body: PlanRequest, svc: ServiceDep,
                      idempotency_key: IdempotencyKey = None) -> Response:
    gone = threading.Event()
    outcome: list[Any] = []

    async def watch_disconnect() -> None:
        while True:
            msg = await request.receive()
            if msg["type"] == "http.disconnect":
                gone.set()
                return

    def plan_json() -> tuple[bytes, str, bool]:  # serialised in the thread: a large plan never holds the loop
        plan, replayed = svc.create_plan(body, idempotency_key, gone)
        return plan.model_dump_json().encode(), plan.links.self, replayed

    async with anyio.create_task_group() as tg:
        tg.start_soon(watch_disconnect)
        try:
            outcome.append(await anyio.to_thread.run_sync(plan_json, limiter=_plan_limiter(request)))
        except Exception as exc:  # re-raised outside the task group (not as an ExceptionGroup)
            outcome.append(exc)
        tg.cancel_scope.cancel()
    if isinstance(outcome[0], Exception):
        raise outcome[0]
    content, location, replayed = outcome[0]
    headers = {"Location": location, **({"Idempotent-Replayed": "true"} if replayed else {})}
    return Response(content, status_code=201, media_type="application/json", headers=headers)


@plans.get("", response_model=PlanPage, responses=_READ_ERRORS, dependencies=_READ,
           summary="Stored plans, newest first")
def list_plans(svc: ServiceDep, limit: Annotated[int, Query(ge=1, le=100)] = 20,
               offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0) -> PlanPage:
    return svc.list_plans(limit, offset)


@plans.get("/{plan_id}", response_model=PlanResponse, responses=_READ_ERRORS, dependencies=_READ,
           summary="One stored plan")
def get_plan(plan_id: str, svc: ServiceDep) -> PlanResponse:
    return svc.get_plan(plan_id)


@plans.get("/{plan_id}/report", response_class=HTMLResponse, responses=_READ_ERRORS, dependencies=_READ,
           summary="Self-contained HTML report of a plan")
def plan_report(plan_id: str, svc: ServiceDep) -> HTMLResponse:
    return HTMLResponse(svc.plan_report(plan_id))


@plans.get("/{plan_id}/opm", response_class=PlainTextResponse, responses=_READ_ERRORS, dependencies=_READ,
           summary="The plan's maneuvers as a CCSDS OPM (KVN, CCSDS 502.0-B-3)")
def plan_opm(plan_id: str, svc: ServiceDep) -> PlainTextResponse:
    return PlainTextResponse(svc.plan_opm(plan_id), media_type="text/plain; charset=utf-8",
                             headers={"Content-Disposition": f'inline; filename="{plan_id}.opm"'})


@jobs.post("/budgets", status_code=202, response_model=JobResponse, responses=_ERRORS,
           dependencies=[Depends(require_token)], summary="Start a propellant-budget job")
def create_budget(body: BudgetRequest, response: Response, svc: ServiceDep,
                  idempotency_key: IdempotencyKey = None) -> JobResponse:
    job, replayed = svc.submit_budget(body, idempotency_key)
    response.headers["Location"] = job.links.self
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return job


@jobs.post("/comparisons", status_code=202, response_model=JobResponse, responses=_ERRORS,
           dependencies=[Depends(require_token)], summary="Start a strategy-comparison job")
def create_comparison(body: ComparisonRequest, response: Response, svc: ServiceDep,
                      idempotency_key: IdempotencyKey = None) -> JobResponse:
    job, replayed = svc.submit_comparison(body, idempotency_key)
    response.headers["Location"] = job.links.self
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return job


@jobs.get("/jobs/{job_id}", response_model=JobResponse, responses=_READ_ERRORS, dependencies=_READ,
          summary="Job status and result")
def get_job(job_id: str, svc: ServiceDep) -> JobResponse:
    return svc.get_job(job_id)


@jobs.get("/jobs/{job_id}/fan.png", response_class=Response, responses=_READ_ERRORS, dependencies=_READ,
          summary="Fan chart (PNG) of a Monte Carlo budget's cumulative propellant")
def budget_fan(job_id: str, svc: ServiceDep) -> Response:
    return Response(svc.budget_fan_png(job_id), media_type="image/png")


@jobs.get("/jobs/{job_id}/report", response_class=HTMLResponse, responses=_READ_ERRORS, dependencies=_READ,
          summary="Self-contained HTML report of a Monte Carlo budget")
def budget_report(job_id: str, svc: ServiceDep) -> HTMLResponse:
    return HTMLResponse(svc.budget_report(job_id))


@jobs.delete("/jobs/{job_id}", response_model=JobResponse,
             responses={**_ERRORS, 404: {"model": ErrorResponse}, 409: {"model": ErrorResponse}},
             dependencies=[Depends(require_token)], summary="Cancel a queued or running job")
def cancel_job(job_id: str, svc: ServiceDep) -> JobResponse:
    return svc.cancel_job(job_id)


@health.get("/healthz", response_model=HealthResponse, summary="Liveness, registered strategies, limits")
async def healthz(svc: ServiceDep) -> HealthResponse:
    return svc.health()  # on the event loop (one SQLite read): never queued behind plans or reads


# --------------------------------------------------------------------------------------------------
# API docs: Swagger UI from a pinned package, not from a CDN (the page must work without internet)
# --------------------------------------------------------------------------------------------------
# the files /docs needs, with their media types (nothing else of the package's directory is served)
_DOCS_FILES = {"swagger-ui-bundle.js": "text/javascript; charset=utf-8", "swagger-ui.css": "text/css; charset=utf-8",
               "favicon-32x32.png": "image/png"}


def _swagger_ui_dir() -> Path:
    """Swagger UI's distribution as shipped by the ``swagger-ui-bundle-v2`` package (pinned in requirements.lock;
    Swagger UI 5 reads the OpenAPI 3.1 document FastAPI writes, which Swagger UI 4 cannot)."""
    from swagger_ui_bundle import swagger_ui_path

    return Path(str(swagger_ui_path))


def _install_docs(app: FastAPI) -> None:
    """``/docs`` as FastAPI's "self-hosting JavaScript and CSS for docs" recipe, the assets from the package
    (no ReDoc: it would load from a CDN). The docs and their assets need no token."""
    root = _swagger_ui_dir()
    openapi_url = app.openapi_url or "/openapi.json"
    redirect = "/docs/oauth2-redirect"

    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=openapi_url, title=f"{app.title} - Swagger UI",
                                   oauth2_redirect_url=redirect,
                                   swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
                                   swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png")

    async def oauth2_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    async def asset(name: str) -> FileResponse:
        media = _DOCS_FILES.get(name)
        if media is None:
            raise StarletteHTTPException(404, f"no docs asset {name!r}; served: {', '.join(sorted(_DOCS_FILES))}")
        return FileResponse(root / name, media_type=media, headers={"Cache-Control": "public, max-age=86400"})

    app.add_api_route("/docs", docs, methods=["GET"], include_in_schema=False)
    app.add_api_route(redirect, oauth2_redirect, methods=["GET"], include_in_schema=False)
    app.add_api_route(DOCS_ASSETS + "/{name}", asset, methods=["GET"], include_in_schema=False)


# --------------------------------------------------------------------------------------------------
# app factory and runner
# --------------------------------------------------------------------------------------------------
def _security_as_configured(app: FastAPI, token_set: bool) -> None:
    """The OpenAPI document describes this server: operations list the bearer requirement only when a token
    is configured (the scheme itself stays declared, so a client knows what a token would be)."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = build()
        if not token_set:
            for item in schema.get("paths", {}).values():
                for op in item.values():
                    op.pop("security", None)
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def _json_error_bodies(app: FastAPI) -> None:
    """Error answers are JSON everywhere, also on the HTML/text routes (report, OPM): FastAPI documents an
    extra response under the route's own media type, so the schema would promise ``text/html`` 404s."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = build()
        for item in schema.get("paths", {}).values():
            for op in item.values():
                for code, resp in op.get("responses", {}).items():
                    content = resp.get("content", {}) if str(code)[:1] in ("4", "5") else {}
                    for media in [m for m in content if m != "application/json"]:
                        if str(content[media].get("schema", {}).get("$ref", "")).endswith("/ErrorResponse"):
                            content["application/json"] = content.pop(media)
        return schema

    app.openapi = openapi  # type: ignore[method-assign]


def create_app(settings: Settings | None = None, registry: Registry | None = None) -> FastAPI:
    """The trackkeeper API over ``settings.data_dir`` (worker pool and database opened at start-up)."""
    cfg = settings or Settings()
    service = PlanService(cfg, registry)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        app.state.plan_limiter = anyio.CapacityLimiter(cfg.max_queued_jobs + 8)
        await anyio.to_thread.run_sync(service.start)
        gc.freeze()  # the start-up's objects (imports, registry, engine) out of the collector's way: shorter pauses
        restore = _drain_on_signals(service)
        try:
            yield
        finally:
            restore()
            await anyio.to_thread.run_sync(service.stop)

    app = FastAPI(
        title="trackkeeper", version="1",
        summary="Ground-track maintenance planning for phased sun-synchronous satellites",
        description=(
            "Plans when to burn and how much to change the semi-major axis and eccentricity to keep a "
            "repeat ground track inside its dead-band, on a predicted solar profile. Every number is in SI "
            "with the unit in its name; every 4xx/5xx answers with an ErrorResponse naming the field, the "
            "value and the allowed range. Limits: " + json.dumps(cfg.limits())
        ),
        lifespan=lifespan, docs_url=None, redoc_url=None,
    )
    _install_docs(app)
    app.state.settings = cfg
    app.state.service = service
    _install_error_handlers(app)
    app.include_router(plans)
    app.include_router(jobs)
    app.include_router(health)
    app.add_middleware(BodyLimitMiddleware, limit=cfg.body_limit_bytes, timeout_s=cfg.body_timeout_s)
    app.add_middleware(MethodsMiddleware, api=app)
    _json_error_bodies(app)
    _security_as_configured(app, cfg.token is not None or cfg.read_token is not None)
    return app


def _drain_on_signals(service: PlanService) -> Callable[[], None]:
    """On SIGTERM/SIGINT (main thread only): the service starts draining, then uvicorn's handler runs."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    previous: dict[int, Any] = {}

    def handler(sig: int, frame: Any) -> None:
        service.begin_drain()
        prev = previous.get(sig)
        if callable(prev):
            prev(sig, frame)

    for sig in (signal.SIGTERM, signal.SIGINT):
        previous[sig] = signal.signal(sig, handler)

    def restore() -> None:
        for sig, prev in previous.items():
            if signal.getsignal(sig) is handler:
                signal.signal(sig, prev)

    return restore


def _check_storage(cfg: Settings) -> None:
    """The data directory usable before anything starts: otherwise one line naming the path, exit 2."""
    try:
        Storage(cfg.data_dir).close()
    except StorageError as exc:
        print(f"trackkeeper: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def app_from_env() -> FastAPI:
    """Factory for ``uvicorn --factory api.server:app_from_env`` (settings from TRACKKEEPER_* variables).
    Prefer ``python -m api.server``: it also sets the header/body/keep-alive timeouts."""
    cfg = Settings()
    _check_storage(cfg)
    return create_app(cfg)


def _timed_h11() -> type:
    """uvicorn's h11 protocol with a deadline for the request head (uvicorn has none: a client sending a
    partial request would hold the connection for ever)."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class TimedH11Protocol(H11Protocol):
        header_timeout_s = 10.0

        _head_timer: Any = None

        def _arm(self) -> None:
            self._head_cycle = self.cycle
            self._head_timer = self.loop.call_later(self.header_timeout_s, self._head_expired)

        def _disarm(self) -> None:
            timer = getattr(self, "_head_timer", None)
            if timer is not None:
                timer.cancel()
                self._head_timer = None

        def _head_expired(self) -> None:
            self._head_timer = None
            if self.cycle is self._head_cycle and not self.transport.is_closing():
                self.transport.close()  # the head did not arrive in time

        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            self._arm()

        def handle_events(self) -> None:
            super().handle_events()
            if getattr(self, "_head_timer", None) is not None and self.cycle is not self._head_cycle:
                self._disarm()

        def on_response_complete(self) -> None:
            self._disarm()
            self._arm()
            super().on_response_complete()

        def connection_lost(self, exc: Exception | None) -> None:
            self._disarm()
            super().connection_lost(exc)

    return TimedH11Protocol


def uvicorn_config(cfg: Settings, app: Any) -> Any:
    """The uvicorn configuration of a served app: loopback default, one process, the service's timeouts."""
    import uvicorn

    proto = _timed_h11()
    proto.header_timeout_s = cfg.header_timeout_s  # type: ignore[attr-defined]
    return uvicorn.Config(app, host=cfg.host, port=cfg.port, log_level="info", workers=1, http=proto,
                          timeout_keep_alive=cfg.keep_alive_s, h11_max_incomplete_event_size=64 * 1024,
                          timeout_graceful_shutdown=int(cfg.shutdown_grace_s) + 5, limit_concurrency=2000)


def serve(host: str = "127.0.0.1", port: int = 8000, data_dir: str | Path | None = None,
          settings: Settings | None = None) -> None:
    """Run the service with uvicorn (one process; plans and jobs on the Dask engine). Loopback by default."""
    import uvicorn

    overrides: dict[str, Any] = {"host": host, "port": port}
    if data_dir is not None:
        overrides["data_dir"] = Path(data_dir)
    cfg = settings.model_copy(update=overrides) if settings is not None else Settings(**overrides)
    _check_storage(cfg)
    config = uvicorn_config(cfg, create_app(cfg))
    try:
        sock = config.bind_socket()  # bound before the start-up, where the engine takes ports of its own
    except SystemExit:
        print(f"trackkeeper: cannot listen on {cfg.host}:{cfg.port} (in use or not allowed)", file=sys.stderr)
        raise SystemExit(2) from None
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    uvicorn.Server(config).run(sockets=[sock])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m api.server", description="Run the trackkeeper HTTP API.")
    parser.add_argument("--host", default=None, help="bind address (default TRACKKEEPER_HOST or 127.0.0.1)")
    parser.add_argument("--port", type=int, default=None, help="port (default TRACKKEEPER_PORT or 8000)")
    parser.add_argument("--data-dir", default=None, help="directory of the SQLite database")
    args = parser.parse_args(argv)
    cfg = Settings()
    serve(args.host or cfg.host, args.port or cfg.port, args.data_dir, settings=cfg)


if __name__ == "__main__":
    main()
