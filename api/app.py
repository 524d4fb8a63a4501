"""The app factory. Everything stateful (engine, fleets, workers, leases) is created in the lifespan."""

from __future__ import annotations

import logging
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

from api.db import Database, upgrade
from api.deps import AppState
from api.errors import install_error_handlers
from api.limits import SizeLimits
from api.routes import ROUTERS
from api.services.fleet_runtime import FleetManager
from api.services.supervisor import Supervisor
from api.services.training import TrainingPool
from api.settings import Settings, get_settings

log = logging.getLogger("api")
VERSION = "0.1.0"


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new app for `settings` (the environment's when None). Connects to nothing until it starts."""
    settings = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if settings.run_migrations:
            upgrade(settings.database_url)
        db = Database(settings.database_url, lock_timeout=settings.db_lock_timeout_seconds)
        owner = settings.instance_name or f"api-{uuid.uuid4().hex[:12]}"
        fleets = FleetManager(db, settings, owner)
        training = TrainingPool(settings, owner)
        supervisor = Supervisor(db, settings, owner, fleets, training)
        app.state.warehouse = AppState(settings=settings, db=db, owner=owner, fleets=fleets, training=training, supervisor=supervisor)
        supervisor.pass_once()  # take back what was live before a restart, before serving
        supervisor.start()
        try:
            yield
        finally:
            supervisor.stop_event.set()
            supervisor.join(5.0)
            fleets.stop_all()
            try:
                supervisor.release_all()
            except Exception:
                log.exception("could not release leases")
            training.shutdown()
            db.dispose()

    app = FastAPI(
        title="Warehouse delivery service",
        version=VERSION,
        description="Trained Q-learning robots deliver objects from desks to goals in a live warehouse simulation.",
        lifespan=lifespan,
        generate_unique_id_function=_operation_id,
    )
    install_error_handlers(app)
    app.add_middleware(SizeLimits, settings=settings)
    for router in ROUTERS:
        app.include_router(router)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = _with_settings(
                get_openapi(title=app.title, version=app.version, description=app.description, routes=app.routes), settings
            )
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app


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
