"""Shared route dependencies as Annotated aliases, and the per-app state they read."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, Path, Request, Security, WebSocketException, status
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool
from starlette.requests import HTTPConnection

from api.db import Database
from api.errors import Forbidden, ServiceError, TooManyRequests, Unauthorized
from api.schemas import MAX_ID
from api.services.keys import KeyStore, Principal, RateLimiter, Role, role_allows
from api.settings import Settings

if TYPE_CHECKING:
    from api.services.fleet_runtime import FleetManager
    from api.services.intake import TaskIntake
    from api.services.supervisor import Supervisor
    from api.services.training import TrainingPool


@dataclass
class AppState:
    """What one app instance owns (created in its lifespan, never at import time)."""

    settings: Settings
    db: Database
    owner: str
    fleets: FleetManager
    training: TrainingPool
    supervisor: Supervisor
    keys: KeyStore
    limiter: RateLimiter
    intake: TaskIntake


async def get_state(request: Request) -> AppState:  # async: no work to hand to the threadpool
    state: AppState = request.app.state.warehouse
    return state


StateDep = Annotated[AppState, Depends(get_state)]


def get_session(request: Request) -> Iterator[Session]:
    """A session per request; GET requests read without taking SQLite's write lock.

    Closed (its transaction rolled back unless committed, SQLite's write lock
    released) as soon as the route function returns or raises, in a worker
    thread (never on the event loop) and before the answer is sent
    (scope="function"), whatever the answer is.
    """
    state: AppState = request.app.state.warehouse
    session = state.db.session(read_only=request.method in ("GET", "HEAD"))
    try:
        yield session
    finally:
        session.close()


SessionDep = Annotated[Session, Depends(get_session, scope="function")]

PathId = Annotated[int, Path(ge=1, le=MAX_ID, description="An id (1 to 2**31 - 1); an unknown one is 404.")]


API_KEY_HEADER = APIKeyHeader(
    name="X-API-Key", scheme_name="ApiKeyHeader", auto_error=False,
    description="A key from `warehouse keys create` (or WAREHOUSE_API_KEY, the admin key).",
)
BEARER = HTTPBearer(scheme_name="Bearer", auto_error=False, description="The same key as `Authorization: Bearer <key>`.")
STREAM_SUBPROTOCOL = "warehouse"
"""A browser's WebSocket cannot send headers: it offers ["warehouse", "warehouse.api-key.<key>"] as subprotocols."""
KEY_SUBPROTOCOL_PREFIX = "warehouse.api-key."
PRINCIPAL_SCOPE_KEY = "warehouse.principal"

WRITE_ROLES: tuple[tuple[str, Role], ...] = (("/tasks", "operator"), ("/fleets", "operator"))
"""Writing requests under these paths need the role; other writes need admin; reads need viewer."""
ADMIN_PATHS = ("/keys",)
"""Reading these needs admin too."""


def _under(path: str, prefix: str) -> bool:
    return path == prefix or path.startswith(prefix + "/")


def required_role(method: str, path: str) -> Role:
    """The least role allowed to make `method path` (WebSocket connections are reads)."""
    if any(_under(path, p) for p in ADMIN_PATHS):
        return "admin"
    if method in ("GET", "HEAD", "OPTIONS", "WEBSOCKET"):
        return "viewer"
    return next((role for prefix, role in WRITE_ROLES if _under(path, prefix)), "admin")


def presented_key(conn: HTTPConnection) -> str | None:
    """The key a client sent: X-API-Key, else Authorization: Bearer; a WebSocket may also send it as the
    subprotocol `warehouse.api-key.<key>` or as ?api_key=<key> (redacted from the access log)."""
    key = conn.headers.get("x-api-key")
    if key is None:
        auth = conn.headers.get("authorization")
        if auth and auth.lower().startswith("bearer "):
            key = auth[7:].strip()
    if key is None and conn.scope["type"] == "websocket":
        offered = [p for p in conn.scope.get("subprotocols", []) if p.startswith(KEY_SUBPROTOCOL_PREFIX)]
        key = offered[0][len(KEY_SUBPROTOCOL_PREFIX):] if offered else conn.query_params.get("api_key")
    return key


def client_identity(conn: HTTPConnection) -> str:
    return f"client {conn.client.host if conn.client is not None else 'unknown'}"


def authorize(conn: HTTPConnection, state: AppState) -> Principal:
    """Who `conn` is, charged to its rate-limit bucket and checked against the role its request needs.

    Raises Unauthorized (missing or unknown key), TooManyRequests, or Forbidden (the key's role is too
    low). Blocking (may read the keys from the database): call it from a worker thread.
    """
    key_field = "X-API-Key"
    principal = state.keys.authenticate(presented_key(conn))
    identity = client_identity(conn) if principal is None or principal.open else f"key {principal.name}"
    wait = state.limiter.acquire(identity)
    if wait > 0:
        raise TooManyRequests(
            f"rate limit of {identity} exceeded ({state.limiter.rate:g} requests/s, bursts of {state.limiter.burst:g}); "
            f"retry in {wait:.2f} s", retry_after=wait, field=key_field if identity.startswith("key") else None,
        )
    if principal is None:
        raise Unauthorized("missing or unknown API key (send X-API-Key or Authorization: Bearer)", field=key_field)
    method = "WEBSOCKET" if conn.scope["type"] == "websocket" else conn.scope["method"]
    needed = required_role(method, conn.scope["path"])
    if not role_allows(principal.role, needed):
        shown = "WebSocket" if method == "WEBSOCKET" else method
        raise Forbidden(
            f"key {principal.name!r} has role {principal.role}; {shown} {conn.scope['path']} needs {needed}"
            f"{' or admin' if needed == 'operator' else ''}", field=key_field,
        )
    return principal


async def require_api_key(
    conn: HTTPConnection,
    _header: Annotated[str | None, Security(API_KEY_HEADER)],
    _bearer: Annotated[HTTPAuthorizationCredentials | None, Security(BEARER)],
) -> Principal:
    """Router dependency: who is calling, with the role the request needs (the two security parameters
    declare the key in the OpenAPI document; `presented_key` reads the same headers).

    Async, and on the event loop while the process's copy of the keys is fresh (then it only hashes and
    compares): a sync dependency would cost every request a threadpool round trip. When the copy must be
    re-read from the database, that happens in a worker thread.

    A WebSocket was checked by api.security's middleware before it was accepted (so that a refusal is
    a close with code 1008 a browser can see, not an HTTP 403); its principal is in the scope.
    """
    found = conn.scope.get(PRINCIPAL_SCOPE_KEY)
    if isinstance(found, Principal):
        return found
    state: AppState = conn.app.state.warehouse
    try:
        if state.keys.fresh():
            return authorize(conn, state)
        return await run_in_threadpool(authorize, conn, state)
    except ServiceError as exc:
        if conn.scope["type"] == "websocket":
            raise WebSocketException(code=status.WS_1008_POLICY_VIOLATION, reason=exc.detail[:120]) from None
        raise


PrincipalDep = Annotated[Principal, Depends(require_api_key)]
ApiKeyDep = Depends(require_api_key)
