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
    model_validator,
)
from pydantic_core import PydanticCustomError

from curricula.stages import THESIS_SCHEDULES
from warehouse.fleet import POLICY_FREE, Planner

TaskStatus = Literal["queued", "assigned", "picking", "delivering", "returning", "completed", "cancelled", "failed"]
RobotStatus = Literal["idle", "assigned", "picking", "delivering", "returning"]
FleetStatus = Literal["running", "stopped", "error"]
"""api.services.fleets.FLEET_STATUSES, as the document states them."""
TrainingStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
Strategy = Literal["tl-cl", "tl", "cl-homogeneous", "cl-increasing", "cl-decreasing", "rl"]
DEFAULT_STRATEGY: Strategy = "tl-cl"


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


_JSON_INTEGER = BeforeValidator(_json_integer)
JsonInt = Annotated[int, _JSON_INTEGER]
"""An integer as JSON Schema defines one (2.0 counts, true and "2" do not); lax int then refuses 2.5.

A bounded one names its bounds before the validator (`Annotated[int, Field(ge=...), _JSON_INTEGER]`): bounds
added after it (`Annotated[JsonInt, Field(ge=...)]`) validate the same but reach the document as `ge` and `le`,
words JSON Schema does not have, so the document would state no bound at all."""


def _date_time_text(value: Any) -> Any:
    """A date-time as text (pydantic would also read a bare number such as 0.5 as a Unix time)."""
    if isinstance(value, int | float) or (isinstance(value, str) and re.fullmatch(r"\s*[-+]?[\d.]+([eE][-+]?\d+)?\s*", value)):
        raise PydanticCustomError("datetime_type", "Input should be an ISO 8601 date-time with a timezone, not a number")
    return value


DateTimeText = Annotated[datetime, BeforeValidator(_date_time_text)]
Id = Annotated[int, Field(ge=1, le=MAX_ID), _JSON_INTEGER]
Count = Annotated[int, Field(ge=0, le=MAX_COUNT), _JSON_INTEGER]
Seed = Annotated[int, Field(ge=0, le=MAX_INT32), _JSON_INTEGER]
Robots = Annotated[int, Field(ge=1, le=MAX_COUNT), _JSON_INTEGER]
Episodes = Annotated[int, Field(ge=1, le=MAX_EPISODES), _JSON_INTEGER]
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
def _stages_of(strategy: str) -> dict[str, Any]:
    n = len(THESIS_SCHEDULES[strategy])  # type: ignore[index]
    return {"properties": {"episodes": {"minItems": n, "maxItems": n}}}


# A strategy fixes its number of stages, so the number of episode counts (stated as if/then: one per strategy,
# and the default strategy's when `strategy` is omitted; `episodes` null or omitted is the thesis schedule).
_EPISODES_PER_STRATEGY: list[Any] = [
    {"if": {"required": ["strategy"], "properties": {"strategy": {"const": name}}}, "then": _stages_of(name)}
    for name in THESIS_SCHEDULES
] + [{"if": {"not": {"required": ["strategy"]}}, "then": _stages_of(DEFAULT_STRATEGY)}]


MAX_WEIGHT = 1000.0
"""Largest priority weight a training run takes (the rewards it shapes are of the order of K = 100)."""
Weight = Annotated[float, Strict(), Field(ge=0.0, le=MAX_WEIGHT, allow_inf_nan=False)]


class PrioritiesIn(BaseModel):
    """The weights of thesis 3.1 that shape a training run's rewards (`warehouse.route.Priorities`)."""

    # At least one weight above 0, stated as the schema's anyOf so that a schema-valid body is never refused for it.
    model_config = ConfigDict(extra="forbid", json_schema_extra={
        "examples": [{"length": 0.5, "safety": 0.5, "energy": 1}],
        "anyOf": [{"required": [name], "properties": {name: {"exclusiveMinimum": 0}}} for name in ("length", "safety", "energy")],
    })

    length: Weight = Field(default=0.0, description="K_d: cost of a move (eq. 3.1).")
    safety: Weight = Field(default=0.0, description="K_s: cost per cell an obstacle is nearer than min_dist (eq. 3.2).")
    energy: Weight = Field(default=0.0, description="K_t: cost of a half turn, half of it for a quarter turn (eq. 3.3).")
    min_dist: Annotated[float, Strict(), Field(gt=0.0, le=MAX_WEIGHT, allow_inf_nan=False)] = Field(
        default=3.0, description="MinDist of eq. 3.2, in cells: obstacles this far or farther cost nothing.")
    obstacles: Annotated[int, Field(ge=1, le=1000), _JSON_INTEGER] = Field(
        default=10, description="N of eq. 3.2: how many of the closest obstacles count.")
    human_weight: Weight = Field(default=3.0, description="A human counts this many times a shelf at the same distance.")
    human_reach: Annotated[float, Strict(), Field(gt=0.0, le=MAX_WEIGHT, allow_inf_nan=False)] | None = Field(
        default=None, description="The served planners' clearance around a human, in cells, at least min_dist: beyond "
        "min_dist a human's cost falls off to zero at this distance, so routes keep farther from people; it shapes no "
        "training reward (omitted or null: min_dist, no clearance added).")
    human_detour: Annotated[float, Strict(), Field(ge=1.0, le=MAX_WEIGHT, allow_inf_nan=False)] | None = Field(
        default=None, description="The served pibt, gpibt and qtable planners' time budget for keeping away from people, at "
        "least 1: a leg may take up to this many times its shortest route, and while it has time to spare the robot "
        "takes the route farthest from people; it shapes no training reward (omitted or null: off).")

    @model_validator(mode="after")
    def _some_weight(self) -> PrioritiesIn:
        if self.length == 0.0 and self.safety == 0.0 and self.energy == 0.0:
            raise PydanticCustomError("priorities", "give at least one of length, safety, energy above 0")
        return self

    @field_validator("human_reach")
    @classmethod
    def _reach_at_least_min_dist(cls, value: float | None, info: ValidationInfo) -> float | None:
        min_dist = info.data.get("min_dist")
        if value is not None and isinstance(min_dist, int | float) and value < min_dist:
            raise PydanticCustomError("priorities", "must be >= min_dist ({min_dist}), got {value}",
                                      {"min_dist": min_dist, "value": value})
        return value


class TrainingRunCreate(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{"strategy": "rl", "episodes": [20], "seed": 0}],
                                                 "allOf": _EPISODES_PER_STRATEGY})

    layout_id: Id | None = Field(default=None, description="A stored layout; the default warehouse when omitted.")
    strategy: Strategy = DEFAULT_STRATEGY
    episodes: list[Episodes] | None = Field(
        default=None, min_length=1, max_length=4,
        description="Episodes per stage (one count per stage of the strategy: 1 for rl, 2 for tl, 4 for the others), "
        "each at most WAREHOUSE_MAX_TRAINING_EPISODES; the thesis schedule when omitted.",
    )
    seed: Seed = 0
    robots: Robots | None = None
    humans: Count | None = None
    priorities: PrioritiesIn | None = Field(
        default=None, description="Shape every stage's rewards by path length, safety and energy (thesis 3.1); "
        "recorded in the policy's metadata as `priorities`. None: the rewards of eqs. 3.20-3.22.",
    )


class TrainingRunOut(ORMModel):
    id: int
    layout_id: int
    strategy: Strategy
    episodes: list[int] | None
    seed: int
    robots: int | None
    humans: int | None
    priorities: dict[str, Any] | None = None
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
_NO_POLICY = ", ".join(f"'{p}'" for p in POLICY_FREE[:-1]) + f" and '{POLICY_FREE[-1]}'"
"""The planners that run without a policy, as the texts below name them."""


class FleetCreate(BaseModel):
    # Either a policy, or a planner that needs none (POLICY_FREE) with a layout (field order matters: each check reads the fields before it).
    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"planner": "baseline", "layout_id": 1, "robots": 2, "humans": 1, "tick_rate_hz": 10}],
            "anyOf": [
                {"required": ["policy_id"], "properties": {"policy_id": {"type": "integer"}}},
                {"required": ["planner", "layout_id"],
                 "properties": {"planner": {"enum": list(POLICY_FREE)}, "layout_id": {"type": "integer"}}},
            ]
        }
    )

    planner: Planner = Field(
        default="qtable",
        description="Who chooses the robots' moves: 'qtable', PIBT (priority inheritance with backtracking) with each "
        "robot's preferences from its Q-table in the policy; 'pibt', plain PIBT with shortest-distance preferences; "
        "'baseline', a prioritised space-time A* planner with a reservation table and safety layer; 'gpibt', guided "
        "PIBT whose distances grow with head-on traffic and queues (warehouse.planners.DEFAULT, the strongest lifelong "
        "planner); 'wppl', windowed guided PIBT whose plans a few ticks ahead are repaired by large neighbourhood search "
        f"(LNS), a fixed number of iterations per tick. {_NO_POLICY} need no policy. All five are collision-free.",
    )
    policy_id: Id | None = Field(
        default=None, validate_default=True,
        description=f"The stored policy the robots act on. Required with planner 'qtable'; optional with {_NO_POLICY}.",
    )
    layout_id: Id | None = Field(
        default=None, validate_default=True,
        description="With a policy: must be the policy's layout (the policy's layout when omitted). "
        f"Required with planners {_NO_POLICY} when there is no policy.",
    )
    robots: Robots = 3
    humans: Count = 2
    tick_rate_hz: TickRate | None = Field(
        default=None, description=f"Ticks per second: 0 = as fast as possible, else {MIN_TICK_RATE_HZ} to {MAX_TICK_RATE_HZ:g}; "
        "the service default when omitted.",
    )
    seed: Seed = 0
    priorities: PrioritiesIn | None = Field(
        default=None, description="Route costs of the planner (thesis 3.1): safety keeps robots clear of shelves, walls "
        "and people (humans weighted by human_weight) within min_dist, energy makes them turn less; min_dist is also "
        "the fleet's MinDist for its route metrics. Recorded on the fleet. None: the policy's own priorities, if any.",
    )

    @field_validator("policy_id")
    @classmethod
    def _qtable_needs_a_policy(cls, value: int | None, info: ValidationInfo) -> int | None:
        if value is None and info.data.get("planner") == "qtable":
            raise PydanticCustomError("missing", f"Field required with planner 'qtable' (only planners {_NO_POLICY} run without a policy)")
        return value

    @field_validator("layout_id")
    @classmethod
    def _no_policy_needs_a_layout(cls, value: int | None, info: ValidationInfo) -> int | None:
        planner = info.data.get("planner")
        if value is None and planner in POLICY_FREE and "policy_id" in info.data and info.data["policy_id"] is None:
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
    status: FleetStatus
    tick: int
    error: str | None
    created_at: datetime
    updated_at: datetime
    collisions: int
    priorities: dict[str, Any] | None = Field(
        default=None, description="The priorities given when the fleet was created (null: none; the policy's own apply).")


class FleetRoute(BaseModel):
    """A fleet's route metrics (warehouse.path_metrics) since it started in the serving process."""

    ticks: int = Field(description="Ticks measured.")
    deliveries: int = Field(description="Deliveries in those ticks.")
    min_dist: float = Field(description="MinDist (cells): a robot closer than this to a human is near one.")
    path_length_mean: float | None = Field(description="Cells moved by the robots per delivery (null: no delivery yet).")
    turns_per_delivery: float | None = Field(description="Quarter turns (90 degrees = 1) per delivery.")
    human_distance_mean: float | None = Field(description="Mean over the robot-ticks of the distance to the nearest human.")
    human_distance_min: float | None = Field(description="Smallest robot-to-human distance seen.")
    ticks_near_humans: int = Field(description="Robot-ticks with a human closer than min_dist.")
    obstacle_distance_mean: float | None = Field(
        description="Mean over the robot-ticks of the mean distance to the 10 closest shelf cells.")
    robots_near_humans: int = Field(description="Robots closer than min_dist to a human at the last tick.")


class FleetDetail(FleetOut):
    robots: list[RobotOut]
    humans: list[tuple[int, int]]
    totals: FleetTotals
    route: FleetRoute | None = Field(
        default=None, description="The fleet's route metrics, while a process of this service runs it (null otherwise).")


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
    route_length: float | None = Field(
        default=None, description="Cells the robot moved from the task's assignment to its completion; null until "
                                  "completed (or when the fleet restarted while the task was in flight).")
    route_turns: float | None = Field(default=None, description="Quarter turns (90 degrees = 1, 180 = 2) along that route.")
    route_human_min: float | None = Field(
        default=None, description="Smallest Euclidean distance (cells) from the robot to a human along that route; "
                                  "null without humans.")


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
KEY_NAME_LENGTH = 100
KEY_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"
"""A key's name, as api.services.keys.check_name takes it (and `warehouse keys create`)."""


class KeyCreate(BaseModel):
    name: str = Field(min_length=1, max_length=KEY_NAME_LENGTH, pattern=KEY_NAME_PATTERN,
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
