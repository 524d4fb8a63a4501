"""Service settings: every knob is an environment variable with the WAREHOUSE_ prefix."""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PLACEHOLDER_SECRETS = frozenset({"", "changeme", "change-me", "secret", "placeholder", "dev"})


class Settings(BaseSettings):
    """Read from WAREHOUSE_* environment variables (or a .env file)."""

    model_config = SettingsConfigDict(env_prefix="WAREHOUSE_", env_file=".env", extra="ignore")

    database_url: str = "sqlite:///./warehouse.db"
    """SQLAlchemy URL: embedded SQLite by default, postgresql+psycopg://... for PostgreSQL."""
    environment: Literal["development", "test", "production"] = "development"
    """In production a real api_key is required (placeholders are refused)."""
    api_key: str | None = None
    """When set, every endpoint but /healthz needs `X-API-Key: <key>` or `Authorization: Bearer <key>`."""
    tick_rate_hz: float = Field(default=10.0, ge=0.0)
    """Default fleet tick rate; 0 ticks as fast as possible."""
    idle_tick_hz: float = Field(default=20.0, gt=0.0)
    """With tick_rate_hz 0, how often an idle fleet (no task queued or in flight) ticks."""
    fallback_after_ticks: int = Field(default=6, ge=1)
    """A robot that has not come closer to its destination for this many ticks takes shortest-path steps."""
    stuck_after_ticks: int = Field(default=400, ge=2)
    """A robot without progress for this many ticks gives its task up (re-queued or failed)."""
    max_attempts: int = Field(default=3, ge=1)
    """How many times a task may be assigned before a failure in flight fails it for good."""
    human_move_prob: float = Field(default=0.5, ge=0.0, le=1.0)
    """Chance that a human tries a step on a tick (as in training)."""
    lease_seconds: float = Field(default=5.0, gt=0.0)
    """A fleet or training run belongs to one service process for this long after its last renewal."""
    snapshot_seconds: float = Field(default=1.0, gt=0.0, le=3600.0)
    """A fleet writes its robot and human positions at least this often; task status changes are written at once."""
    task_poll_seconds: float = Field(default=1.0, gt=0.0, le=3600.0)
    """How often an idle fleet looks for tasks posted to another process (this process's tasks wake it at once)."""
    instance_name: str | None = None
    """A stable name for this process: on restart it takes its fleets back at once instead of
    waiting for their leases to expire (leave unset when several processes share the database)."""
    training_workers: int = Field(default=1, ge=1)
    """Worker processes for training runs."""
    run_migrations: bool = True
    """Upgrade the database schema to the newest Alembic revision at start-up."""
    log_level: str = "info"
    """uvicorn's log level."""

    @model_validator(mode="after")
    def _no_placeholder_secret_in_production(self) -> Settings:
        if self.environment == "production" and (self.api_key is None or self.api_key.strip().lower() in PLACEHOLDER_SECRETS):
            raise ValueError("api_key: production needs a real WAREHOUSE_API_KEY (unset or a placeholder)")
        return self


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
