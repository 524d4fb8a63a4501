"""API schemas (pydantic), kept apart from the ORM models they are read from."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from warehouse.fleet import Planner

TaskStatus = Literal["queued", "assigned", "picking", "delivering", "returning", "completed", "cancelled", "failed"]
RobotStatus = Literal["idle", "assigned", "picking", "delivering", "returning"]
TrainingStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
Strategy = Literal["tl-cl", "tl", "cl-homogeneous", "cl-increasing", "cl-decreasing", "rl"]


class ORMModel(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    database: str
    version: str


# ---------------------------------------------------------------- layouts
class LayoutCreate(BaseModel):
    text: str = Field(description="The layout in the ASCII format of warehouse.layout ('.', '#', 'D', 'G', 'R', 'H').")
    name: str | None = Field(default=None, max_length=200)


class LayoutOut(ORMModel):
    id: int
    name: str
    sha256: str
    height: int
    width: int
    n_desks: int
    n_goals: int
    n_shelves: int
    n_robot_starts: int
    n_human_starts: int
    created_at: datetime


class LayoutDetail(LayoutOut):
    text: str


# ---------------------------------------------------------------- policies
class PolicyOut(ORMModel):
    id: int
    name: str
    sha256: str = Field(description="sha256 of the file exactly as uploaded")
    size_bytes: int
    layout_id: int
    strategy: str
    training_run_id: int | None
    created_at: datetime


class PolicyDetail(PolicyOut):
    metadata: dict[str, Any] = Field(validation_alias="meta")


# ---------------------------------------------------------------- training
class TrainingRunCreate(BaseModel):
    layout_id: int | None = Field(default=None, description="A stored layout; the default warehouse when omitted.")
    strategy: Strategy = "tl-cl"
    episodes: list[int] | None = Field(default=None, description="Episodes per stage; the thesis schedule when omitted.")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    robots: int | None = Field(default=None, ge=1)
    humans: int | None = Field(default=None, ge=0)


class TrainingRunOut(ORMModel):
    id: int
    layout_id: int
    strategy: str
    episodes: list[int] | None
    seed: int
    robots: int | None
    humans: int | None
    status: TrainingStatus
    stage_index: int | None
    stage: int | None
    episode: int | None
    stage_episodes: int | None
    epsilon: float | None
    moving_success: float | None
    cancel_requested: bool
    error: str | None
    policy_id: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime


# ---------------------------------------------------------------- fleets
class FleetCreate(BaseModel):
    # Either a policy, or the baseline planner with a layout (field order matters: each check reads the fields before it).
    model_config = ConfigDict(
        json_schema_extra={
            "anyOf": [
                {"required": ["policy_id"], "properties": {"policy_id": {"type": "integer"}}},
                {"required": ["planner", "layout_id"],
                 "properties": {"planner": {"const": "baseline"}, "layout_id": {"type": "integer"}}},
            ]
        }
    )

    planner: Planner = Field(
        default="qtable",
        description="Who chooses the robots' moves: 'qtable', each robot's Q-table from the policy; 'baseline', a "
        "prioritised space-time A* planner with a reservation table, which needs no policy. The safety layer applies to both.",
    )
    policy_id: int | None = Field(
        default=None, validate_default=True,
        description="The stored policy the robots act on. Required with planner 'qtable'; optional with 'baseline'.",
    )
    layout_id: int | None = Field(
        default=None, validate_default=True,
        description="With a policy: must be the policy's layout (the policy's layout when omitted). "
        "Required with planner 'baseline' and no policy.",
    )
    robots: int = Field(default=3, ge=1)
    humans: int = Field(default=2, ge=0)
    tick_rate_hz: float | None = Field(default=None, ge=0.0, le=1000.0, description="Ticks per second; 0 = as fast as possible; the service default when omitted.")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)

    @field_validator("policy_id")
    @classmethod
    def _qtable_needs_a_policy(cls, value: int | None, info: ValidationInfo) -> int | None:
        if value is None and info.data.get("planner") == "qtable":
            raise PydanticCustomError("missing", "Field required with planner 'qtable' (only planner 'baseline' runs without a policy)")
        return value

    @field_validator("layout_id")
    @classmethod
    def _no_policy_needs_a_layout(cls, value: int | None, info: ValidationInfo) -> int | None:
        if value is None and info.data.get("planner") == "baseline" and "policy_id" in info.data and info.data["policy_id"] is None:
            raise PydanticCustomError("missing", "Field required with planner 'baseline' when policy_id is omitted")
        return value


class RobotOut(BaseModel):
    id: int
    index: int
    cell: tuple[int, int]
    home_desk: int
    status: RobotStatus
    task_id: int | None
    moves: int
    waits: int
    fallbacks: int
    step_asides: int
    deliveries: int
    collisions: int


class FleetTotals(BaseModel):
    deliveries: int
    waits: int
    fallbacks: int
    step_asides: int
    collisions: int
    tasks: dict[str, int] = Field(description="Tasks of this fleet by status.")


class FleetOut(BaseModel):
    id: int
    layout_id: int
    planner: Planner
    policy_id: int | None = Field(description="Null for a baseline fleet started without a policy.")
    n_robots: int
    n_humans: int
    tick_rate_hz: float
    seed: int
    status: str
    tick: int
    error: str | None
    created_at: datetime
    updated_at: datetime
    collisions: int


class FleetDetail(FleetOut):
    robots: list[RobotOut]
    humans: list[tuple[int, int]]
    totals: FleetTotals


# ---------------------------------------------------------------- tasks
class TaskCreate(BaseModel):
    fleet_id: int = Field(ge=1, le=2**31 - 1)
    desk: int = Field(ge=0, description="Desk number in the layout's reading order, from 0.")
    goal: int = Field(ge=0, description="Goal number in the layout's reading order, from 0.")
    priority: int = Field(default=0, ge=-1_000_000, le=1_000_000, description="Higher goes first.")


class TaskOut(ORMModel):
    id: int
    fleet_id: int
    desk: int
    goal: int
    priority: int
    status: TaskStatus
    robot_id: int | None
    robot_index: int | None
    attempts: int
    max_attempts: int
    error: str | None
    created_at: datetime
    updated_at: datetime
    finished_at: datetime | None


class TaskEventOut(ORMModel):
    status: TaskStatus
    tick: int
    robot_index: int | None
    note: str | None
    at: datetime


class TaskDetail(TaskOut):
    events: list[TaskEventOut]


class TaskPage(BaseModel):
    items: list[TaskOut]
    next_cursor: str | None = Field(description="Pass as `cursor` for the next page; null on the last page.")


# ---------------------------------------------------------------- API keys
KeyRole = Literal["viewer", "operator", "admin"]


class KeyCreate(BaseModel):
    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$",
                      description="Letters, digits, '.', '_' or '-'; unique.")
    role: KeyRole = Field(description="viewer: reads and streams; operator: also tasks and fleets; "
                                      "admin: also policies, layouts, training runs and keys.")


class KeyOut(ORMModel):
    name: str
    role: KeyRole
    prefix: str = Field(description="The token's first characters, to tell keys apart.")
    created_at: datetime


class KeyCreated(KeyOut):
    token: str = Field(description="The key to send as X-API-Key; shown only now.")
