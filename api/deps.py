"""Shared route dependencies as Annotated aliases, and the per-app state they read."""

from __future__ import annotations

import hmac
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, Request, WebSocketException, status
from sqlalchemy.orm import Session
from starlette.requests import HTTPConnection

from api.db import Database
from api.errors import Unauthorized
from api.settings import Settings

if TYPE_CHECKING:
    from api.services.fleet_runtime import FleetManager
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


async def get_state(request: Request) -> AppState:  # async: no work to hand to the threadpool
    state: AppState = request.app.state.warehouse
    return state


StateDep = Annotated[AppState, Depends(get_state)]


def get_session(request: Request) -> Iterator[Session]:
    """A session per request; GET requests read without taking SQLite's write lock."""
    state: AppState = request.app.state.warehouse
    with state.db.session(read_only=request.method in ("GET", "HEAD")) as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


def key_matches(settings: Settings, presented: str | None) -> bool:
    if settings.api_key is None:
        return True
    return presented is not None and hmac.compare_digest(presented.encode(), settings.api_key.encode())


def presented_key(headers: Mapping[str, str], query_key: str | None = None) -> str | None:
    """The key a client sent: X-API-Key, else Authorization: Bearer, else (WebSocket) ?api_key=."""
    key = headers.get("x-api-key")
    if key is None:
        auth = headers.get("authorization")
        if auth and auth.lower().startswith("bearer "):
            key = auth[7:].strip()
    return key if key is not None else query_key


async def require_api_key(conn: HTTPConnection) -> None:
    """Router dependency: the API key, when one is configured (WebSockets may also pass ?api_key=).

    Async because it does no I/O: a sync dependency costs every request a threadpool round trip.
    """
    settings = conn.app.state.warehouse.settings
    websocket = conn.scope["type"] == "websocket"
    if key_matches(settings, presented_key(conn.headers, conn.query_params.get("api_key") if websocket else None)):
        return
    if websocket:
        raise WebSocketException(code=status.WS_1008_POLICY_VIOLATION, reason="missing or wrong API key")
    raise Unauthorized("missing or wrong API key (send X-API-Key or Authorization: Bearer)", field="X-API-Key")


ApiKeyDep = Depends(require_api_key)
