"""ORM models: everything the service needs to come back after a crash lives in these tables."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, ForeignKey, Index, LargeBinary, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from api.db import UtcDateTime, utcnow


class Base(DeclarativeBase):
    type_annotation_map = {datetime: UtcDateTime, dict[str, Any]: JSON, list[Any]: JSON}


class LayoutRow(Base):
    __tablename__ = "layouts"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    text: Mapped[str] = mapped_column(Text)
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    height: Mapped[int]
    width: Mapped[int]
    n_desks: Mapped[int]
    n_goals: Mapped[int]
    n_shelves: Mapped[int]
    n_robot_starts: Mapped[int]
    n_human_starts: Mapped[int]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class PolicyRow(Base):
    __tablename__ = "policies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    sha256: Mapped[str] = mapped_column(String(64), index=True)
    size_bytes: Mapped[int]
    layout_id: Mapped[int] = mapped_column(ForeignKey("layouts.id"))
    strategy: Mapped[str] = mapped_column(String(40))
    meta: Mapped[dict[str, Any]] = mapped_column("metadata")
    file: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    training_run_id: Mapped[int | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class TrainingRunRow(Base):
    __tablename__ = "training_runs"

    id: Mapped[int] = mapped_column(primary_key=True)
    layout_id: Mapped[int] = mapped_column(ForeignKey("layouts.id"))
    strategy: Mapped[str] = mapped_column(String(40))
    episodes: Mapped[list[Any] | None] = mapped_column(JSON, default=None)
    seed: Mapped[int] = mapped_column(default=0)
    robots: Mapped[int | None] = mapped_column(default=None)
    humans: Mapped[int | None] = mapped_column(default=None)
    priorities: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    """`warehouse.route.Priorities` as a dict: the reward shaping of the run (None: none)."""
    status: Mapped[str] = mapped_column(String(20), default="queued", index=True)
    stage_index: Mapped[int | None] = mapped_column(default=None)
    stage: Mapped[int | None] = mapped_column(default=None)
    episode: Mapped[int | None] = mapped_column(default=None)
    stage_episodes: Mapped[int | None] = mapped_column(default=None)
    epsilon: Mapped[float | None] = mapped_column(default=None)
    moving_success: Mapped[float | None] = mapped_column(default=None)
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    policy_id: Mapped[int | None] = mapped_column(ForeignKey("policies.id"), default=None)
    attempts: Mapped[int] = mapped_column(default=0)
    owner: Mapped[str | None] = mapped_column(String(100), default=None)
    lease_until: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)


class FleetRow(Base):
    __tablename__ = "fleets"

    id: Mapped[int] = mapped_column(primary_key=True)
    layout_id: Mapped[int] = mapped_column(ForeignKey("layouts.id"))
    policy_id: Mapped[int | None] = mapped_column(ForeignKey("policies.id"), default=None)
    """The Q-tables robots act on; None for a baseline fleet started from a layout alone."""
    planner: Mapped[str] = mapped_column(String(20), default="qtable", server_default="qtable")
    """warehouse.fleet.Planner: "qtable", "pibt", "baseline", "gpibt" or "wppl" (warehouse.fleet.PLANNERS)."""
    n_robots: Mapped[int]
    n_humans: Mapped[int]
    tick_rate_hz: Mapped[float | None] = mapped_column(default=None)
    seed: Mapped[int] = mapped_column(default=0)
    status: Mapped[str] = mapped_column(String(20), default="running")
    tick: Mapped[int] = mapped_column(default=0)
    humans: Mapped[list[Any]] = mapped_column(JSON, default=list)
    rng_state: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    collisions: Mapped[int] = mapped_column(default=0)
    robot_state: Mapped[str | None] = mapped_column(Text, default=None)
    """Every robot's state at `tick`, written with each tick the fleet writes (one row, not one per robot): a JSON
    list, per robot in index order, of [cell, task_id, last_action, best_distance, stall, moves, waits, fallbacks,
    step_asides, deliveries, collisions, index] (`api.services.fleets.robot_state_values`). None when the robot
    rows are the newest (a new or stopped fleet). The robot rows' task_id is written with every task change;
    their other columns with the periodic snapshot."""
    error: Mapped[str | None] = mapped_column(Text, default=None)
    owner: Mapped[str | None] = mapped_column(String(100), default=None)
    lease_until: Mapped[datetime | None] = mapped_column(default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    priorities: Mapped[dict[str, Any] | None] = mapped_column(JSON, default=None)
    """`warehouse.route.Priorities` as a dict: the planner's route costs and the fleet's MinDist (None: the
    policy's own priorities, if any)."""


class RobotRow(Base):
    __tablename__ = "robots"
    __table_args__ = (Index("ix_robots_fleet_index", "fleet_id", "index", unique=True),)

    id: Mapped[int] = mapped_column(primary_key=True)
    fleet_id: Mapped[int] = mapped_column(ForeignKey("fleets.id"))
    index: Mapped[int]
    home_desk: Mapped[int]
    cell: Mapped[int]
    # No foreign key: robots and tasks point at each other.
    task_id: Mapped[int | None] = mapped_column(default=None)
    last_action: Mapped[int] = mapped_column(default=-1)
    best_distance: Mapped[int] = mapped_column(default=-1)
    stall: Mapped[int] = mapped_column(default=0)
    moves: Mapped[int] = mapped_column(default=0)
    waits: Mapped[int] = mapped_column(default=0)
    fallbacks: Mapped[int] = mapped_column(default=0)
    step_asides: Mapped[int] = mapped_column(default=0)
    deliveries: Mapped[int] = mapped_column(default=0)
    collisions: Mapped[int] = mapped_column(default=0)


class TaskRow(Base):
    __tablename__ = "tasks"
    __table_args__ = (
        Index("ix_tasks_dispatch", "fleet_id", "status", "priority", "created_at"),
        Index("ix_tasks_created_at", "created_at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    fleet_id: Mapped[int] = mapped_column(ForeignKey("fleets.id"))
    desk: Mapped[int]
    goal: Mapped[int]
    priority: Mapped[int] = mapped_column(default=0)
    status: Mapped[str] = mapped_column(String(20), default="queued", index=True)
    robot_id: Mapped[int | None] = mapped_column(ForeignKey("robots.id"), default=None, index=True)
    robot_index: Mapped[int | None] = mapped_column(default=None)
    attempts: Mapped[int] = mapped_column(default=0)
    max_attempts: Mapped[int] = mapped_column(default=3)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True, default=None)
    request_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    error: Mapped[str | None] = mapped_column(Text, default=None)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(default=None)
    route_length: Mapped[float | None] = mapped_column(default=None)
    """Cells the robot moved from the task's assignment to its completion (warehouse.path_metrics); None until
    completed, or when the fleet restarted meanwhile (the part before the restart is not known)."""
    route_turns: Mapped[float | None] = mapped_column(default=None)
    """Quarter turns (90 degrees = 1) along that route."""
    route_human_min: Mapped[float | None] = mapped_column(default=None)
    """Smallest Euclidean distance from the robot to a human along that route (None: no human on the floor)."""


class TaskEventRow(Base):
    __tablename__ = "task_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    task_id: Mapped[int] = mapped_column(ForeignKey("tasks.id"), index=True)
    status: Mapped[str] = mapped_column(String(20))
    tick: Mapped[int]
    robot_index: Mapped[int | None] = mapped_column(default=None)
    note: Mapped[str | None] = mapped_column(Text, default=None)
    at: Mapped[datetime] = mapped_column(default=utcnow)


class ApiKeyRow(Base):
    """A named API key: only the sha256 of its token is stored (the token is shown once, at creation)."""

    __tablename__ = "api_keys"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[str] = mapped_column(String(20))
    """api.services.keys.Role: "viewer", "operator" or "admin"."""
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    prefix: Mapped[str] = mapped_column(String(16))
    """The token's first characters, to tell keys apart in listings (not enough to guess the rest)."""
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
