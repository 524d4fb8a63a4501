"""The app factory. Everything stateful (engine, fleets, workers, leases) is created in the lifespan."""

from __future__ import annotations

import gc
import logging
import threading
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles

from api.db import Database, DatabaseLimits, upgrade
from api.deps import AppState
from api.errors import declare_common_statuses, install_error_handlers
from api.limits import SizeLimits
from api.metrics import Metrics, MetricsMiddleware
from api.routes import ROUTERS
from api.routes.pages import STATIC_DIR
from api.security import RequestGuard, install_log_redaction, require_json_body
from api.services.fleet_runtime import FleetManager
from api.services.intake import TaskIntake
from api.services.keys import KeyStore, RateLimiter
from api.services.supervisor import Supervisor
from api.services.training import TrainingPool
from api.settings import Settings, get_settings

log = logging.getLogger("api")
VERSION = "0.1.0"

DESCRIPTION = """
Trained Q-learning robots deliver objects from desks to goals in a live warehouse simulation.

The live dashboard is at [`/`](/); these docs are also at [`/redoc`](/redoc); Prometheus metrics at `/metrics`.

## Live stream (WebSocket)

`WS /fleets/{fleet_id}/stream`: OpenAPI has no words for a WebSocket, so the
stream is described here. Open `ws://HOST:PORT/fleets/{fleet_id}/stream` (`wss://` behind TLS). When the
service has an API key, send it as the `X-API-Key` or `Authorization: Bearer`
header; a browser, which cannot set headers on a WebSocket, offers the
subprotocols `["warehouse", "warehouse.api-key.KEY"]` (the service answers
`warehouse`), or passes `?api_key=KEY` (the service's logs show that value as
`[redacted]`). A missing or wrong key is accepted, sent one
`{"type": "error", "status": 401, ...}` message and closed with code 1008; a
key whose rate limit is spent gets code 1013.

The server sends JSON text frames; the client sends nothing.

1. Once, on connecting: `{"type": "snapshot", "fleet": FleetDetail, "last_event": int}`,
   where `fleet` is exactly what `GET /fleets/{fleet_id}` answers.
2. Then one message per tick:

```json
{"type": "tick", "fleet_id": 1, "tick": 412,
 "robots": [{"id": 7, "index": 0, "cell": [3, 5], "status": "delivering", "task_id": 12,
             "waits": 4, "fallbacks": 0, "deliveries": 3, "collisions": 0}],
 "humans": [[10, 2], [18, 17]],
 "tasks": [{"task_id": 12, "status": "delivering", "previous": "picking",
            "robot_index": 0, "tick": 412, "note": null}],
 "collisions": 0}
```

`cell` is `[row, column]` from the top left; `tasks` lists the task status
changes of that tick (often none). A client that reads too slowly loses the
oldest ticks, not the connection; ticks never go backwards. When another
process of a shared database runs the fleet, the stream follows it through the
database: messages may then skip ticks, and robots come without `status`
and task changes without `previous`.

An unknown fleet gets `{"type": "error", "detail": "...", "field": "fleet_id"}`
and the close code 4404.
"""

TAGS = [
    {"name": "health", "description": "Liveness and the database in use."},
    {"name": "layouts", "description": "Warehouse grids in the ASCII format."},
    {"name": "policies", "description": "Trained Q-table policy files."},
    {"name": "training", "description": "Training in worker processes, with progress."},
    {"name": "fleets", "description": "Live simulations. Their per-tick stream is the WebSocket described above."},
    {"name": "tasks", "description": "Delivery requests, their history and cancellation."},
    {"name": "metrics", "description": "Prometheus text exposition."},
]


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app for `settings` (the environment's when None). Connects to nothing until it starts."""
    settings = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        install_log_redaction()
        if settings.run_migrations:
            before, after = upgrade(settings.database_url)
            if before == after:
                log.info("database schema up to date (revision %s)", after)
            else:
                log.info("migrations run: database schema upgraded from %s to %s", before or "an empty database", after)
        db = Database(settings.database_url, lock_timeout=settings.db_lock_timeout_seconds, limits=DatabaseLimits.from_settings(settings))
        owner = settings.instance_name or f"api-{uuid.uuid4().hex[:12]}"
        fleets = FleetManager(db, settings, owner, metrics)
        training = TrainingPool(settings, owner)
        supervisor = Supervisor(db, settings, owner, fleets, training)
        keys = KeyStore(db, settings.api_key, settings.keys_refresh_seconds)
        limiter = RateLimiter(settings.rate_limit_per_second, settings.rate_limit_burst)
        intake = TaskIntake(db, settings)
        app.state.warehouse = AppState(
            settings=settings, db=db, owner=owner, fleets=fleets, training=training, supervisor=supervisor, keys=keys, limiter=limiter,
            intake=intake,
        )
        intake.start()
        supervisor.pass_once()  # take back what was live before a restart, before serving
        supervisor.start()
        metrics.watch(db, fleets)
        if getattr(app.state, "freeze_gc", False):
            freeze_long_lived_objects()
            # The first tick of a fleet loads numba's compiled kernels: tens of thousands of objects more.
            fleets.after_first_tick = _freeze_once_after_first_tick
        url = getattr(app.state, "public_url", None)
        if url is not None:
            log.info("ready: dashboard %s/ · API docs %s/docs (ReDoc %s/redoc) · metrics %s/metrics", url, url, url, url)
        try:
            yield
        finally:
            metrics.unwatch()
            intake.stop()
            supervisor.stop_event.set()
            supervisor.join(5.0)
            fleets.stop_all()
            try:
                supervisor.release_all()
            except Exception:
                log.exception("could not release leases")
            training.shutdown()
            db.dispose()

    metrics = Metrics()
    app = FastAPI(
        title="Warehouse delivery service",
        version=VERSION,
        description=DESCRIPTION,
        openapi_tags=TAGS,
        lifespan=lifespan,
        dependencies=[Depends(require_json_body)],
        docs_url=None,  # served from the package by api.routes.pages (no CDN)
        redoc_url=None,
        generate_unique_id_function=_operation_id,
    )
    app.state.metrics = metrics
    install_error_handlers(app)
    app.add_middleware(SizeLimits, settings=settings)
    for router in ROUTERS:
        app.include_router(router)
    # The guard runs inside CORS, so that a browser's preflight (OPTIONS) is answered before it.
    app.add_middleware(RequestGuard, allowed_origins=settings.cors_origins)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["X-API-Key", "Authorization", "Content-Type", "Idempotency-Key"],
            expose_headers=["Retry-After", "X-Policy-Sha256"],
        )
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    app.add_middleware(MetricsMiddleware, metrics=metrics)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes,
                               tags=app.openapi_tags)
            app.openapi_schema = _with_settings(declare_common_statuses(spec, app.routes), settings)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


def freeze_long_lived_objects() -> None:
    """Move every object alive now (modules, the app, numba's and Alembic's state: hundreds of thousands)
    out of the garbage collector's sight. A full collection walks them all, holding the GIL meanwhile:
    100 to 200 ms here during which no request was answered, the tail of the intake's latency. This is
    CPython's `gc.freeze`, for long-lived processes; frozen objects are still freed by reference counting,
    only reference cycles among them stay. The serving process does it (`api.server.serve`), after start-up
    and after the first tick of its first fleet; not every app: a test process creates and drops hundreds.
    """
    gc.collect()
    gc.freeze()


_first_tick_frozen = threading.Event()


def _freeze_once_after_first_tick() -> None:
    if not _first_tick_frozen.is_set():
        _first_tick_frozen.set()
        freeze_long_lived_objects()


def _operation_id(route: APIRoute) -> str:
    """The route function's name (create_task, get_task, ...): what OpenAPI links and generated clients refer to."""
    return route.name


def _with_settings(spec: dict[str, Any], settings: Settings) -> dict[str, Any]:
    """The document as the service behaves: the limits in force, and form fields as forms carry them."""
    schemas = spec.get("components", {}).get("schemas", {})
    episodes = schemas.get("TrainingRunCreate", {}).get("properties", {}).get("episodes", {})
    for branch in episodes.get("anyOf", []):
        if branch.get("type") == "array":
            branch["items"]["maximum"] = settings.max_training_episodes  # WAREHOUSE_MAX_TRAINING_EPISODES
    # A multipart form has no null: an optional field is one left out (FastAPI writes `anyOf [..., null]`).
    for name, schema in schemas.items():
        if not name.startswith("Body_"):
            continue
        for key, prop in schema.get("properties", {}).items():
            branches = [b for b in prop.get("anyOf", []) if b.get("type") != "null"]
            if "anyOf" in prop and len(branches) == 1:
                rest = {k: v for k, v in prop.items() if k not in ("anyOf", "default")}
                schema["properties"][key] = {**branches[0], **rest}
    return spec
