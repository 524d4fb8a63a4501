"""Service errors and their JSON form: ``{"detail": "<field>: <what is wrong>", "field": "<field>"}``.

Every answer other than 2xx has this body, whatever raised it: a service
error, a request that fails validation, a route or method that does not
exist, a database that is busy, unreachable or on a full disk (503 with Retry-After, whether SQLAlchemy
or a driver's own connection raised it: see `api.db.database_failure`), or a bug (500, with nothing of
the internals: no SQL, no traceback; those go to the log).
"""

from __future__ import annotations

import logging
import re
import sqlite3
from collections.abc import Iterable
from typing import Any

from fastapi import FastAPI, Request, routing
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.constants import REF_PREFIX
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from pydantic import BaseModel, Field
from sqlalchemy.exc import DBAPIError, SQLAlchemyError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import BaseRoute

from api.db import DatabaseBusy, database_failure
from api.logs import DISK_FULL, UNREACHABLE, RateLimitedLog

log = logging.getLogger("api.errors")
LOG_EVERY_SECONDS = 30.0
"""The 503 warnings and internal errors of an app: at most one line of each kind this often (with the count of the others)."""


class ServiceError(Exception):
    """An error the client caused (or must know about), with the HTTP status to answer it with."""

    status_code = 400
    headers: dict[str, str] | None = None

    def __init__(self, message: str, field: str | None = None, **extra: Any) -> None:
        super().__init__(f"{field}: {message}" if field else message)
        self.message = message
        self.field = field
        self.extra = extra

    @property
    def detail(self) -> str:
        return str(self)


class NotFound(ServiceError):
    status_code = 404


class Invalid(ServiceError):
    status_code = 422


class Conflict(ServiceError):
    status_code = 409


class Unauthorized(ServiceError):
    status_code = 401
    headers = {"WWW-Authenticate": "Bearer"}


class Forbidden(ServiceError):
    """A known key whose role does not allow the request."""

    status_code = 403


class UnsupportedMediaType(ServiceError):
    status_code = 415


class TooLarge(ServiceError):
    status_code = 413


class TooMany(ServiceError):
    """A bounded queue is full: try again later (429 with Retry-After from the settings)."""

    status_code = 429


class TooManyRequests(TooMany):
    """A key (or client address) past its rate limit: 429 with the seconds until its bucket refills."""

    def __init__(self, message: str, retry_after: float, field: str | None = None) -> None:
        super().__init__(message, field=field)
        self.headers = {"Retry-After": str(max(1, int(retry_after + 0.999)))}


class ServiceUnavailable(ServiceError):
    status_code = 503
    headers = {"Retry-After": "1"}


def public_message(exc: BaseException) -> str:
    """What a client may read about an unexpected error: its kind and message, never SQL or driver internals."""
    if isinstance(exc, SQLAlchemyError):
        original = getattr(exc, "orig", None)
        return f"database error ({type(original if original is not None else exc).__name__}; details in the service log)"
    text = f"{type(exc).__name__}: {exc}"
    return text if len(text) <= 500 else text[:497] + "..."


class BodyTooLarge(StarletteHTTPException):
    """Raised from `receive` while a route reads its body (api.limits); an HTTPException, which FastAPI lets through."""

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the request body is larger than {limit} bytes")


# ---------------------------------------------------------------- the documented body
class FieldError(BaseModel):
    field: str = Field(description="The field at fault (dotted path for nested ones).")
    message: str


class ErrorBody(BaseModel):
    """The body of every error answer."""

    detail: str = Field(description="What is wrong, starting with the field at fault: '<field>: <reason>'.")
    field: str | None = Field(description="The field at fault (body field, query or path parameter, header, form field); null when none is.")
    errors: list[FieldError] | None = Field(default=None, description="Validation errors (422): one per field at fault.")
    line: int | None = Field(default=None, description="Layout errors: the 1-based line at fault.")
    column: int | None = Field(default=None, description="Layout errors: the 1-based column at fault.")
    task_id: int | None = Field(default=None, description="An Idempotency-Key reused with another body (409): the task it names.")


_DESCRIPTIONS = {
    400: "Malformed request: the body could not be read (not UTF-8 JSON text, or not a well-formed form)",
    401: "Missing or wrong API key",
    403: "The key may not do this",
    404: "No such resource (an id in the path or body names nothing)",
    409: "Conflicts with the resource's state",
    408: "The request's head or body did not arrive within the service's time limit (the connection is closed)",
    413: "Request body or headers larger than the service's limit",
    415: "A body that is not JSON sent to a JSON route (form and text bodies are refused)",
    422: "Invalid value (the field at fault is named)",
    429: "Rate limited, or a bounded queue is full; retry after Retry-After seconds",
    503: "The database is busy, unreachable, or its disk is full; retry after Retry-After seconds",
}
_RETRY_AFTER = {"Retry-After": {"description": "Seconds to wait before retrying", "schema": {"type": "integer", "minimum": 1}}}


def error_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` entries declaring ErrorBody for each status in `codes`."""
    out: dict[int | str, dict[str, Any]] = {}
    for code in codes:
        entry: dict[str, Any] = {"model": ErrorBody, "description": _DESCRIPTIONS[code]}
        if code in (429, 503):
            entry["headers"] = _RETRY_AFTER
        out[code] = entry
    return out


UNSAFE_METHODS = frozenset({"post", "put", "patch", "delete"})
"""Methods api.security checks for a cross-site Origin and a body's media type."""


def _needs_api_key(dependant: Any) -> bool:
    from api.deps import require_api_key  # api.deps imports this module

    return any(d.call is require_api_key or _needs_api_key(d) for d in dependant.dependencies)


def common_statuses(route: Any, method: str) -> list[int]:
    """The error statuses the service's common machinery can answer `method route.path` with, whatever the
    route does (`route`: an APIRoute, or FastAPI's context of one included through a router).

    Every request: 408 (head or body too slow, api.http_protocol), 413 (headers past their limit, api.limits)
    and 503 (the database busy, unreachable or full: every operation reads it, the keys at least). A route
    behind the API key: 401 (no or unknown key), 403 (the key's role), 429 (its rate limit). A writing method:
    403 (a cross-site Origin, api.security), 415 (a body that is not JSON, or not a form where files are
    taken) and 413 (a body past its limit). A route with a body: 400 (bytes that are not UTF-8 JSON, or not a
    well-formed form) and 422. Any parameter: 422 (a value its schema forbids). A path parameter: 404 (it
    names nothing).
    """
    codes = {408, 413, 503}
    dependant = route.dependant
    if _needs_api_key(dependant):
        codes |= {401, 403, 429}
    if method.lower() in UNSAFE_METHODS:
        codes |= {403, 415}
    if dependant.body_params:
        codes |= {400, 422}
    if dependant.path_params or dependant.query_params or dependant.header_params or dependant.cookie_params:
        codes.add(422)
    if dependant.path_params:
        codes.add(404)
    return sorted(codes)


def declare_common_statuses(spec: dict[str, Any], routes: Iterable[BaseRoute]) -> dict[str, Any]:
    """`spec` (an OpenAPI document of `routes`) with `common_statuses` declared on every operation, beside what
    each route declares itself (a route's own description of a status is kept: it says more)."""
    ref = {"application/json": {"schema": {"$ref": f"{REF_PREFIX}ErrorBody"}}}
    paths = spec.get("paths", {})
    for route in routing.iter_route_contexts(list(routes)):
        if not isinstance(route.original_route, APIRoute) or not route.include_in_schema or route.path_format not in paths:
            continue
        for method in route.methods or ():
            operation = paths[route.path_format].get(method.lower())
            if operation is None:
                continue
            responses = operation.setdefault("responses", {})
            for code in common_statuses(route, method):
                entry = responses.setdefault(str(code), {"description": _DESCRIPTIONS[code], "content": ref})
                if code in (429, 503):
                    entry.setdefault("headers", _RETRY_AFTER)
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})
    if "ErrorBody" not in schemas:  # no route named it in its own responses
        body = ErrorBody.model_json_schema(ref_template=REF_PREFIX + "{model}")
        schemas.update(body.pop("$defs", {}))
        schemas["ErrorBody"] = body
    return spec


def _field_of(loc: Any) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header", "form", "file"):
        parts = parts[1:]
    return ".".join(parts) or "body"


def _retry_after(request: Request) -> str:
    state = getattr(request.app.state, "warehouse", None)
    return str(state.settings.retry_after_seconds if state is not None else 1)


def _allowed_methods(request: Request) -> list[str]:
    """The methods the OpenAPI document lists for this path (Starlette's Allow names only its first route's)."""
    paths = request.app.openapi().get("paths", {})
    if request.url.path in paths:  # a path of its own (/tasks/batch) is not also one of a template's (/tasks/{task_id})
        matching = [paths[request.url.path]]
    else:
        matching = [ops for template, ops in paths.items()
                    if re.fullmatch(re.sub(r"\\{[^}]+\\}", "[^/]+", re.escape(template)), request.url.path)]
    return sorted({m.upper() for operations in matching for m in operations if m in ("get", "put", "post", "delete", "patch")})


def _body(detail: str, field: str | None, **extra: Any) -> dict[str, Any]:
    return {"detail": detail, "field": field, **extra}


def install_error_handlers(app: FastAPI) -> None:
    rate_limited = RateLimitedLog(log, every=LOG_EVERY_SECONDS)

    @app.exception_handler(ServiceError)
    async def _service_error(request: Request, exc: ServiceError) -> JSONResponse:
        headers = dict(exc.headers or {})
        if isinstance(exc, TooMany) and "Retry-After" not in headers:
            headers["Retry-After"] = _retry_after(request)
        return JSONResponse(_body(exc.detail, exc.field, **exc.extra), status_code=exc.status_code, headers=headers or None)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = list(exc.errors())
        first = errors[0] if errors else {"loc": ("body",), "msg": "invalid request"}
        field = _field_of(first.get("loc", ()))
        message = "; ".join(f"{_field_of(e.get('loc', ()))}: {e.get('msg', 'invalid')}" for e in errors)
        simple = [{"field": _field_of(e.get("loc", ())), "message": str(e.get("msg", ""))} for e in errors]
        return JSONResponse(_body(message, field, errors=simple), status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        # Unknown routes (404), methods a route does not have (405, with Allow), a body past its limit (413).
        if isinstance(exc, BodyTooLarge):
            return JSONResponse(_body(f"body: {exc.detail}", "body"), status_code=413, headers={"Connection": "close"})
        if exc.status_code == 400 and exc.detail == "There was an error parsing the body":  # FastAPI's, for undecodable bytes
            return JSONResponse(_body("body: could not be read (not UTF-8 JSON text, or not a well-formed form)", "body"), status_code=400)
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(_allowed_methods(request))
        return JSONResponse(_body(str(exc.detail), None), status_code=exc.status_code, headers=headers or None)

    database_errors: list[type[Exception]] = [DatabaseBusy, PoolTimeout, DBAPIError, sqlite3.Error]
    try:
        import psycopg

        database_errors.append(psycopg.Error)
    except ImportError:  # pragma: no cover - PostgreSQL support not installed
        pass

    async def _database_unavailable(request: Request, exc: Exception) -> JSONResponse:
        # Connection refused or lost, a lock or statement timeout, SQLite's busy lock, a full pool or a full
        # disk: transient, so 503 with Retry-After; the driver's message stays in the log (rate-limited).
        failure = database_failure(exc)
        if failure is None:
            return await _internal(request, exc)
        kind, reason = failure
        state = getattr(request.app.state, "warehouse", None)
        if state is not None and kind in (UNREACHABLE, DISK_FULL):
            state.db.outage.failed(kind, reason)
        rate_limited.log(logging.WARNING, kind, "answering 503 (%s): %s", kind, reason)
        detail = {
            UNREACHABLE: "the database is unreachable; retry later",
            DISK_FULL: "the disk holding the database is full: nothing can be stored until space is freed; retry later",
        }.get(kind, "the database is busy; retry later")
        return JSONResponse(_body(detail, None), status_code=503, headers={"Retry-After": _retry_after(request)})

    for error in database_errors:
        app.add_exception_handler(error, _database_unavailable)

    @app.exception_handler(Exception)
    async def _internal(_request: Request, exc: Exception) -> JSONResponse:
        rate_limited.log(logging.ERROR, f"internal {type(exc).__name__}", "internal error: %s: %s", type(exc).__name__, exc)
        return JSONResponse(_body("internal error: the service could not complete this request (see its log)", None), status_code=500)
