"""Python client of the delivery service: one typed method per endpoint.

    from warehouse.client import Client

    with Client("http://127.0.0.1:8000") as api:
        policy = api.upload_policy("out/policy.npz")
        fleet = api.create_fleet(policy.id, robots=3, humans=2)
        # or, with no policy: api.create_fleet(planner="pibt", layout_id=api.create_layout(text).id)  # or "baseline"
        task = api.create_task(fleet.id, desk=0, goal=2)
        done = api.wait(task.id, timeout=60)
        print(done.status, [(e.status, e.tick) for e in done.events])

Errors come back as `ApiError` (HTTP status, the server's message and the
field it names). `AsyncClient` has the same methods as coroutines. The
models here mirror the service's JSON and ignore fields they do not know,
so a newer server does not break an older client.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

import httpx
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter

TERMINAL_STATUSES = frozenset({"completed", "cancelled", "failed"})
TRAINING_TERMINAL = frozenset({"succeeded", "failed", "cancelled"})
Planner = Literal["qtable", "pibt", "baseline", "gpibt", "wppl"]
"""Who moves a fleet's robots: PIBT on its policy's Q-tables, plain PIBT, the baseline space-time A* planner, guided
PIBT or windowed guided PIBT with LNS repair (all but the first need no policy; the service's list is
`warehouse.fleet.PLANNERS`)."""


class ApiError(Exception):
    """An error answer of the service: `status_code`, the server's `message` and the `field` it names."""

    def __init__(self, status_code: int, message: str, field: str | None = None, body: Any = None) -> None:
        super().__init__(f"HTTP {status_code}: {message}")
        self.status_code = status_code
        self.message = message
        self.field = field
        self.body = body


class _Model(BaseModel):
    model_config = ConfigDict(extra="ignore", populate_by_name=True)


class Health(_Model):
    status: str
    database: str
    version: str


class Layout(_Model):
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
    text: str | None = None


class Policy(_Model):
    id: int
    name: str
    sha256: str
    size_bytes: int
    layout_id: int
    strategy: str
    training_run_id: int | None
    created_at: datetime
    metadata: dict[str, Any] | None = None


class TrainingRun(_Model):
    id: int
    layout_id: int
    strategy: str
    episodes: list[int] | None
    seed: int
    robots: int | None
    humans: int | None
    priorities: dict[str, Any] | None = None
    """The reward shaping of the run (length, safety, energy, min_dist, obstacles, human_weight), or None."""
    status: str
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


class Robot(_Model):
    id: int
    index: int
    cell: tuple[int, int]
    home_desk: int
    status: str
    task_id: int | None
    moves: int
    waits: int
    fallbacks: int
    step_asides: int
    deliveries: int
    collisions: int


class FleetTotals(_Model):
    deliveries: int
    waits: int
    fallbacks: int
    step_asides: int
    collisions: int
    tasks: dict[str, int]


class FleetRoute(_Model):
    """A fleet's route metrics since it started in the serving process (`warehouse.path_metrics`)."""

    ticks: int
    deliveries: int
    min_dist: float
    path_length_mean: float | None
    turns_per_delivery: float | None
    human_distance_mean: float | None
    human_distance_min: float | None
    ticks_near_humans: int
    obstacle_distance_mean: float | None
    robots_near_humans: int


class Fleet(_Model):
    id: int
    layout_id: int
    planner: str
    policy_id: int | None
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
    priorities: dict[str, Any] | None = None
    robots: list[Robot] = Field(default_factory=list)
    humans: list[tuple[int, int]] = Field(default_factory=list)
    totals: FleetTotals | None = None
    route: FleetRoute | None = None


class TaskEvent(_Model):
    status: str
    tick: int
    robot_index: int | None
    note: str | None
    at: datetime


class _TaskFields(_Model):
    id: int
    fleet_id: int
    desk: int
    goal: int
    priority: int
    status: str
    robot_id: int | None
    robot_index: int | None
    attempts: int
    max_attempts: int
    error: str | None
    created_at: datetime
    updated_at: datetime
    finished_at: datetime | None
    route_length: float | None = None
    route_turns: float | None = None
    route_human_min: float | None = None

    @property
    def done(self) -> bool:
        return self.status in TERMINAL_STATUSES


class Task(_TaskFields):
    events: list[TaskEvent] = Field(default_factory=list)


class SubmittedTask(_TaskFields):
    """A task of `submit_tasks`: `created` is False when an earlier request with its idempotency_key created it."""

    created: bool


class SubmittedBatch(_Model):
    """The answer of POST /tasks/batch: one task per item, in order."""

    tasks: list[SubmittedTask]


class TaskPage(_Model):
    items: list[Task]
    next_cursor: str | None


T = TypeVar("T")


@dataclass(frozen=True)
class _Call(Generic[T]):
    """One request and how to read its answer (shared by the sync and async clients)."""

    method: str
    path: str
    adapter: TypeAdapter[T] | None
    params: dict[str, Any] | None = None
    json: Any = None
    files: dict[str, Any] | None = None
    data: dict[str, Any] | None = None
    headers: dict[str, str] = field(default_factory=dict)


_A_HEALTH = TypeAdapter(Health)
_A_LAYOUT = TypeAdapter(Layout)
_A_LAYOUTS = TypeAdapter(list[Layout])
_A_POLICY = TypeAdapter(Policy)
_A_POLICIES = TypeAdapter(list[Policy])
_A_RUN = TypeAdapter(TrainingRun)
_A_RUNS = TypeAdapter(list[TrainingRun])
_A_FLEET = TypeAdapter(Fleet)
_A_FLEETS = TypeAdapter(list[Fleet])
_A_TASK = TypeAdapter(Task)
_A_NONE: TypeAdapter[None] = TypeAdapter(type(None))
_A_TASK_PAGE = TypeAdapter(TaskPage)
_A_SUBMITTED = TypeAdapter(SubmittedBatch)
_BATCH_FIELDS = ("fleet_id", "desk", "goal", "priority", "idempotency_key")


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None}


def _iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


class _Calls:
    """The endpoints as `_Call`s."""

    @staticmethod
    def healthz() -> _Call[Health]:
        return _Call("GET", "/healthz", _A_HEALTH)

    @staticmethod
    def create_layout(text: str, name: str | None) -> _Call[Layout]:
        return _Call("POST", "/layouts", _A_LAYOUT, json=_drop_none({"text": text, "name": name}))

    @staticmethod
    def list_layouts() -> _Call[list[Layout]]:
        return _Call("GET", "/layouts", _A_LAYOUTS)

    @staticmethod
    def get_layout(layout_id: int) -> _Call[Layout]:
        return _Call("GET", f"/layouts/{layout_id}", _A_LAYOUT)

    @staticmethod
    def upload_policy(policy: str | Path | bytes, name: str | None, layout_id: int | None) -> _Call[Policy]:
        if isinstance(policy, bytes):
            data, filename = policy, "policy.npz"
        else:
            data, filename = Path(policy).read_bytes(), Path(policy).name
        form = _drop_none({"name": name, "layout_id": str(layout_id) if layout_id is not None else None})
        return _Call("POST", "/policies", _A_POLICY, files={"file": (filename, data, "application/octet-stream")}, data=form or None)

    @staticmethod
    def list_policies() -> _Call[list[Policy]]:
        return _Call("GET", "/policies", _A_POLICIES)

    @staticmethod
    def get_policy(policy_id: int) -> _Call[Policy]:
        return _Call("GET", f"/policies/{policy_id}", _A_POLICY)

    @staticmethod
    def download_policy(policy_id: int) -> _Call[bytes]:
        return _Call("GET", f"/policies/{policy_id}/file", None)

    @staticmethod
    def create_training_run(
        strategy: str, episodes: tuple[int, ...] | list[int] | None, layout_id: int | None, seed: int, robots: int | None, humans: int | None,
        priorities: dict[str, Any] | None = None,
    ) -> _Call[TrainingRun]:
        body = _drop_none({"strategy": strategy, "episodes": list(episodes) if episodes is not None else None, "layout_id": layout_id,
                           "seed": seed, "robots": robots, "humans": humans, "priorities": priorities})
        return _Call("POST", "/training-runs", _A_RUN, json=body)

    @staticmethod
    def list_training_runs() -> _Call[list[TrainingRun]]:
        return _Call("GET", "/training-runs", _A_RUNS)

    @staticmethod
    def get_training_run(run_id: int) -> _Call[TrainingRun]:
        return _Call("GET", f"/training-runs/{run_id}", _A_RUN)

    @staticmethod
    def cancel_training_run(run_id: int) -> _Call[TrainingRun]:
        return _Call("POST", f"/training-runs/{run_id}/cancel", _A_RUN)

    @staticmethod
    def create_fleet(
        policy_id: int | None, robots: int, humans: int, layout_id: int | None, tick_rate_hz: float | None, seed: int, planner: Planner,
        priorities: dict[str, Any] | None = None,
    ) -> _Call[Fleet]:
        body = _drop_none({"planner": planner, "policy_id": policy_id, "robots": robots, "humans": humans, "layout_id": layout_id,
                           "tick_rate_hz": tick_rate_hz, "seed": seed, "priorities": priorities})
        return _Call("POST", "/fleets", _A_FLEET, json=body)

    @staticmethod
    def list_fleets() -> _Call[list[Fleet]]:
        return _Call("GET", "/fleets", _A_FLEETS)

    @staticmethod
    def get_fleet(fleet_id: int) -> _Call[Fleet]:
        return _Call("GET", f"/fleets/{fleet_id}", _A_FLEET)

    @staticmethod
    def stop_fleet(fleet_id: int) -> _Call[Fleet]:
        return _Call("POST", f"/fleets/{fleet_id}/stop", _A_FLEET)

    @staticmethod
    def start_fleet(fleet_id: int) -> _Call[Fleet]:
        return _Call("POST", f"/fleets/{fleet_id}/start", _A_FLEET)

    @staticmethod
    def delete_fleet(fleet_id: int) -> _Call[None]:
        return _Call("DELETE", f"/fleets/{fleet_id}", _A_NONE)

    @staticmethod
    def create_task(fleet_id: int, desk: int, goal: int, priority: int, idempotency_key: str | None) -> _Call[Task]:
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key is not None else {}
        return _Call("POST", "/tasks", _A_TASK, json={"fleet_id": fleet_id, "desk": desk, "goal": goal, "priority": priority}, headers=headers)

    @staticmethod
    def submit_tasks(tasks: Iterable[Mapping[str, Any]]) -> _Call[SubmittedBatch]:
        items = []
        for i, task in enumerate(tasks):
            unknown = sorted(set(task) - set(_BATCH_FIELDS))
            if unknown:
                raise ValueError(f"tasks[{i}]: unknown field {unknown[0]!r} (expected {', '.join(_BATCH_FIELDS)})")
            items.append(_drop_none(dict(task)))
        return _Call("POST", "/tasks/batch", _A_SUBMITTED, json={"tasks": items})

    @staticmethod
    def list_tasks(
        status: str | list[str] | None, fleet_id: int | None, robot_id: int | None, created_after: datetime | None,
        created_before: datetime | None, cursor: str | None, limit: int,
    ) -> _Call[TaskPage]:
        statuses = [status] if isinstance(status, str) else status
        params = _drop_none({"status": statuses, "fleet_id": fleet_id, "robot_id": robot_id, "created_after": _iso(created_after),
                             "created_before": _iso(created_before), "cursor": cursor, "limit": limit})
        return _Call("GET", "/tasks", _A_TASK_PAGE, params=params)

    @staticmethod
    def get_task(task_id: int) -> _Call[Task]:
        return _Call("GET", f"/tasks/{task_id}", _A_TASK)

    @staticmethod
    def cancel_task(task_id: int) -> _Call[Task]:
        return _Call("POST", f"/tasks/{task_id}/cancel", _A_TASK)


def _raise_for(response: httpx.Response) -> None:
    if response.is_success:
        return
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict) and "detail" in body:
        detail = body["detail"]
        message = detail if isinstance(detail, str) else json.dumps(detail)
        field_name = body.get("field") if isinstance(body.get("field"), str) else None
    else:
        message, field_name = response.text or response.reason_phrase, None
    raise ApiError(response.status_code, message, field_name, body)


def _read(call: _Call[T], response: httpx.Response) -> T:
    _raise_for(response)
    if call.adapter is None:
        return response.content  # type: ignore[return-value]  # the bytes endpoint
    if response.status_code == 204:
        return call.adapter.validate_python(None)
    return call.adapter.validate_python(response.json())


def _auth_headers(api_key: str | None) -> dict[str, str]:
    return {"X-API-Key": api_key} if api_key else {}


def _ws_url(base_url: str, fleet_id: int) -> str:
    base = base_url.rstrip("/")
    if base.startswith("https://"):
        return "wss://" + base[len("https://"):] + f"/fleets/{fleet_id}/stream"
    if base.startswith("http://"):
        return "ws://" + base[len("http://"):] + f"/fleets/{fleet_id}/stream"
    return base + f"/fleets/{fleet_id}/stream"


class Client:
    """Blocking client (httpx). Use as a context manager, or call `close()`."""

    def __init__(self, base_url: str, api_key: str | None = None, timeout: float = 10.0) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.timeout = timeout
        self._http = httpx.Client(base_url=self.base_url, headers=_auth_headers(api_key), timeout=timeout)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _run(self, call: _Call[T]) -> T:
        response = self._http.request(call.method, call.path, params=call.params, json=call.json, files=call.files,
                                      data=call.data, headers=call.headers)
        return _read(call, response)

    # -- health
    def healthz(self) -> Health:
        return self._run(_Calls.healthz())

    # -- layouts
    def create_layout(self, text: str, name: str | None = None) -> Layout:
        return self._run(_Calls.create_layout(text, name))

    def list_layouts(self) -> list[Layout]:
        return self._run(_Calls.list_layouts())

    def get_layout(self, layout_id: int) -> Layout:
        return self._run(_Calls.get_layout(layout_id))

    # -- policies
    def upload_policy(self, policy: str | Path | bytes, name: str | None = None, layout_id: int | None = None) -> Policy:
        """Upload a policy file (a path or its bytes)."""
        return self._run(_Calls.upload_policy(policy, name, layout_id))

    def list_policies(self) -> list[Policy]:
        return self._run(_Calls.list_policies())

    def get_policy(self, policy_id: int) -> Policy:
        return self._run(_Calls.get_policy(policy_id))

    def download_policy(self, policy_id: int) -> bytes:
        return self._run(_Calls.download_policy(policy_id))

    # -- training
    def create_training_run(
        self, strategy: str = "tl-cl", episodes: tuple[int, ...] | list[int] | None = None, *, layout_id: int | None = None,
        seed: int = 0, robots: int | None = None, humans: int | None = None, priorities: dict[str, Any] | None = None,
    ) -> TrainingRun:
        """`priorities`: e.g. ``{"length": 0.5, "safety": 0.5}`` (POST /training-runs; None: none)."""
        return self._run(_Calls.create_training_run(strategy, episodes, layout_id, seed, robots, humans, priorities))

    def list_training_runs(self) -> list[TrainingRun]:
        return self._run(_Calls.list_training_runs())

    def get_training_run(self, run_id: int) -> TrainingRun:
        return self._run(_Calls.get_training_run(run_id))

    def cancel_training_run(self, run_id: int) -> TrainingRun:
        return self._run(_Calls.cancel_training_run(run_id))

    def wait_training_run(self, run_id: int, timeout: float = 300.0, poll: float = 0.25) -> TrainingRun:
        """Poll until the run succeeded, failed or was cancelled; TimeoutError after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            run = self.get_training_run(run_id)
            if run.status in TRAINING_TERMINAL:
                return run
            if time.monotonic() > deadline:
                raise TimeoutError(f"training run {run_id} still {run.status} after {timeout} s")
            time.sleep(poll)

    # -- fleets
    def create_fleet(
        self, policy_id: int | None = None, robots: int = 3, humans: int = 2, *, layout_id: int | None = None,
        tick_rate_hz: float | None = None, seed: int = 0, planner: Planner = "qtable", priorities: dict[str, Any] | None = None,
    ) -> Fleet:
        """Start a fleet. Planner "qtable" needs `policy_id`; "pibt", "baseline", "gpibt" and "wppl" need `policy_id` or
        `layout_id`.
        `priorities` (the fields of POST /training-runs' priorities: length, safety, energy, min_dist, obstacles,
        human_weight) are the planner's route costs and the fleet's MinDist."""
        return self._run(_Calls.create_fleet(policy_id, robots, humans, layout_id, tick_rate_hz, seed, planner, priorities))

    def list_fleets(self) -> list[Fleet]:
        return self._run(_Calls.list_fleets())

    def get_fleet(self, fleet_id: int) -> Fleet:
        return self._run(_Calls.get_fleet(fleet_id))

    def stop_fleet(self, fleet_id: int) -> Fleet:
        """Stop ticking the fleet (for good, across restarts, until started); its tasks in flight go back to the queue (delivered ones are completed)."""
        return self._run(_Calls.stop_fleet(fleet_id))

    def start_fleet(self, fleet_id: int) -> Fleet:
        """Start a stopped fleet again, where it stopped."""
        return self._run(_Calls.start_fleet(fleet_id))

    def delete_fleet(self, fleet_id: int) -> None:
        """Delete a stopped fleet with its robots, tasks and their history (ApiError 409 if it is not stopped)."""
        self._run(_Calls.delete_fleet(fleet_id))

    def stream(self, fleet_id: int, *, open_timeout: float | None = None) -> Iterator[dict[str, Any]]:
        """The fleet's WebSocket messages (a `snapshot`, then one `tick` per tick) until the server closes.

        Stopping early: close the iterator (`contextlib.closing`) so the connection closes at once.
        """
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        headers = _auth_headers(self.api_key)
        with connect(_ws_url(self.base_url, fleet_id), additional_headers=headers, open_timeout=open_timeout or self.timeout,
                     max_size=None) as ws:
            try:
                for raw in ws:
                    message: dict[str, Any] = json.loads(raw)
                    if message.get("type") == "error":
                        raise ApiError(int(message.get("status", 404)), str(message.get("detail")), message.get("field"), message)
                    yield message
            except ConnectionClosed:
                return

    # -- tasks
    def create_task(self, fleet_id: int, desk: int, goal: int, priority: int = 0, *, idempotency_key: str | None = None) -> Task:
        return self._run(_Calls.create_task(fleet_id, desk, goal, priority, idempotency_key))

    def submit_tasks(self, tasks: Iterable[Mapping[str, Any]]) -> list[SubmittedTask]:
        """Queue 1 to 1,000 tasks in one request (POST /tasks/batch): all are stored, or none (ApiError 422
        naming each bad item, `body["errors"]`). Each task: `fleet_id`, `desk`, `goal`, optional `priority`
        and `idempotency_key` (a retried batch creates each keyed task once; `created` says which were new)."""
        return self._run(_Calls.submit_tasks(tasks)).tasks

    def list_tasks(
        self, *, status: str | list[str] | None = None, fleet_id: int | None = None, robot_id: int | None = None,
        created_after: datetime | None = None, created_before: datetime | None = None, cursor: str | None = None, limit: int = 50,
    ) -> TaskPage:
        return self._run(_Calls.list_tasks(status, fleet_id, robot_id, created_after, created_before, cursor, limit))

    def iter_tasks(self, **filters: Any) -> Iterator[Task]:
        """Every task matching `filters` (as `list_tasks`), following the cursor."""
        cursor: str | None = None
        while True:
            page = self.list_tasks(cursor=cursor, **filters)
            yield from page.items
            if page.next_cursor is None:
                return
            cursor = page.next_cursor

    def get_task(self, task_id: int) -> Task:
        """The task with its history (`events`)."""
        return self._run(_Calls.get_task(task_id))

    def cancel_task(self, task_id: int) -> Task:
        return self._run(_Calls.cancel_task(task_id))

    def wait(self, task_id: int, timeout: float = 60.0, poll: float = 0.1) -> Task:
        """Poll until the task is completed, cancelled or failed; TimeoutError after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            task = self.get_task(task_id)
            if task.done:
                return task
            if time.monotonic() > deadline:
                raise TimeoutError(f"task {task_id} still {task.status} after {timeout} s")
            time.sleep(poll)


class AsyncClient:
    """The same methods as `Client`, as coroutines (httpx.AsyncClient)."""

    def __init__(self, base_url: str, api_key: str | None = None, timeout: float = 10.0) -> None:
        self.base_url = base_url.rstrip("/")
        self.api_key = api_key
        self.timeout = timeout
        self._http = httpx.AsyncClient(base_url=self.base_url, headers=_auth_headers(api_key), timeout=timeout)

    async def close(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    async def _run(self, call: _Call[T]) -> T:
        response = await self._http.request(call.method, call.path, params=call.params, json=call.json, files=call.files,
                                            data=call.data, headers=call.headers)
        return _read(call, response)

    async def healthz(self) -> Health:
        return await self._run(_Calls.healthz())

    async def create_layout(self, text: str, name: str | None = None) -> Layout:
        return await self._run(_Calls.create_layout(text, name))

    async def list_layouts(self) -> list[Layout]:
        return await self._run(_Calls.list_layouts())

    async def get_layout(self, layout_id: int) -> Layout:
        return await self._run(_Calls.get_layout(layout_id))

    async def upload_policy(self, policy: str | Path | bytes, name: str | None = None, layout_id: int | None = None) -> Policy:
        return await self._run(_Calls.upload_policy(policy, name, layout_id))

    async def list_policies(self) -> list[Policy]:
        return await self._run(_Calls.list_policies())

    async def get_policy(self, policy_id: int) -> Policy:
        return await self._run(_Calls.get_policy(policy_id))

    async def download_policy(self, policy_id: int) -> bytes:
        return await self._run(_Calls.download_policy(policy_id))

    async def create_training_run(
        self, strategy: str = "tl-cl", episodes: tuple[int, ...] | list[int] | None = None, *, layout_id: int | None = None,
        seed: int = 0, robots: int | None = None, humans: int | None = None, priorities: dict[str, Any] | None = None,
    ) -> TrainingRun:
        """`priorities`: e.g. ``{"length": 0.5, "safety": 0.5}`` (POST /training-runs; None: none)."""
        return await self._run(_Calls.create_training_run(strategy, episodes, layout_id, seed, robots, humans, priorities))

    async def list_training_runs(self) -> list[TrainingRun]:
        return await self._run(_Calls.list_training_runs())

    async def get_training_run(self, run_id: int) -> TrainingRun:
        return await self._run(_Calls.get_training_run(run_id))

    async def cancel_training_run(self, run_id: int) -> TrainingRun:
        return await self._run(_Calls.cancel_training_run(run_id))

    async def create_fleet(
        self, policy_id: int | None = None, robots: int = 3, humans: int = 2, *, layout_id: int | None = None,
        tick_rate_hz: float | None = None, seed: int = 0, planner: Planner = "qtable", priorities: dict[str, Any] | None = None,
    ) -> Fleet:
        return await self._run(_Calls.create_fleet(policy_id, robots, humans, layout_id, tick_rate_hz, seed, planner, priorities))

    async def list_fleets(self) -> list[Fleet]:
        return await self._run(_Calls.list_fleets())

    async def get_fleet(self, fleet_id: int) -> Fleet:
        return await self._run(_Calls.get_fleet(fleet_id))

    async def stop_fleet(self, fleet_id: int) -> Fleet:
        return await self._run(_Calls.stop_fleet(fleet_id))

    async def start_fleet(self, fleet_id: int) -> Fleet:
        return await self._run(_Calls.start_fleet(fleet_id))

    async def delete_fleet(self, fleet_id: int) -> None:
        await self._run(_Calls.delete_fleet(fleet_id))

    async def stream(self, fleet_id: int) -> AsyncIterator[dict[str, Any]]:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        async with connect(_ws_url(self.base_url, fleet_id), additional_headers=_auth_headers(self.api_key), max_size=None) as ws:
            try:
                async for raw in ws:
                    message: dict[str, Any] = json.loads(raw)
                    if message.get("type") == "error":
                        raise ApiError(int(message.get("status", 404)), str(message.get("detail")), message.get("field"), message)
                    yield message
            except ConnectionClosed:
                return

    async def create_task(self, fleet_id: int, desk: int, goal: int, priority: int = 0, *, idempotency_key: str | None = None) -> Task:
        return await self._run(_Calls.create_task(fleet_id, desk, goal, priority, idempotency_key))

    async def submit_tasks(self, tasks: Iterable[Mapping[str, Any]]) -> list[SubmittedTask]:
        """`Client.submit_tasks` as a coroutine."""
        return (await self._run(_Calls.submit_tasks(tasks))).tasks

    async def list_tasks(
        self, *, status: str | list[str] | None = None, fleet_id: int | None = None, robot_id: int | None = None,
        created_after: datetime | None = None, created_before: datetime | None = None, cursor: str | None = None, limit: int = 50,
    ) -> TaskPage:
        return await self._run(_Calls.list_tasks(status, fleet_id, robot_id, created_after, created_before, cursor, limit))

    async def get_task(self, task_id: int) -> Task:
        return await self._run(_Calls.get_task(task_id))

    async def cancel_task(self, task_id: int) -> Task:
        return await self._run(_Calls.cancel_task(task_id))

    async def wait(self, task_id: int, timeout: float = 60.0, poll: float = 0.1) -> Task:
        deadline = time.monotonic() + timeout
        while True:
            task = await self.get_task(task_id)
            if task.done:
                return task
            if time.monotonic() > deadline:
                raise TimeoutError(f"task {task_id} still {task.status} after {timeout} s")
            await asyncio.sleep(poll)
