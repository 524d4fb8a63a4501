"""One APIRouter per resource, collected here."""

from fastapi import APIRouter

from api.routes import fleets, health, keys, layouts, metrics, pages, policies, tasks, training_runs

# Tasks first: routing tries the routers in this order, and POST /tasks and GET /tasks/{id} are the hot path
# (matched after five routers, routing was a tenth of their CPU time). No two routers share a path.
ROUTERS: tuple[APIRouter, ...] = (
    tasks.router,
    health.router,
    layouts.router,
    policies.router,
    training_runs.router,
    fleets.router,
    keys.router,
    metrics.router,
    pages.router,
)
