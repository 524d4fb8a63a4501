"""Tasks: accepting deliveries (idempotently), listing, history and cancellation.

A task is committed before the request is answered, so an accepted task
survives any crash. The fleet's runtime does the dispatching.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import json
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import orjson
from pydantic import TypeAdapter
from sqlalchemy import Connection, Integer, bindparam, insert, literal, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from api.db import Database, UtcDateTime, utcnow
from api.errors import Conflict, Invalid, NotFound, ServiceError
from api.models import FleetRow, LayoutRow, TaskEventRow, TaskRow
from api.schemas import (
    MAX_ID,
    TaskBatchItemOut,
    TaskCreate,
    TaskDetail,
    TaskEventOut,
    TaskOut,
    TaskPage,
)
from api.settings import Settings
from warehouse.fleet import CANCELLED, QUEUED, TASK_STATUSES, TERMINAL

if TYPE_CHECKING:
    import psycopg

    PgConnection = psycopg.Connection[Any]

log = logging.getLogger("api.tasks")

MAX_PAGE = 500


# The intake statements, built once (each request only binds its values; the compiled form is cached).
_STORED_COLUMNS = ["desk", "goal", "priority", "status", "attempts", "max_attempts", "idempotency_key", "request_hash",
                   "created_at", "updated_at"]
_TASK_IF_VALID = insert(TaskRow).from_select(
    [*_STORED_COLUMNS, "fleet_id"],
    select(*(bindparam(c, type_=TaskRow.__table__.c[c].type).label(c) for c in _STORED_COLUMNS), FleetRow.id)
    .join(LayoutRow, LayoutRow.id == FleetRow.layout_id)
    .where(FleetRow.id == bindparam("fleet_id"), LayoutRow.n_desks > bindparam("desk"), LayoutRow.n_goals > bindparam("goal")),
)
"""Stores the task only if its fleet exists and the desk and goal are on the fleet's layout."""
_INSERT_TASK = _TASK_IF_VALID.returning(TaskRow.id)
_INSERT_QUEUED_EVENT = insert(TaskEventRow).from_select(
    ["task_id", "status", "tick", "note", "at"],
    select(bindparam("task_id", type_=Integer), literal(QUEUED), FleetRow.tick, literal("accepted"), bindparam("at", type_=UtcDateTime()))
    .where(FleetRow.id == bindparam("fleet_id")),
)
"""The `queued` event at the fleet's tick."""
_STORED_TASK = _TASK_IF_VALID.returning(TaskRow.id, TaskRow.fleet_id).cte("stored_task")
_INSERT_TASK_AND_EVENT = insert(TaskEventRow).from_select(
    ["task_id", "status", "tick", "note", "at"],
    select(_STORED_TASK.c.id, literal(QUEUED), FleetRow.tick, literal("accepted"), bindparam("at", type_=UtcDateTime()))
    .select_from(_STORED_TASK)
    .join(FleetRow, FleetRow.id == _STORED_TASK.c.fleet_id),
).returning(TaskEventRow.task_id)
"""Both in one statement (PostgreSQL: an INSERT in a WITH clause), so one round trip to the server."""


def _request_hash(body: TaskCreate) -> str:
    return hashlib.sha256(json.dumps(body.model_dump(), sort_keys=True).encode()).hexdigest()


def create_task(db: Database, body: TaskCreate, settings: Settings, idempotency_key: str | None) -> tuple[TaskOut, bool]:
    """Store a queued task; returns (task, created). Same key and body: the first task; other body: 409.

    One short write transaction of two statements (see `store_tasks`); only when
    that inserts nothing is the reason looked up (404 or 422).
    """
    try:
        result = store_tasks(db, [(body, idempotency_key)], settings)[0]
    except IntegrityError:
        # Another request with the same key won the race (answer with its task), or the fleet was just deleted.
        if idempotency_key is not None:
            with db.read_engine.connect() as conn:
                existing = _by_key(conn, idempotency_key, _request_hash(body))
            if existing is not None:
                return existing, False
        result = _refused(db, body)
    if isinstance(result, BaseException):
        raise result
    return result


def store_tasks(
    db: Database, requests: list[tuple[TaskCreate, str | None]], settings: Settings, lock_timeout: float | None = None,
    pg: PgConnection | None = None,
) -> list[tuple[TaskOut, bool] | Exception]:
    """Store the queued tasks of `requests` (body, Idempotency-Key) in one transaction; one result each, in order.

    A result is (task, created) or the ServiceError that refuses the request (404, 409, 422). Each
    task is two statements: an INSERT … SELECT that stores it only if its fleet exists and the desk
    and goal are on the fleet's layout, and the `queued` event at the fleet's tick (on PostgreSQL one
    statement, and for a batch without Idempotency-Keys one statement for all; on SQLite such a batch
    is three statements). A repeated
    Idempotency-Key (also one repeated within `requests`) answers the first task. Raises what ends
    the whole transaction (DatabaseBusy past `lock_timeout` on SQLite, an IntegrityError when another
    process stored the same key meanwhile): nothing of it is stored then. `pg`: on PostgreSQL, a psycopg
    connection in autocommit to use instead of one from the pool (the intake threads keep their own).
    """
    results: list[tuple[TaskOut, bool] | ServiceError | None] = []
    now = utcnow()
    without_keys = all(key is None for _, key in requests)
    if db.engine.dialect.name == "postgresql" and without_keys:
        results.extend(_store_in_one_statement(db, [body for body, _ in requests], settings, now, pg))
    elif without_keys:
        with db.engine.connect() as conn:
            if lock_timeout is not None:
                conn.execution_options(warehouse_lock_timeout=lock_timeout)
            with conn.begin():
                results.extend(_store_batch_sqlite(conn, [body for body, _ in requests], settings, now))
    else:
        with db.engine.connect() as conn:
            if lock_timeout is not None:
                conn.execution_options(warehouse_lock_timeout=lock_timeout)
            with conn.begin():
                for body, key in requests:
                    try:
                        results.append(_store(conn, body, key, settings, now))
                    except ServiceError as exc:
                        results.append(exc)
    answers: list[tuple[TaskOut, bool] | Exception] = []  # nothing below may raise: the tasks are committed
    for (body, _), result in zip(requests, results, strict=True):
        if result is None:
            answers.append(_refused(db, body))
            continue
        if not isinstance(result, ServiceError) and result[1]:
            task = result[0]
            log.info(
                "task %s queued on fleet %s: desk %s to goal %s, priority %s", task.id, body.fleet_id, body.desk, body.goal,
                body.priority, extra={"fleet_id": body.fleet_id, "task_id": task.id, "status": QUEUED},
            )
        answers.append(result)
    return answers


# PostgreSQL: every task of a batch without Idempotency-Keys, and its `queued` event, in one statement (one
# round trip, its own transaction). Ids are drawn from the tasks' sequence for the requests that pass the
# checks, so that each answer finds its task; the refused ones are those without an id. Run through psycopg
# directly (the intake's own connection, see api.services.intake): its text never changes, so it is prepared
# on the server once per connection, and nothing of SQLAlchemy's per-statement work is on this path.
_STORE_BATCH = """
WITH request AS (
    SELECT r.ord, r.fleet_id, r.desk, r.goal, r.priority, r.request_hash, nextval(pg_get_serial_sequence('tasks', 'id')) AS id
    FROM unnest(CAST(%(fleet_ids)s AS integer[]), CAST(%(desks)s AS integer[]), CAST(%(goals)s AS integer[]),
                CAST(%(priorities)s AS integer[]), CAST(%(hashes)s AS varchar[]))
         WITH ORDINALITY AS r(fleet_id, desk, goal, priority, request_hash, ord)
    JOIN fleets ON fleets.id = r.fleet_id
    JOIN layouts ON layouts.id = fleets.layout_id
    WHERE layouts.n_desks > r.desk AND layouts.n_goals > r.goal
), stored AS (
    INSERT INTO tasks (id, fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash,
                       created_at, updated_at)
    SELECT id, fleet_id, desk, goal, priority, %(queued)s, 0, %(max_attempts)s, NULL, request_hash, %(now)s, %(now)s FROM request
    RETURNING id, fleet_id
), queued_events AS (
    INSERT INTO task_events (task_id, status, tick, note, at)
    SELECT stored.id, %(queued)s, fleets.tick, 'accepted', %(now)s FROM stored JOIN fleets ON fleets.id = stored.fleet_id
)
SELECT ord, id FROM request
"""


def _queued_task(task_id: int, body: TaskCreate, settings: Settings, now: datetime) -> TaskOut:
    """The answer for a task just stored from `body` by a batch statement (built, not validated: every field
    comes from a validated body, the settings or the statement)."""
    return TaskOut.model_construct(
        id=task_id, fleet_id=body.fleet_id, desk=body.desk, goal=body.goal, priority=body.priority, status=QUEUED,
        robot_id=None, robot_index=None, attempts=0, max_attempts=settings.max_attempts, error=None,
        created_at=now, updated_at=now, finished_at=None,
    )


@contextmanager
def _psycopg(db: Database, pg: PgConnection | None) -> Iterator[PgConnection]:
    """`pg`, or else a pooled connection's psycopg connection (autocommit) for as long as the block runs."""
    if pg is not None:
        yield pg
        return
    with db.statement_engine.connect() as conn:
        yield conn.connection.driver_connection  # type: ignore[misc]


def _store_in_one_statement(
    db: Database, bodies: list[TaskCreate], settings: Settings, now: datetime, pg: PgConnection | None,
) -> list[tuple[TaskOut, bool] | None]:
    hashes = [_request_hash(body) for body in bodies]
    params = {
        "fleet_ids": [b.fleet_id for b in bodies], "desks": [b.desk for b in bodies], "goals": [b.goal for b in bodies],
        "priorities": [b.priority for b in bodies], "hashes": hashes, "queued": QUEUED, "max_attempts": settings.max_attempts, "now": now,
    }
    with _psycopg(db, pg) as conn, conn.cursor() as cur:  # autocommit: the statement is its own transaction
        cur.execute(_STORE_BATCH, params, prepare=pg is not None)
        ids: dict[int, int] = {ord_: task_id for ord_, task_id in cur.fetchall()}
    return _batch_results(bodies, [ids.get(i) for i in range(1, len(bodies) + 1)], settings, now)


def _batch_results(bodies: list[TaskCreate], ids: list[int | None], settings: Settings, now: datetime,
                   ) -> list[tuple[TaskOut, bool] | None]:
    """A batch statement's answers: each body's stored task (created), or None where `ids` has none."""
    return [None if task_id is None else (_queued_task(task_id, body, settings, now), True)
            for body, task_id in zip(bodies, ids, strict=True)]


# SQLite: a batch without Idempotency-Keys in three statements, whatever its size, inside the transaction
# that holds the write lock (so no other writer inserts meanwhile): the largest task id, the tasks that pass
# the checks with ids of their own (that id plus their place in the batch), and their `queued` events.
_MAX_TASK_ID = text("SELECT coalesce(max(id), 0) FROM tasks")
_STORE_BATCH_SQLITE = text("""
INSERT INTO tasks (id, fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash,
                   created_at, updated_at)
SELECT :base + r.key + 1, fleets.id, json_extract(r.value, '$[1]'), json_extract(r.value, '$[2]'), json_extract(r.value, '$[3]'),
       :queued, 0, :max_attempts, NULL, json_extract(r.value, '$[4]'), :now, :now
FROM json_each(:batch) AS r
JOIN fleets ON fleets.id = json_extract(r.value, '$[0]')
JOIN layouts ON layouts.id = fleets.layout_id
WHERE layouts.n_desks > json_extract(r.value, '$[1]') AND layouts.n_goals > json_extract(r.value, '$[2]')
RETURNING id
""").bindparams(bindparam("now", type_=UtcDateTime()))
_QUEUED_EVENTS_SQLITE = text("""
INSERT INTO task_events (task_id, status, tick, note, at)
SELECT tasks.id, :queued, fleets.tick, 'accepted', :now FROM tasks JOIN fleets ON fleets.id = tasks.fleet_id WHERE tasks.id > :base
ORDER BY tasks.id
""").bindparams(bindparam("now", type_=UtcDateTime()))


def _store_batch_sqlite(conn: Connection, bodies: list[TaskCreate], settings: Settings, now: datetime) -> list[tuple[TaskOut, bool] | None]:
    base = int(conn.scalar(_MAX_TASK_ID) or 0)
    batch = json.dumps([[b.fleet_id, b.desk, b.goal, b.priority, _request_hash(b)] for b in bodies])
    stored = set(conn.scalars(_STORE_BATCH_SQLITE, {"base": base, "batch": batch, "queued": QUEUED, "max_attempts": settings.max_attempts,
                                                    "now": now}))
    if stored:
        conn.execute(_QUEUED_EVENTS_SQLITE, {"base": base, "queued": QUEUED, "now": now})
    ids = [base + i if base + i in stored else None for i in range(1, len(bodies) + 1)]
    return _batch_results(bodies, ids, settings, now)


def _store(conn: Connection, body: TaskCreate, key: str | None, settings: Settings, now: datetime) -> tuple[TaskOut, bool] | None:
    """One task of `store_tasks` (None: not stored, its fleet, desk or goal does not exist)."""
    digest = _request_hash(body)
    if key is not None:
        if not key or len(key) > 200:
            raise Invalid("must be 1 to 200 characters", field="Idempotency-Key")
        existing = _by_key(conn, key, digest)
        if existing is not None:
            return existing, False
    values: dict[str, Any] = {
        "fleet_id": body.fleet_id, "desk": body.desk, "goal": body.goal, "priority": body.priority, "status": QUEUED,
        "attempts": 0, "max_attempts": settings.max_attempts, "idempotency_key": key, "request_hash": digest,
        "created_at": now, "updated_at": now,
    }
    if conn.dialect.name == "postgresql":
        task_id = conn.scalar(_INSERT_TASK_AND_EVENT, {**values, "at": now})
        if task_id is None:
            return None
    else:
        task_id = conn.scalar(_INSERT_TASK, values)
        if task_id is None:
            return None
        conn.execute(_INSERT_QUEUED_EVENT, {"task_id": task_id, "fleet_id": body.fleet_id, "at": now})
    return TaskOut.model_validate({"id": task_id, "robot_id": None, "robot_index": None, "error": None, "finished_at": None, **values}), True


def _refused(db: Database, body: TaskCreate) -> Exception:
    """Why a task for `body` was not stored (a RuntimeError, a 500, if no reason is found: it raced a delete).

    Never raises: it runs after the commit of the tasks stored beside it, which must not be stored again.
    """
    try:
        with db.session(read_only=True) as s:
            _refusal(s, body)
    except Exception as exc:  # the reason (404, 422), or the database error that kept it from being read
        return exc
    return RuntimeError("the task was not stored, and no reason was found")  # pragma: no cover - raced with a delete and a re-create


def _refusal(session: Session, body: TaskCreate) -> None:
    """Raise the reason a task for `body` cannot be stored: no such fleet, or no such desk or goal on its layout."""
    fleet = session.get(FleetRow, body.fleet_id)
    if fleet is None:
        raise NotFound(f"no fleet with id {body.fleet_id}", field="fleet_id")
    layout = session.get(LayoutRow, fleet.layout_id)
    assert layout is not None
    if body.desk >= layout.n_desks:
        raise Invalid(f"desk {body.desk} does not exist: the layout has {layout.n_desks} desks, numbered 0 to {layout.n_desks - 1}", field="desk")
    if body.goal >= layout.n_goals:
        raise Invalid(f"goal {body.goal} does not exist: the layout has {layout.n_goals} goals, numbered 0 to {layout.n_goals - 1}", field="goal")


def _by_key(conn: Connection, key: str, digest: str) -> TaskOut | None:
    task = conn.execute(_BY_KEY, {"key": key}).mappings().first()
    if task is None:
        return None
    if task["request_hash"] != digest:
        raise Conflict("this Idempotency-Key was already used for a different request", field="Idempotency-Key", task_id=task["id"])
    return TaskOut.model_validate(task)


def get_task_row(session: Session, task_id: int) -> TaskRow:
    task = session.get(TaskRow, task_id)
    if task is None:
        raise NotFound(f"no task with id {task_id}", field="task_id")
    return task


_TASK_COLUMNS = [TaskRow.__table__.c[name] for name in TaskOut.model_fields]
_EVENT_COLUMNS = [TaskEventRow.__table__.c[name] for name in TaskEventOut.model_fields]
_BY_KEY = select(*_TASK_COLUMNS, TaskRow.request_hash).where(TaskRow.idempotency_key == bindparam("key"))
_EVENT_LABELS = {name: f"event_{name}" for name in TaskEventOut.model_fields}
_DETAILS = (
    select(*_TASK_COLUMNS, *(c.label(_EVENT_LABELS[c.name]) for c in _EVENT_COLUMNS), TaskEventRow.id.label("event_id"))
    .outerjoin(TaskEventRow, TaskEventRow.task_id == TaskRow.id)
    .where(TaskRow.id.in_(bindparam("ids", expanding=True)))
    .order_by(TaskRow.id, TaskEventRow.id)
)
"""Tasks and their events in one statement (one row per event): one snapshot on every database, in any isolation."""


_PG_DETAILS = (
    f"SELECT {', '.join(f't.{name}' for name in TaskOut.model_fields)}, e.id, {', '.join(f'e.{name}' for name in TaskEventOut.model_fields)} "
    "FROM tasks AS t LEFT JOIN task_events AS e ON e.task_id = t.id WHERE t.id = ANY(CAST(%(ids)s AS integer[])) ORDER BY t.id, e.id"
)
"""The same on PostgreSQL through psycopg: one text for any number of ids (an array), so prepared once per connection."""
_N_TASK = len(TaskOut.model_fields)


def task_details(db: Database, task_ids: list[int], pg: PgConnection | None = None) -> list[TaskDetail | NotFound]:
    """Each task with its events (or NotFound), read by one plain SELECT (no ORM objects: this is on the
    intake path), so from one snapshot; on PostgreSQL outside a transaction (one round trip, no BEGIN),
    through psycopg (`pg`, or a pooled connection's)."""
    tasks: dict[int, dict[str, Any]] = {}
    unique = list(dict.fromkeys(task_ids))
    if db.engine.dialect.name == "postgresql":
        with _psycopg(db, pg) as conn, conn.cursor() as cur:
            cur.execute(_PG_DETAILS, {"ids": unique}, prepare=pg is not None)
            rows = cur.fetchall()
        for row in rows:
            task = tasks.get(row[0])
            if task is None:
                task = tasks[row[0]] = dict(zip(TaskOut.model_fields, row[:_N_TASK], strict=True)) | {"events": []}
                for name in ("created_at", "updated_at", "finished_at"):
                    if task[name] is not None:
                        task[name] = task[name].astimezone(UTC)
            if row[_N_TASK] is not None:
                event = dict(zip(TaskEventOut.model_fields, row[_N_TASK + 1:], strict=True))
                event["at"] = event["at"].astimezone(UTC)
                task["events"].append(event)
    else:
        with db.statement_engine.connect() as sa_conn:
            for row in sa_conn.execute(_DETAILS, {"ids": unique}).mappings():
                task = tasks.get(row["id"])
                if task is None:
                    task = tasks[row["id"]] = {name: row[name] for name in TaskOut.model_fields} | {"events": []}
                if row["event_id"] is not None:
                    task["events"].append({name: row[label] for name, label in _EVENT_LABELS.items()})
    details = {task_id: TaskDetail.model_validate(task) for task_id, task in tasks.items()}
    return [details.get(task_id) or NotFound(f"no task with id {task_id}", field="task_id") for task_id in task_ids]


def encode_cursor(last_id: int) -> str:
    return base64.urlsafe_b64encode(json.dumps({"after": last_id}).encode()).decode().rstrip("=")


def decode_cursor(cursor: str) -> int:
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        value = json.loads(raw)["after"]
    except (binascii.Error, ValueError, KeyError, TypeError, UnicodeDecodeError, RecursionError):
        raise Invalid("not a cursor this service issued", field="cursor") from None
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_ID:
        raise Invalid("not a cursor this service issued", field="cursor")
    return value


def _utc_bound(value: datetime, name: str) -> datetime | bool:
    """`value` in UTC; or, when UTC cannot hold it (beyond year 1 or 9999), whether it lies after every timestamp."""
    if value.tzinfo is None:
        raise Invalid("must include a timezone (e.g. 2024-01-01T00:00:00Z)", field=name)
    try:
        return value.astimezone(UTC)
    except OverflowError:
        return value.year > 1


def list_tasks(
    session: Session,
    *,
    status: list[str] | None = None,
    fleet_id: int | None = None,
    robot_id: int | None = None,
    created_after: datetime | None = None,
    created_before: datetime | None = None,
    cursor: str | None = None,
    limit: int = 50,
) -> TaskPage:
    """Tasks oldest first, filtered; `next_cursor` continues after the last one returned."""
    if not 1 <= limit <= MAX_PAGE:
        raise Invalid(f"must be between 1 and {MAX_PAGE}", field="limit")
    after_id = decode_cursor(cursor) if cursor else None  # an empty cursor is the first page
    query = select(TaskRow)
    if status:
        wanted = [s for part in status for s in part.split(",") if s]
        unknown = [s for s in wanted if s not in TASK_STATUSES]
        if unknown:
            raise Invalid(f"unknown status {unknown[0]!r} (expected one of {', '.join(TASK_STATUSES)})", field="status")
        query = query.where(TaskRow.status.in_(wanted))
    if fleet_id is not None:
        query = query.where(TaskRow.fleet_id == fleet_id)
    if robot_id is not None:
        query = query.where(TaskRow.robot_id == robot_id)
    if created_after is not None:
        after = _utc_bound(created_after, "created_after")
        if after is True:  # after the end of time: nothing
            return TaskPage(items=[], next_cursor=None)
        if isinstance(after, datetime):
            query = query.where(TaskRow.created_at >= after)
    if created_before is not None:
        before = _utc_bound(created_before, "created_before")
        if before is False:  # before the start of time: nothing
            return TaskPage(items=[], next_cursor=None)
        if isinstance(before, datetime):
            query = query.where(TaskRow.created_at < before)
    if after_id is not None:
        query = query.where(TaskRow.id > after_id)
    rows = list(session.scalars(query.order_by(TaskRow.id).limit(limit + 1)))
    more = len(rows) > limit
    rows = rows[:limit]
    return TaskPage(items=[TaskOut.model_validate(r) for r in rows], next_cursor=encode_cursor(rows[-1].id) if more and rows else None)


def cancel_task(session: Session, task_id: int) -> TaskRow:
    """Cancel a task that has not finished; a finished one answers 409."""
    task = get_task_row(session, task_id)
    if task.status == CANCELLED:
        return task
    if task.status in TERMINAL:
        raise Conflict(f"task {task_id} is already {task.status}", field="status")
    fleet_tick = session.scalar(select(FleetRow.tick).where(FleetRow.id == task.fleet_id)) or 0
    now = utcnow()
    previous = task.status
    result = session.execute(
        update(TaskRow)
        .where(TaskRow.id == task_id, TaskRow.status.not_in(TERMINAL))
        .values(status=CANCELLED, updated_at=now, finished_at=now)
        .execution_options(synchronize_session=False)
    )
    if getattr(result, "rowcount", 1) != 1:
        session.rollback()
        task = get_task_row(session, task_id)
        if task.status == CANCELLED:
            return task
        raise Conflict(f"task {task_id} is already {task.status}", field="status")
    session.add(TaskEventRow(task_id=task_id, status=CANCELLED, tick=fleet_tick, robot_index=task.robot_index, note=f"cancelled while {previous}", at=now))
    session.commit()
    log.info("task %s cancelled while %s", task_id, previous, extra={"fleet_id": task.fleet_id, "task_id": task_id, "status": CANCELLED})
    session.refresh(task)
    return task


# ---------------------------------------------------------------- bulk intake (POST /tasks/batch)
class BatchRefused(ServiceError):
    """Some items of a batch cannot be stored (422): nothing of it is. `errors`: one per bad item."""

    status_code = 422

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        first = errors[0]
        more = f" ({len(errors)} items are bad; nothing was stored)" if len(errors) > 1 else " (nothing was stored)"
        super().__init__(first["message"] + more, field=first["field"], errors=errors)


BatchItem = tuple[TaskCreate, str | None]
"""A task of a batch and its idempotency key."""

_FLEET_LIMITS = (
    select(FleetRow.id, FleetRow.tick, LayoutRow.n_desks, LayoutRow.n_goals)
    .join(LayoutRow, LayoutRow.id == FleetRow.layout_id)
    .where(FleetRow.id.in_(bindparam("ids", expanding=True)))
)
_BY_KEYS = select(*_TASK_COLUMNS, TaskRow.request_hash, TaskRow.idempotency_key).where(
    TaskRow.idempotency_key.in_(bindparam("keys", expanding=True)))
_INSERT_BATCH = insert(TaskRow).returning(TaskRow.id, sort_by_parameter_order=True)
_INSERT_BATCH_EVENTS = insert(TaskEventRow)
_INSERT_BATCH_SQLITE = (
    "INSERT INTO tasks (id, fleet_id, desk, goal, priority, status, attempts, max_attempts, idempotency_key, request_hash, created_at, "
    "updated_at) VALUES (?, ?, ?, ?, ?, ?, 0, ?, ?, ?, ?, ?)"
)
_INSERT_BATCH_EVENTS_SQLITE = "INSERT INTO task_events (task_id, status, tick, robot_index, note, at) VALUES (?, ?, ?, NULL, 'accepted', ?)"
BATCH_ATTEMPTS = 3
"""Transactions a batch may take: another process storing one of its keys, or deleting its fleet, meanwhile ends one."""


def _insert_batch(conn: Connection, rows: list[tuple[TaskCreate, str | None, str]], ticks: dict[int, int], settings: Settings,
                  now: datetime) -> list[int]:
    """Insert the tasks of `rows` (body, key, request hash) and their `queued` events; their ids, in order.

    SQLite: inside the transaction that holds the write lock, so ids follow the largest one, and two
    plain executemany statements (no RETURNING, no per-row SQL compilation). PostgreSQL: ids from the
    sequence (other processes insert meanwhile), one multi-row INSERT … RETURNING per page of rows.
    """
    if conn.dialect.name == "sqlite":
        stamp = now.astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S.%f")  # as SQLAlchemy stores a DateTime on SQLite
        base = int(conn.scalar(_MAX_TASK_ID) or 0)
        ids = list(range(base + 1, base + 1 + len(rows)))
        cursor = conn.connection.driver_connection.cursor()  # type: ignore[union-attr]
        try:
            cursor.executemany(_INSERT_BATCH_SQLITE, [
                (task_id, b.fleet_id, b.desk, b.goal, b.priority, QUEUED, settings.max_attempts, key, digest, stamp, stamp)
                for task_id, (b, key, digest) in zip(ids, rows, strict=True)])
            cursor.executemany(_INSERT_BATCH_EVENTS_SQLITE, [
                (task_id, QUEUED, ticks[b.fleet_id], stamp) for task_id, (b, _, _) in zip(ids, rows, strict=True)])
        finally:
            cursor.close()
        return ids
    values = [{"fleet_id": b.fleet_id, "desk": b.desk, "goal": b.goal, "priority": b.priority, "status": QUEUED, "attempts": 0,
               "max_attempts": settings.max_attempts, "idempotency_key": key, "request_hash": digest, "created_at": now, "updated_at": now}
              for b, key, digest in rows]
    ids = list(conn.execute(_INSERT_BATCH, values).scalars())
    conn.execute(_INSERT_BATCH_EVENTS, [
        {"task_id": task_id, "status": QUEUED, "tick": ticks[b.fleet_id], "robot_index": None, "note": "accepted", "at": now}
        for task_id, (b, _, _) in zip(ids, rows, strict=True)])
    return ids


def _hash_of(body: TaskCreate) -> str:
    """`_request_hash` of `body`: the same text (json.dumps of its integer fields, sorted), written directly on the bulk path."""
    text_ = f'{{"desk": {int(body.desk)}, "fleet_id": {int(body.fleet_id)}, "goal": {int(body.goal)}, "priority": {int(body.priority)}}}'
    return hashlib.sha256(text_.encode()).hexdigest()


_BATCH_FIELDS = tuple(TaskBatchItemOut.model_fields)
_MISSING = object()
_DATETIME_JSON: TypeAdapter[datetime | None] = TypeAdapter(datetime | None)


def batch_answer_json(stored: list[tuple[TaskOut, bool]]) -> bytes:
    """POST /tasks/batch's answer (`TaskBatchOut`) as JSON: the text pydantic writes for it, built from plain
    values (each distinct time written by pydantic once) rather than one model per task."""
    times: dict[datetime | None, Any] = {}

    def when(value: datetime | None) -> Any:
        text_ = times.get(value, _MISSING)
        if text_ is _MISSING:
            text_ = times[value] = _DATETIME_JSON.dump_python(value, mode="json")
        return text_

    items = []
    for task, created in stored:
        values = task.__dict__
        item = {name: values.get(name) for name in _BATCH_FIELDS}
        item["created_at"], item["updated_at"], item["finished_at"] = when(task.created_at), when(task.updated_at), when(task.finished_at)
        item["created"] = created
        items.append(item)
    return orjson.dumps({"tasks": items})


def _item_error(index: int, field: str, status: int, message: str) -> dict[str, Any]:
    return {"index": index, "field": f"tasks.{index}.{field}", "status": status, "message": message}


def store_batch(db: Database, items: list[BatchItem], settings: Settings) -> list[tuple[TaskOut, bool]]:
    """Store every task of `items` in one transaction, or none: (task, created) per item, in order.

    Each item is checked as POST /tasks checks one (its fleet exists, its desk and goal are on the
    fleet's layout, its idempotency key was not used for another body, within the batch either); any
    bad item raises BatchRefused naming each bad item's index and field, and nothing is stored. An item
    whose key names a stored task with the same body answers that task (created False), as does a
    second item of the batch with the first's key and body. A transaction that another process ended
    (it stored one of the keys, or deleted a fleet, meanwhile) is tried again from the checks.
    """
    for attempt in range(BATCH_ATTEMPTS):
        try:
            return _store_batch_once(db, items, settings)
        except IntegrityError:
            if attempt == BATCH_ATTEMPTS - 1:
                raise
            log.info("a batch of %d tasks met a concurrent change; checking it again", len(items))
    raise AssertionError("unreachable")  # pragma: no cover


def _store_batch_once(db: Database, items: list[BatchItem], settings: Settings) -> list[tuple[TaskOut, bool]]:
    now = utcnow()
    digests = [_hash_of(body) for body, _ in items]
    with db.engine.connect() as conn, conn.begin():
        fleets = {row.id: row for row in conn.execute(_FLEET_LIMITS, {"ids": sorted({body.fleet_id for body, _ in items})})}
        keys = sorted({key for _, key in items if key is not None})
        existing = {row["idempotency_key"]: row for row in conn.execute(_BY_KEYS, {"keys": keys}).mappings()} if keys else {}
        errors: list[dict[str, Any]] = []
        first_with_key: dict[str, int] = {}
        replays: dict[int, TaskOut | int] = {}  # item -> the stored task it repeats, or the earlier item it repeats
        for i, ((body, key), digest) in enumerate(zip(items, digests, strict=True)):
            fleet = fleets.get(body.fleet_id)
            if fleet is None:
                errors.append(_item_error(i, "fleet_id", 404, f"no fleet with id {body.fleet_id}"))
                continue
            if body.desk >= fleet.n_desks:
                errors.append(_item_error(i, "desk", 422, f"desk {body.desk} does not exist: the layout has {fleet.n_desks} desks, "
                                                         f"numbered 0 to {fleet.n_desks - 1}"))
                continue
            if body.goal >= fleet.n_goals:
                errors.append(_item_error(i, "goal", 422, f"goal {body.goal} does not exist: the layout has {fleet.n_goals} goals, "
                                                         f"numbered 0 to {fleet.n_goals - 1}"))
                continue
            if key is None:
                continue
            stored = existing.get(key)
            if stored is not None:
                if stored["request_hash"] != digest:
                    errors.append(_item_error(i, "idempotency_key", 409, f"idempotency key {key!r} was already used for a different "
                                                                         f"request (task {stored['id']})"))
                else:
                    replays[i] = TaskOut.model_validate(stored)
                continue
            earlier = first_with_key.setdefault(key, i)
            if earlier != i:
                if digests[earlier] != digest:
                    errors.append(_item_error(i, "idempotency_key", 409, f"idempotency key {key!r} is used by item {earlier} of this "
                                                                         "batch for a different task"))
                else:
                    replays[i] = earlier
        if errors:
            conn.rollback()
            raise BatchRefused(errors)
        new = [i for i in range(len(items)) if i not in replays]
        ids = _insert_batch(conn, [(items[i][0], items[i][1], digests[i]) for i in new],
                            {fid: row.tick for fid, row in fleets.items()}, settings, now) if new else []
    answers: list[tuple[TaskOut, bool] | None] = [None] * len(items)
    for i, task_id in zip(new, ids, strict=True):
        answers[i] = (_queued_task(task_id, items[i][0], settings, now), True)
    for i, replay in replays.items():
        if isinstance(replay, int):
            first = answers[replay]
            assert first is not None
            answers[i] = (first[0], False)
        else:
            answers[i] = (replay, False)
    log.info("a batch of %d tasks stored: %d new, %d replays", len(items), len(new), len(replays),
             extra={"fleet_id": items[0][0].fleet_id})
    return [a for a in answers if a is not None]
