"""One APIRouter per resource, collected here."""

from fastapi import APIRouter

from api.routes import fleets, health, keys, layouts, metrics, pages, policies, tasks, training_runs

ROUTERS: tuple[APIRouter, ...] = (
    health.router,
    layouts.router,
    policies.router,
    training_runs.router,
    fleets.router,
    tasks.router,
    keys.router,
    metrics.router,
    pages.router,
)
