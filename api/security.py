"""Request guards in front of the routes: no cross-site writes, JSON bodies only where JSON is expected,
WebSocket streams checked before they are accepted, and API keys kept out of the logs.

A browser lets any page send a "simple" cross-origin request (a form post: url-encoded, multipart or
text/plain, or a body without a content type) without asking the server first. The guard refuses
such requests before a route runs: a writing request whose `Origin` is another site (403), and a
body that is not JSON on a route that reads JSON (415; forms only where a route takes files).
"""

from __future__ import annotations

import json
import logging
import re
from typing import Any
from urllib.parse import urlsplit

from fastapi import params
from fastapi.routing import APIRoute
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection
from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.deps import (
    KEY_SUBPROTOCOL_PREFIX,
    PRINCIPAL_SCOPE_KEY,
    STREAM_SUBPROTOCOL,
    AppState,
    authorize,
)
from api.errors import ServiceError, TooManyRequests, UnsupportedMediaType

UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
FORM_TYPES = frozenset({"multipart/form-data", "application/x-www-form-urlencoded"})
"""What a route taking files accepts (its cross-site protection is the Origin check: a page can post these anyway)."""
WS_POLICY_VIOLATION = 1008
WS_TRY_AGAIN_LATER = 1013


def _media_type(content_type: str) -> str:
    return content_type.split(";", 1)[0].strip().lower()


def _is_json(media_type: str) -> bool:
    return media_type == "application/json" or (media_type.startswith("application/") and media_type.endswith("+json"))


def _takes_form(route: APIRoute) -> bool:
    """Whether the route reads form fields or files (FastAPI's File is a kind of Form)."""
    return any(isinstance(f.field_info, params.Form) for f in route.dependant.body_params)


def origin_allowed(origin: str, host: str | None, allowed: list[str]) -> bool:
    """`origin` is the service's own (same host and port as the Host header) or in the allow-list."""
    if "*" in allowed or origin.rstrip("/") in allowed:
        return True
    netloc = urlsplit(origin).netloc.lower()
    return bool(netloc) and host is not None and netloc == host.lower()


async def require_json_body(conn: HTTPConnection) -> None:
    """App dependency (it runs after routing, before the route): a writing request's body is JSON, or
    multipart on a route that takes files; 415 naming Content-Type otherwise, before anything is done.
    (`async` only because it does no blocking work: no hop to the threadpool for it.)"""
    if conn.scope["type"] != "http" or conn.scope["method"] not in UNSAFE_METHODS:
        return
    route = conn.scope.get("route")
    if not isinstance(route, APIRoute):
        return
    method, headers = conn.scope["method"], conn.headers
    content_type = headers.get("content-type")
    if _takes_form(route):
        if content_type is not None and _media_type(content_type) not in FORM_TYPES:
            raise UnsupportedMediaType(f"{_media_type(content_type)[:80]} is not accepted by {method} {route.path}; "
                                       "send multipart/form-data", field="Content-Type")
        return
    if content_type is None:
        if headers.get("content-length", "0") not in ("", "0") or "transfer-encoding" in headers:
            raise UnsupportedMediaType(f"missing on a body sent to {method} {route.path}; send application/json",
                                       field="Content-Type")
        return
    if not _is_json(_media_type(content_type)):
        raise UnsupportedMediaType(f"{_media_type(content_type)[:80]} is not accepted by {method} {route.path}; "
                                   "send application/json", field="Content-Type")


class RequestGuard:
    """Pure ASGI middleware (a BaseHTTPMiddleware would buffer streamed bodies and WebSockets)."""

    def __init__(self, app: ASGIApp, allowed_origins: list[str]) -> None:
        self.app = app
        self.allowed_origins = allowed_origins

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            refusal = self._check_http(scope)
            if refusal is not None:
                await refusal(scope, receive, send)
                return
        elif scope["type"] == "websocket":
            await self._websocket(scope, receive, send)
            return
        await self.app(scope, receive, send)

    # ---------------------------------------------------------------- HTTP
    def _check_http(self, scope: Scope) -> JSONResponse | None:
        method = scope["method"]
        if method not in UNSAFE_METHODS:
            return None
        conn = HTTPConnection(scope)
        headers = conn.headers
        origin = headers.get("origin")
        if origin is not None and not origin_allowed(origin, headers.get("host"), self.allowed_origins):
            return _error(403, f"Origin: {method} from another site ({origin[:100]}) is refused; "
                               "list the site in WAREHOUSE_CORS_ORIGINS to allow it", "Origin")
        if origin is None and headers.get("sec-fetch-site") == "cross-site":
            return _error(403, f"Sec-Fetch-Site: {method} from another site is refused", "Sec-Fetch-Site")
        return None

    # ---------------------------------------------------------------- WebSocket
    async def _websocket(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check the stream's key, origin and rate before it is accepted; refuse by accepting and closing
        with 1008 (1013 when rate-limited) after one `error` message: a browser sees neither an HTTP
        403's status nor its body, but it does see a close code and a message."""
        state: AppState = scope["app"].state.warehouse
        conn = HTTPConnection(scope)
        offered: list[str] = list(scope.get("subprotocols", []))
        chosen = STREAM_SUBPROTOCOL if STREAM_SUBPROTOCOL in offered else next(
            (p for p in offered if p.startswith(KEY_SUBPROTOCOL_PREFIX)), None)
        origin = conn.headers.get("origin")
        try:
            if origin is not None and not origin_allowed(origin, conn.headers.get("host"), self.allowed_origins):
                raise _OriginRefused(f"a stream opened by another site ({origin[:80]}) is refused", field="Origin")
            principal = await run_in_threadpool(authorize, conn, state)
        except ServiceError as exc:
            await _refuse_websocket(receive, send, exc, chosen)
            return
        scope[PRINCIPAL_SCOPE_KEY] = principal

        async def send_with_subprotocol(message: Message) -> None:
            if message["type"] == "websocket.accept" and message.get("subprotocol") is None and chosen is not None:
                message = {**message, "subprotocol": chosen}
            await send(message)

        await self.app(scope, receive, send_with_subprotocol)


class _OriginRefused(ServiceError):
    status_code = 403


def _error(status_code: int, detail: str, field: str) -> JSONResponse:
    return JSONResponse({"detail": detail, "field": field}, status_code=status_code)


async def _refuse_websocket(receive: Receive, send: Send, exc: ServiceError, subprotocol: str | None) -> None:
    message = await receive()
    if message["type"] != "websocket.connect":
        return
    body: dict[str, Any] = {"type": "error", "status": exc.status_code, "detail": exc.detail, "field": exc.field}
    if isinstance(exc, TooManyRequests) and exc.headers:
        body["retry_after"] = int(exc.headers["Retry-After"])
    code = WS_TRY_AGAIN_LATER if isinstance(exc, TooManyRequests) else WS_POLICY_VIOLATION
    await send({"type": "websocket.accept", "subprotocol": subprotocol, "headers": []})
    await send({"type": "websocket.send", "text": json.dumps(body)})
    reason = exc.detail.encode()[:120].decode(errors="ignore")  # a close reason is at most 123 bytes
    await send({"type": "websocket.close", "code": code, "reason": reason})


# ---------------------------------------------------------------- logs
SECRET_QUERY = re.compile(
    r"([?&](?:api[_-]?key|apikey|key|token|access[_-]?token|auth|password|secret)=)[^&\s\"'#]*", re.IGNORECASE)


def redact(text: str) -> str:
    """`text` with the values of key-bearing query parameters replaced by `[redacted]`."""
    return SECRET_QUERY.sub(r"\1[redacted]", text)


class RedactSecrets(logging.Filter):
    """Rewrites a record's message and arguments so that no `?api_key=...` (or similar) reaches a log."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(v) if isinstance(v, str) else v for k, v in record.args.items()}
        return True


REDACTED_LOGGERS = ("uvicorn.access", "uvicorn.error")
"""uvicorn.access logs request lines; uvicorn.error logs WebSocket connections with their query."""


def install_log_redaction() -> None:
    """Add the filter to uvicorn's loggers (once; a logger's filter applies to every handler)."""
    for name in REDACTED_LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactSecrets) for f in logger.filters):
            logger.addFilter(RedactSecrets())
