"""ASGI middlewares of the HTTP service (api/server.py installs them): ``BodyLimitMiddleware`` (413 for a
request body above the limit, 408 when it does not arrive in time; FastAPI does not apply Starlette's limit)
and ``MethodsMiddleware`` (OPTIONS answered with the path's ``Allow`` list, HEAD served by the GET route).
"""

from __future__ import annotations

import json
import re
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

import anyio

__all__ = ["DOCS_ASSETS", "ASGIApp", "BodyLimitMiddleware", "Message", "MethodsMiddleware", "Receive", "Scope", "Send",
           "allowed_methods"]

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]
DOCS_ASSETS = "/docs/assets"  # the Swagger UI files are served under this path (api/server.py)


class BodyLimitMiddleware:
    """413 for a body above ``limit`` bytes, by Content-Length or by counting a streamed body."""

    def __init__(self, app: ASGIApp, limit: int, timeout_s: float = 30.0) -> None:
        self.app = app
        self.limit = int(limit)
        self.timeout_s = float(timeout_s)

    async def _reject(self, send: Send, status: int, message: str) -> None:
        error = {413: "payload_too_large", 408: "request_timeout"}.get(status, "bad_request")
        body = json.dumps({"error": error, "message": message, "detail": []}).encode()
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
        deadline = anyio.current_time() + self.timeout_s
        while more:
            with anyio.move_on_after(max(0.0, deadline - anyio.current_time())) as scope_:
                msg = await receive()
            if scope_.cancelled_caught:
                await self._reject(send, 408, f"the request body did not arrive within {self.timeout_s:g} s "
                                              "(body_timeout_s)")
                return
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


def allowed_methods(app: Any, scope: Scope) -> list[str]:
    """Every method some route serves on this path (plus HEAD for GET, and OPTIONS), from the OpenAPI paths."""
    table: list[tuple[re.Pattern[str], set[str]]] | None = getattr(app.state, "method_table", None)
    if table is None:
        table = []
        for template, item in app.openapi().get("paths", {}).items():
            rx = re.compile("^" + re.sub(r"\\{[^}]+\\}", "[^/]+", re.escape(template)) + "$")
            table.append((rx, {m.upper() for m in item}))
        for extra in ("/openapi.json", "/docs", "/docs/oauth2-redirect"):
            table.append((re.compile("^" + re.escape(extra) + "$"), {"GET"}))
        table.append((re.compile("^" + re.escape(DOCS_ASSETS) + "/[^/]+$"), {"GET"}))
        app.state.method_table = table
    path = str(scope.get("path", ""))
    methods: set[str] = set()
    for rx, ms in table:
        if rx.match(path):
            methods |= ms
    if not methods:
        return []
    if "GET" in methods:
        methods.add("HEAD")
    methods.add("OPTIONS")
    return sorted(methods)


class MethodsMiddleware:
    """``OPTIONS`` answered 204 with the path's ``Allow`` list; ``HEAD`` served by the GET route, no body."""

    def __init__(self, app: ASGIApp, api: Any) -> None:
        self.app = app
        self.api = api  # the FastAPI app (its OpenAPI paths)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("OPTIONS", "HEAD"):
            await self.app(scope, receive, send)
            return
        if scope["method"] == "OPTIONS":
            allowed = allowed_methods(self.api, scope)
            if not allowed:
                await self.app(scope, receive, send)  # the 404
                return
            await send({"type": "http.response.start", "status": 204,
                        "headers": [(b"allow", ", ".join(allowed).encode()), (b"content-length", b"0")]})
            await send({"type": "http.response.body", "body": b""})
            return

        async def no_body(message: Message) -> None:
            if message["type"] == "http.response.body":
                message = {**message, "body": b""}
            await send(message)

        await self.app({**scope, "method": "GET"}, receive, no_body)
