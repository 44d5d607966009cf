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
    GET  /healthz                 database, registered strategies and job kinds, limits

Cross-cutting rules: request bodies above ``body_limit_bytes`` get 413 before any parsing (FastAPI
ignores Starlette's limit, so a middleware enforces it); with a token configured every write needs
``Authorization: Bearer <token>`` (401 without, 403 with a wrong one); POSTs take an ``Idempotency-Key``;
every 4xx/5xx body is an :class:`~api.schemas.ErrorResponse`, 422s listing field, value and allowed
range. Handlers hold no logic: they call :class:`api.service.PlanService`.
"""

from __future__ import annotations

import argparse
import hmac
import json
import logging
from collections.abc import AsyncIterator, Awaitable, Callable, MutableMapping
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Header, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse
from pydantic import BaseModel
from starlette.exceptions import HTTPException as StarletteHTTPException

from analytics.plan_path import Registry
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

log = logging.getLogger("trackkeeper.server")

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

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


def _install_error_handlers(app: FastAPI) -> None:
    async def on_validation(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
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
                413: "payload_too_large"}.get(exc.status_code, "http_error")
        return _error_json(exc.status_code, code, str(exc.detail), headers=dict(exc.headers or {}))

    async def on_unexpected(request: Request, exc: Exception) -> Response:
        log.exception("unhandled error on %s %s", request.method, request.url.path)
        return _error_json(500, "internal_error", f"internal error ({type(exc).__name__}); see the server log")

    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(ServiceError, on_service)
    app.add_exception_handler(StarletteHTTPException, on_http)
    app.add_exception_handler(Exception, on_unexpected)


# --------------------------------------------------------------------------------------------------
# request body limit (ASGI middleware: FastAPI does not apply Starlette's)
# --------------------------------------------------------------------------------------------------
class BodyLimitMiddleware:
    """413 for a body above ``limit`` bytes, by Content-Length or by counting a streamed body."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = int(limit)

    async def _reject(self, send: Send, status: int, message: str) -> None:
        body = json.dumps({"error": "payload_too_large" if status == 413 else "bad_request", "message": message,
                           "detail": []}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        raw_len = headers.get(b"content-length")
        if raw_len is not None:
            try:
                declared = int(raw_len)
            except ValueError:
                await self._reject(send, 400, "Content-Length is not an integer")
                return
            if declared > self.limit:
                await self._reject(send, 413,
                                   f"request body of {declared} bytes exceeds the limit of {self.limit} bytes")
                return
        chunks: list[Message] = []
        total = 0
        more = True
        while more:
            msg = await receive()
            if msg["type"] != "http.request":
                chunks.append(msg)
                break
            total += len(msg.get("body", b""))
            if total > self.limit:
                await self._reject(send, 413, f"request body exceeds the limit of {self.limit} bytes")
                return
            chunks.append(msg)
            more = bool(msg.get("more_body", False))

        async def replay() -> Message:
            if chunks:
                return chunks.pop(0)
            return await receive()

        await self.app(scope, replay, send)


# --------------------------------------------------------------------------------------------------
# dependencies
# --------------------------------------------------------------------------------------------------
def get_service(request: Request) -> PlanService:
    svc: PlanService = request.app.state.service
    return svc


def require_token(request: Request) -> None:
    """Writes need ``Authorization: Bearer <token>`` when a token is configured (401 missing, 403 wrong)."""
    settings: Settings = request.app.state.settings
    token = settings.token_value()
    if token is None:
        return
    auth = request.headers.get("authorization")
    if not auth:
        raise StarletteHTTPException(401, "a bearer token is required for writes (Authorization: Bearer <token>)",
                                     headers={"WWW-Authenticate": 'Bearer realm="trackkeeper"'})
    scheme, _, cred = auth.partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(cred.strip().encode(), token.encode()):
        raise StarletteHTTPException(403, "the bearer token is not valid for this server",
                                     headers={"WWW-Authenticate": 'Bearer realm="trackkeeper", error="invalid_token"'})


ServiceDep = Annotated[PlanService, Depends(get_service)]
IdempotencyKey = Annotated[
    str | None,
    Header(alias="Idempotency-Key", min_length=1, max_length=255, pattern=r"^[\x21-\x7e]+$",
           description="repeat a POST safely: same key + same body returns the stored result"),
]
_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorResponse}, 403: {"model": ErrorResponse}, 413: {"model": ErrorResponse},
    422: {"model": ErrorResponse}, 503: {"model": ErrorResponse},
}
_READ_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}}


# --------------------------------------------------------------------------------------------------
# routers
# --------------------------------------------------------------------------------------------------
plans = APIRouter(prefix="/v1/plans", tags=["plans"])
jobs = APIRouter(prefix="/v1", tags=["jobs"])
health = APIRouter(tags=["health"])


@plans.post("", status_code=201, response_model=PlanResponse, responses=_ERRORS,
            dependencies=[Depends(require_token)], summary="Plan ground-track maintenance and store the plan")
def create_plan(body: PlanRequest, response: Response, svc: ServiceDep,
                idempotency_key: IdempotencyKey = None) -> PlanResponse:
    plan, replayed = svc.create_plan(body, idempotency_key)
    response.headers["Location"] = plan.links.self
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return plan


@plans.get("", response_model=PlanPage, responses=_READ_ERRORS, summary="Stored plans, newest first")
def list_plans(svc: ServiceDep, limit: Annotated[int, Query(ge=1, le=100)] = 20,
               offset: Annotated[int, Query(ge=0, le=1_000_000_000)] = 0) -> PlanPage:
    return svc.list_plans(limit, offset)


@plans.get("/{plan_id}", response_model=PlanResponse, responses=_READ_ERRORS, summary="One stored plan")
def get_plan(plan_id: str, svc: ServiceDep) -> PlanResponse:
    return svc.get_plan(plan_id)


@plans.get("/{plan_id}/report", response_class=HTMLResponse, responses=_READ_ERRORS,
           summary="Self-contained HTML report of a plan")
def plan_report(plan_id: str, svc: ServiceDep) -> HTMLResponse:
    return HTMLResponse(svc.plan_report(plan_id))


@plans.get("/{plan_id}/opm", response_class=PlainTextResponse, responses=_READ_ERRORS,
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


@jobs.get("/jobs/{job_id}", response_model=JobResponse, responses=_READ_ERRORS, summary="Job status and result")
def get_job(job_id: str, svc: ServiceDep) -> JobResponse:
    return svc.get_job(job_id)


@health.get("/healthz", response_model=HealthResponse, summary="Liveness, registered strategies, limits")
def healthz(svc: ServiceDep) -> HealthResponse:
    return svc.health()


# --------------------------------------------------------------------------------------------------
# app factory and runner
# --------------------------------------------------------------------------------------------------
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
        service.start()
        try:
            yield
        finally:
            service.stop()

    app = FastAPI(
        title="trackkeeper", version="1",
        summary="Ground-track maintenance planning for phased sun-synchronous satellites",
        description=(
            "Plans when to burn and how much to change the semi-major axis and eccentricity to keep a "
            "repeat ground track inside its dead-band, on a predicted solar profile. Every number is in SI "
            "with the unit in its name; every 4xx/5xx answers with an ErrorResponse naming the field, the "
            "value and the allowed range. Limits: " + json.dumps(cfg.limits())
        ),
        lifespan=lifespan,
    )
    app.state.settings = cfg
    app.state.service = service
    _install_error_handlers(app)
    app.include_router(plans)
    app.include_router(jobs)
    app.include_router(health)
    app.add_middleware(BodyLimitMiddleware, limit=cfg.body_limit_bytes)
    _json_error_bodies(app)
    return app


def app_from_env() -> FastAPI:
    """Factory for ``uvicorn --factory api.server:app_from_env`` (settings from TRACKKEEPER_* variables)."""
    return create_app(Settings())


def serve(host: str = "127.0.0.1", port: int = 8000, data_dir: str | Path | None = None,
          settings: Settings | None = None) -> None:
    """Run the service with uvicorn (one process; plans and jobs in its worker pool). Loopback by default."""
    import uvicorn

    overrides: dict[str, Any] = {"host": host, "port": port}
    if data_dir is not None:
        overrides["data_dir"] = Path(data_dir)
    cfg = settings.model_copy(update=overrides) if settings is not None else Settings(**overrides)
    uvicorn.run(create_app(cfg), host=cfg.host, port=cfg.port, log_level="info", workers=1)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m api.server", description="Run the trackkeeper HTTP API.")
    parser.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1, loopback only)")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--data-dir", default=None, help="directory of the SQLite database")
    args = parser.parse_args(argv)
    serve(args.host, args.port, args.data_dir)


if __name__ == "__main__":
    main()
