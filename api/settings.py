"""Service settings: every knob is an environment variable with the WAREHOUSE_ prefix."""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

PLACEHOLDER_SECRETS = frozenset({"", "changeme", "change-me", "secret", "placeholder", "dev"})


class Settings(BaseSettings):
    """Read from WAREHOUSE_* environment variables (or a .env file)."""

    model_config = SettingsConfigDict(env_prefix="WAREHOUSE_", env_file=".env", extra="ignore")

    database_url: str = "sqlite:///./warehouse.db"
    """SQLAlchemy URL: embedded SQLite by default, postgresql+psycopg://... for PostgreSQL."""
    db_host: str | None = None
    """When set, the URL is built from the WAREHOUSE_DB_* parts instead (and wins over database_url):
    the password is URL-encoded there, so it may hold @ : / # and any other character."""
    db_port: int = Field(default=5432, ge=1, le=65535)
    """Port of WAREHOUSE_DB_HOST."""
    db_user: str = "warehouse"
    """Database user (with WAREHOUSE_DB_HOST)."""
    db_password: str | None = None
    """Database password (with WAREHOUSE_DB_HOST), as it is: no URL-encoding needed."""
    db_name: str = "warehouse"
    """Database name (with WAREHOUSE_DB_HOST)."""
    db_driver: str = "postgresql+psycopg"
    """SQLAlchemy driver name (with WAREHOUSE_DB_HOST)."""
    environment: Literal["development", "test", "production"] = "development"
    """In production a real api_key is required (placeholders are refused)."""
    api_key: str | None = None
    """The admin key. When set (or once named keys exist in the database, see `warehouse keys`), every
    endpoint but /healthz needs `X-API-Key: <key>` or `Authorization: Bearer <key>`."""
    keys_refresh_seconds: float = Field(default=2.0, ge=0.0)
    """How long a process trusts its copy of the named keys; a key created or revoked elsewhere
    (the CLI, another process) takes effect within this time (at once in the process that did it)."""
    rate_limit_per_second: float = Field(default=0.0, ge=0.0)
    """Requests a second each key may make (each client address while the service is open); 0: no limit."""
    rate_limit_burst: int = Field(default=20, ge=1)
    """How many requests a key may make at once before the per-second rate applies (token bucket size)."""
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    """Origins (scheme://host[:port], comma-separated) whose pages may call the API from a browser;
    empty: CORS is off and only same-origin pages may send writing requests."""
    tick_rate_hz: float = Field(default=10.0, ge=0.0, le=1000.0, allow_inf_nan=False)
    """Default fleet tick rate; 0 ticks as fast as possible, else 0.1 to 1000."""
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
    snapshot_seconds: float = Field(default=2.0, gt=0.0, le=3600.0)
    """A fleet writes its robot and human positions at least this often; task status changes are written at once."""
    task_poll_seconds: float = Field(default=2.0, gt=0.0, le=3600.0)
    """How often an idle fleet looks for tasks posted to another process (this process's tasks wake it at once)."""
    instance_name: str | None = None
    """A stable name for this process: on restart it takes its fleets back at once instead of
    waiting for their leases to expire (leave unset when several processes share the database)."""
    training_workers: int = Field(default=1, ge=1)
    """Worker processes for training runs."""
    run_migrations: bool = True
    """Upgrade the database schema to the newest Alembic revision at start-up."""
    log_level: str = "info"
    """Log level of the service and uvicorn's log level: critical, error, warning, info, debug or trace."""
    log_format: Literal["text", "json"] = "text"
    """Log lines as text (timestamp, level, logger, message) or as one JSON object a line."""

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        if isinstance(value, str):
            return [o.strip().rstrip("/") for o in value.split(",") if o.strip()]
        return value

    @model_validator(mode="after")
    def _url_from_parts(self) -> Settings:
        if self.db_host:
            from sqlalchemy.engine import URL

            url = URL.create(self.db_driver, username=self.db_user or None, password=self.db_password,
                             host=self.db_host, port=self.db_port, database=self.db_name or None)
            self.database_url = url.render_as_string(hide_password=False)
        return self

    # ------------------------------------------------------------ limits
    db_lock_timeout_seconds: float = Field(default=10.0, gt=0.0, le=3600.0)
    """SQLite: how long a writing request waits for the write lock before answering 503 with Retry-After."""
    db_connect_timeout_seconds: int = Field(default=5, ge=2, le=3600)
    """PostgreSQL: how long opening a connection may take (an unreachable host answers 503 after it, not never)."""
    db_statement_timeout_seconds: float = Field(default=120.0, ge=0.0, le=86400.0)
    """PostgreSQL `statement_timeout`: a statement running longer is cancelled (503 with Retry-After); 0: no limit.
    Long enough for the largest policy upload to be stored; schema migrations run without it."""
    db_pg_lock_timeout_seconds: float = Field(default=2.0, ge=0.0, le=3600.0)
    """PostgreSQL `lock_timeout`: how long a statement waits for a row or table lock another transaction holds
    (503 with Retry-After past it), so that a frozen peer's open transaction (the same Idempotency-Key inserted
    and not yet committed, a fleet row being written) cannot block this process's writers; 0: no limit."""
    db_idle_in_transaction_seconds: float = Field(default=5.0, ge=0.0, le=86400.0)
    """PostgreSQL `idle_in_transaction_session_timeout`: a session that stays inside a transaction without a
    statement for longer (a stopped or partitioned process) is ended by the server, and its locks with it; 0: no limit."""
    sqlite_busy_timeout_seconds: float = Field(default=30.0, gt=0.0, le=3600.0)
    """SQLite's busy timeout: how long a statement waits for a lock another process holds (503 past it)."""
    sqlite_wal_autocheckpoint_pages: int = Field(default=200, ge=1, le=100_000)
    """SQLite `wal_autocheckpoint`: a commit that leaves the write-ahead log longer than this many pages
    (4 KiB each) copies it into the database file, so the log stays small on a small volume."""
    sqlite_journal_size_limit_bytes: int = Field(default=4 * 1024 * 1024, ge=0)
    """SQLite `journal_size_limit`: after a checkpoint the write-ahead log file is cut back to this size."""
    sqlite_checkpoint_seconds: float = Field(default=5.0, gt=0.0, le=3600.0)
    """How often the service checkpoints SQLite's write-ahead log in full and truncates it (`wal_checkpoint(TRUNCATE)`),
    whatever its length, so that the log cannot grow while readers keep the automatic checkpoints from finishing."""
    http_head_timeout_seconds: float = Field(default=10.0, gt=0.0, le=3600.0)
    """How long a client may take to send a request's head (request line and headers), counted from the
    connection (or the end of the previous answer); past it the request gets 408 and the connection is closed."""
    http_body_timeout_seconds: float = Field(default=60.0, gt=0.0, le=86400.0)
    """How long a client may take to send a request's body once its head is in; past it 408 and the connection is closed."""
    max_connections_per_client: int = Field(default=256, ge=1)
    """Open connections one client address may hold at once; more are answered 429 and closed."""
    retry_after_seconds: int = Field(default=1, ge=1, le=3600)
    """The Retry-After of a 503 (database busy) or 429 (queue full) answer."""
    max_body_bytes: int = Field(default=1024 * 1024, ge=1024)
    """Largest request body, except a policy upload (413 past it)."""
    max_upload_bytes: int = Field(default=256 * 1024 * 1024, ge=1024)
    """Largest policy upload (the multipart body of POST /policies; 413 past it)."""
    max_header_bytes: int = Field(default=16 * 1024, ge=1024)
    """Largest total size of a request's headers (413 past it)."""
    max_policy_inflated_bytes: int = Field(default=256 * 1024 * 1024, ge=1024)
    """Largest total size of a policy file's arrays once decompressed (422 past it, checked before inflating)."""
    max_layout_cells: int = Field(default=250_000, ge=100)
    """Largest layout, in cells (height x width), checked before parsing; LoRR-size maps (~140 x 500) fit."""
    max_training_episodes: int = Field(default=1_000_000, ge=1, le=10_000_000)
    """Most episodes a training run's stage may have."""
    max_queued_training_runs: int = Field(default=8, ge=1)
    """Training runs queued or running at once in the whole service; more are refused with 429."""

    @model_validator(mode="after")
    def _tick_rate_runs(self) -> Settings:
        if 0 < self.tick_rate_hz < 0.1:
            raise ValueError("tick_rate_hz: must be 0 (as fast as possible) or between 0.1 and 1000")
        return self

    @model_validator(mode="after")
    def _no_placeholder_secret_in_production(self) -> Settings:
        if self.environment == "production" and (self.api_key is None or self.api_key.strip().lower() in PLACEHOLDER_SECRETS):
            raise ValueError("api_key: production needs a real WAREHOUSE_API_KEY (unset or a placeholder)")
        return self


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
