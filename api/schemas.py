"""API schemas (pydantic), kept apart from the ORM models they are read from."""

from __future__ import annotations

import re
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationInfo,
    WithJsonSchema,
    field_validator,
)
from pydantic_core import PydanticCustomError

from warehouse.fleet import Planner

TaskStatus = Literal["queued", "assigned", "picking", "delivering", "returning", "completed", "cancelled", "failed"]
RobotStatus = Literal["idle", "assigned", "picking", "delivering", "returning"]
TrainingStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
Strategy = Literal["tl-cl", "tl", "cl-homogeneous", "cl-increasing", "cl-decreasing", "rl"]


# ---------------------------------------------------------------- request values
# Bounds that hold on SQLite and PostgreSQL alike: ids fit the id columns (INTEGER: 32 bits on PostgreSQL;
# anything larger is a 422, never an overflow), strings fit their columns and hold no NUL (PostgreSQL refuses
# it), numbers are finite, and integers are integers (strict: `true` or `1.0` is not a desk number).
MAX_INT32 = 2**31 - 1
MAX_ID = MAX_INT32
MAX_COUNT = 10_000
"""Most robots or humans a request may ask for (a layout bounds them further)."""
NAME_LENGTH = 200
"""layouts.name and policies.name are varchar(200)."""
MAX_LAYOUT_TEXT = 500_000
"""Characters of a layout's text (cells are capped further by WAREHOUSE_MAX_LAYOUT_CELLS)."""
MAX_EPISODES = 10_000_000
"""Hard ceiling of a stage's episodes; WAREHOUSE_MAX_TRAINING_EPISODES (at most this) is the one in force."""
MIN_TICK_RATE_HZ = 0.1
MAX_TICK_RATE_HZ = 1000.0
NO_NUL = r"^[^\x00]*$"

def _json_integer(value: Any) -> Any:
    """JSON Schema's integer: a number without a fractional part (2 or 2.0); never a boolean or a string."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PydanticCustomError("int_type", "Input should be a valid integer (a JSON number, not {kind})",
                                  {"kind": "a boolean" if isinstance(value, bool) else type(value).__name__})
    return value


JsonInt = Annotated[int, BeforeValidator(_json_integer)]


def _date_time_text(value: Any) -> Any:
    """A date-time as text (pydantic would also read a bare number such as 0.5 as a Unix time)."""
    if isinstance(value, int | float) or (isinstance(value, str) and re.fullmatch(r"\s*[-+]?[\d.]+([eE][-+]?\d+)?\s*", value)):
        raise PydanticCustomError("datetime_type", "Input should be an ISO 8601 date-time with a timezone, not a number")
    return value


DateTimeText = Annotated[datetime, BeforeValidator(_date_time_text)]
"""An integer as JSON Schema defines one (2.0 counts, true and "2" do not); lax int then refuses 2.5."""
Id = Annotated[JsonInt, Field(ge=1, le=MAX_ID)]
Count = Annotated[JsonInt, Field(ge=0, le=MAX_COUNT)]
Seed = Annotated[JsonInt, Field(ge=0, le=MAX_INT32)]
Name = Annotated[str, Field(max_length=NAME_LENGTH, pattern=NO_NUL)]


def check_tick_rate(value: float) -> float:
    if 0 < value < MIN_TICK_RATE_HZ:
        raise PydanticCustomError(
            "tick_rate", "must be 0 (as fast as possible) or between {low} and {high} ticks per second",
            {"low": MIN_TICK_RATE_HZ, "high": MAX_TICK_RATE_HZ},
        )
    return value


TickRate = Annotated[
    float, Strict(), Field(ge=0.0, le=MAX_TICK_RATE_HZ, allow_inf_nan=False), AfterValidator(check_tick_rate),
    WithJsonSchema({"anyOf": [{"type": "number", "const": 0}, {"type": "number", "minimum": MIN_TICK_RATE_HZ, "maximum": MAX_TICK_RATE_HZ}]}),
]


class ORMModel(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class Health(BaseModel):
    status: Literal["ok"] = "ok"
    database: str
    version: str


# ---------------------------------------------------------------- layouts
EXAMPLE_LAYOUT = "D..D.\nR...R\n.#.#.\n.G.G.\nH...H"


class LayoutCreate(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"text": EXAMPLE_LAYOUT, "name": "small"}]})

    text: str = Field(
        max_length=MAX_LAYOUT_TEXT, pattern=NO_NUL,
        description="The layout in the ASCII format of warehouse.layout ('.', '#', 'D', 'G', 'R', 'H'); "
        "at most WAREHOUSE_MAX_LAYOUT_CELLS cells (rows x widest row).",
    )
    name: Name | None = None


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
    model_config = ConfigDict(json_schema_extra={"examples": [{"strategy": "rl", "episodes": [20], "seed": 0}]})

    layout_id: Id | None = Field(default=None, description="A stored layout; the default warehouse when omitted.")
    strategy: Strategy = "tl-cl"
    episodes: list[Annotated[JsonInt, Field(ge=1, le=MAX_EPISODES)]] | None = Field(
        default=None, min_length=1, max_length=4,
        description="Episodes per stage (one count per stage of the strategy: 1 for rl, 2 for tl, 4 for the others), "
        "each at most WAREHOUSE_MAX_TRAINING_EPISODES; the thesis schedule when omitted.",
    )
    seed: Seed = 0
    robots: Annotated[JsonInt, Field(ge=1, le=MAX_COUNT)] | None = None
    humans: Count | None = None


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
    # Either a policy, or a planner that needs none (baseline, pibt) with a layout (field order matters: each check reads the fields before it).
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"planner": "baseline", "layout_id": 1, "robots": 2, "humans": 1, "tick_rate_hz": 10}],
            "anyOf": [
                {"required": ["policy_id"], "properties": {"policy_id": {"type": "integer"}}},
                {"required": ["planner", "layout_id"],
                 "properties": {"planner": {"enum": ["pibt", "baseline"]}, "layout_id": {"type": "integer"}}},
            ]
        }
    )

    planner: Planner = Field(
        default="qtable",
        description="Who chooses the robots' moves: 'qtable', PIBT (priority inheritance with backtracking) with each "
        "robot's preferences from its Q-table in the policy; 'pibt', plain PIBT with shortest-distance preferences; "
        "'baseline', a prioritised space-time A* planner with a reservation table and safety layer. 'pibt' and "
        "'baseline' need no policy. All three are collision-free.",
    )
    policy_id: Id | None = Field(
        default=None, validate_default=True,
        description="The stored policy the robots act on. Required with planner 'qtable'; optional with 'pibt' and 'baseline'.",
    )
    layout_id: Id | None = Field(
        default=None, validate_default=True,
        description="With a policy: must be the policy's layout (the policy's layout when omitted). "
        "Required with planners 'pibt' and 'baseline' when there is no policy.",
    )
    robots: Annotated[JsonInt, Field(ge=1, le=MAX_COUNT)] = 3
    humans: Count = 2
    tick_rate_hz: TickRate | None = Field(
        default=None, description=f"Ticks per second: 0 = as fast as possible, else {MIN_TICK_RATE_HZ} to {MAX_TICK_RATE_HZ:g}; "
        "the service default when omitted.",
    )
    seed: Seed = 0

    @field_validator("policy_id")
    @classmethod
    def _qtable_needs_a_policy(cls, value: int | None, info: ValidationInfo) -> int | None:
        if value is None and info.data.get("planner") == "qtable":
            raise PydanticCustomError("missing", "Field required with planner 'qtable' (only planners 'pibt' and 'baseline' run without a policy)")
        return value

    @field_validator("layout_id")
    @classmethod
    def _no_policy_needs_a_layout(cls, value: int | None, info: ValidationInfo) -> int | None:
        planner = info.data.get("planner")
        if value is None and planner in ("pibt", "baseline") and "policy_id" in info.data and info.data["policy_id"] is None:
            raise PydanticCustomError("missing", f"Field required with planner '{planner}' when policy_id is omitted")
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
    model_config = ConfigDict(json_schema_extra={"examples": [{"fleet_id": 1, "desk": 0, "goal": 1, "priority": 0}]})

    fleet_id: Id
    desk: JsonInt = Field(ge=0, le=MAX_INT32, description="Desk number in the layout's reading order, from 0.")
    goal: JsonInt = Field(ge=0, le=MAX_INT32, description="Goal number in the layout's reading order, from 0.")
    priority: JsonInt = Field(default=0, ge=-1_000_000, le=1_000_000, description="Higher goes first.")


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


# ---------------------------------------------------------------- bulk task intake
MAX_BATCH_TASKS = 1000
"""Most tasks one POST /tasks/batch may carry."""
IdempotencyKey = Annotated[str, Field(min_length=1, max_length=200, pattern=NO_NUL)]


class TaskBatchItem(TaskCreate):
    """One task of a batch: what POST /tasks takes, plus that request's Idempotency-Key as a field."""

    model_config = ConfigDict(json_schema_extra={"examples": [{"fleet_id": 1, "desk": 0, "goal": 1, "priority": 0, "idempotency_key": "order-0001"}]})

    idempotency_key: IdempotencyKey | None = Field(
        default=None, description="This item's Idempotency-Key (what the header is for POST /tasks): a retried batch creates this task once.")


class TaskBatchCreate(BaseModel):
    tasks: list[TaskBatchItem] = Field(min_length=1, max_length=MAX_BATCH_TASKS, description=f"1 to {MAX_BATCH_TASKS} tasks, stored all or none.")


class TaskBatchItemOut(TaskOut):
    created: bool = Field(description="False: an earlier request with this item's idempotency_key created the task (a replay).")


class TaskBatchOut(BaseModel):
    tasks: list[TaskBatchItemOut] = Field(description="One per item, in the order of the request.")


class TaskBatchItemError(BaseModel):
    index: int | None = Field(default=None, description="The item's place in `tasks`, from 0 (absent when the body is malformed "
                                                        "in form: then `field` names the place).")
    field: str = Field(description="The field at fault, as `tasks.<index>.<field>`.")
    status: int | None = Field(default=None, description="What POST /tasks would answer for this item alone (404, 409 or 422); "
                                                         "absent when the body is malformed in form.")
    message: str


class TaskBatchRefused(BaseModel):
    """A batch with bad items, or a malformed body (422): nothing of it is stored."""

    detail: str = Field(description="The first bad item's field and reason, and how many items are bad.")
    field: str = Field(description="The first bad item's field, as `tasks.<index>.<field>`.")
    errors: list[TaskBatchItemError] = Field(description="One per bad item, in the order of the request.")
