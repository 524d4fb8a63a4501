"""The app factory. Everything stateful (engine, fleets, workers, leases) is created in the lifespan."""

from __future__ import annotations

import logging
import uuid
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware

from api.db import Database, upgrade
from api.deps import AppState
from api.errors import install_error_handlers
from api.routes import ROUTERS
from api.security import RequestGuard, install_log_redaction, require_json_body
from api.services.fleet_runtime import FleetManager
from api.services.keys import KeyStore, RateLimiter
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
        install_log_redaction()
        if settings.run_migrations:
            upgrade(settings.database_url)
        db = Database(settings.database_url)
        owner = settings.instance_name or f"api-{uuid.uuid4().hex[:12]}"
        fleets = FleetManager(db, settings, owner)
        training = TrainingPool(settings, owner)
        supervisor = Supervisor(db, settings, owner, fleets, training)
        keys = KeyStore(db, settings.api_key, settings.keys_refresh_seconds)
        limiter = RateLimiter(settings.rate_limit_per_second, settings.rate_limit_burst)
        app.state.warehouse = AppState(
            settings=settings, db=db, owner=owner, fleets=fleets, training=training, supervisor=supervisor, keys=keys, limiter=limiter,
        )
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
        dependencies=[Depends(require_json_body)],
    )
    install_error_handlers(app)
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
    return app
