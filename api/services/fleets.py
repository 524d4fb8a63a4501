"""Fleets: creating one (rows first, then its runtime thread) and reading its state back from the database."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import timedelta
from typing import TYPE_CHECKING, Any, cast

import orjson
from sqlalchemy import bindparam, delete, func, insert, select, update
from sqlalchemy.orm import Session

from api.db import Database, utcnow
from api.errors import Conflict, Invalid, NotFound
from api.models import Base, FleetRow, LayoutRow, RobotRow, TaskEventRow, TaskRow
from api.schemas import (
    FleetCreate,
    FleetDetail,
    FleetOut,
    FleetRoute,
    FleetStatus,
    FleetTotals,
    RobotOut,
)
from api.services.layouts import get_layout
from api.services.policies import get_policy
from api.services.priorities import stored_priorities
from api.settings import Settings
from warehouse.fleet import COMPLETED, IDLE, IN_FLIGHT, PLANNERS, RETURNING, TASK_STATUSES, Planner
from warehouse.layout import parse_layout
from warehouse.path_metrics import MIN_DIST
from warehouse.route import Priorities

ROBOT_STATE_FIELDS = ("cell", "task_id", "last_action", "best_distance", "stall", "moves", "waits", "fallbacks", "step_asides",
                      "deliveries", "collisions", "index")
"""The fields of each robot's entry in `FleetRow.robot_state`, in order."""


def robot_state_values(fleet: FleetRow) -> list[list[Any]] | None:
    """Every robot's state of the fleet's last written tick (`FleetRow.robot_state`), in index order; None when the
    fleet row holds none (the robot rows are the newest) or it does not fit the fleet's robots."""
    text = fleet.robot_state
    if not text:
        return None
    values = orjson.loads(text)
    if not isinstance(values, list) or len(values) != fleet.n_robots or any(len(v) != len(ROBOT_STATE_FIELDS) for v in values):
        return None
    return values


@dataclass(frozen=True, slots=True)
class LiveRobot:
    """A robot as last written: its row, with the motion and counters of `FleetRow.robot_state` when newer."""

    id: int
    index: int
    home_desk: int
    cell: int
    task_id: int | None
    moves: int
    waits: int
    fallbacks: int
    step_asides: int
    deliveries: int
    collisions: int


def live_robots(session: Session, fleet: FleetRow) -> list[LiveRobot]:
    """The fleet's robots in index order, each as its last written tick left it (see `FleetRow.robot_state`)."""
    rows = session.execute(  # plain columns, no ORM objects: a fleet may have thousands of robots
        select(RobotRow.id, RobotRow.index, RobotRow.home_desk, RobotRow.cell, RobotRow.task_id, RobotRow.moves, RobotRow.waits,
               RobotRow.fallbacks, RobotRow.step_asides, RobotRow.deliveries, RobotRow.collisions)
        .where(RobotRow.fleet_id == fleet.id).order_by(RobotRow.index)
    ).all()
    state = robot_state_values(fleet)
    if state is None or len(state) != len(rows):
        return [LiveRobot(*r) for r in rows]
    # The task is the row's (written with every task change); where the robot stands and its counters are the state's.
    return [LiveRobot(r[0], r[1], r[2], v[0], r[4], v[5], v[6], v[7], v[8], v[9], v[10]) for r, v in zip(rows, state, strict=True)]


if TYPE_CHECKING:
    from api.services.fleet_runtime import FleetManager

RUNNING, STOPPED, ERROR = "running", "stopped", "error"
FLEET_STATUSES = (RUNNING, STOPPED, ERROR)
STOP_NOTE = "re-queued: its fleet was stopped"
STOP_DONE_NOTE = "completed: its object was delivered; the robot's return to its desk was cut short by a stop"


def create_fleet(session: Session, body: FleetCreate, settings: Settings, owner: str) -> FleetRow:
    """Validate and store a fleet owned (leased) by this process. Commits."""
    layout, policy_id = _layout_and_policy(session, body)
    if body.robots > layout.n_robot_starts:
        raise Invalid(f"{body.robots} robots but the layout has {layout.n_robot_starts} robot start cells ('R')", field="robots")
    if body.humans > layout.n_human_starts:
        raise Invalid(f"{body.humans} humans but the layout has {layout.n_human_starts} human start cells ('H')", field="humans")
    lay = parse_layout(layout.text)
    priorities = stored_priorities(body.priorities)
    now = utcnow()
    fleet = FleetRow(priorities=priorities,
        layout_id=layout.id, policy_id=policy_id, planner=body.planner, n_robots=body.robots, n_humans=body.humans,
        tick_rate_hz=body.tick_rate_hz, seed=body.seed, status="running", tick=0,
        humans=[lay.index(c) for c in lay.human_starts[: body.humans]], owner=owner,
        lease_until=now + timedelta(seconds=settings.lease_seconds), created_at=now, updated_at=now,
    )
    session.add(fleet)
    session.flush()
    for i in range(body.robots):
        session.add(RobotRow(fleet_id=fleet.id, index=i, home_desk=i % layout.n_desks, cell=lay.index(lay.robot_starts[i])))
    session.commit()
    return fleet


def stop_fleet(db: Database, fleets: FleetManager, fleet_id: int) -> None:
    """Stop a fleet (running or in error); stopping a stopped fleet changes nothing.

    One transaction: the fleet becomes `stopped` and is released (no process
    takes it over, across restarts too), its tasks in flight go back to
    `queued` with their attempt given back (a stop is not the task's failure),
    each with an event, and its robots let go of them where they stand. A
    task whose robot was already on its way back (`returning`) has had its
    object delivered: it is completed rather than re-queued, so that nothing
    is delivered twice. Then this process's thread of the fleet, if any,
    ends; a thread elsewhere ends at its next write, which the fleet row
    refuses.
    """
    now = utcnow()
    with db.transaction() as s:
        # The fleet row first, as a fleet's tick does: the two never deadlock on PostgreSQL.
        result = s.execute(
            update(FleetRow).where(FleetRow.id == fleet_id, FleetRow.status != STOPPED)
            .values(status=STOPPED, owner=None, lease_until=None, updated_at=now)
        )
        if getattr(result, "rowcount", 0) != 1:
            get_fleet_row(s, fleet_id)  # 404 when there is none; otherwise it was stopped already
        else:
            tick = s.scalar(select(FleetRow.tick).where(FleetRow.id == fleet_id)) or 0
            in_flight = s.execute(
                select(TaskRow.id, TaskRow.status, TaskRow.attempts, TaskRow.robot_index)
                .where(TaskRow.fleet_id == fleet_id, TaskRow.status.in_(IN_FLIGHT))
            ).all()
            events = []
            for task_id, status, attempts, robot_index in in_flight:
                if status == RETURNING:
                    s.execute(
                        update(TaskRow).where(TaskRow.id == task_id, TaskRow.status == status)
                        .values(status=COMPLETED, finished_at=now, updated_at=now)
                    )
                    events.append({"task_id": task_id, "status": COMPLETED, "tick": tick, "robot_index": robot_index,
                                   "note": STOP_DONE_NOTE, "at": now})
                    continue
                s.execute(
                    update(TaskRow).where(TaskRow.id == task_id, TaskRow.status == status)
                    .values(status="queued", robot_id=None, robot_index=None, attempts=max(0, attempts - 1), updated_at=now)
                )
                events.append({"task_id": task_id, "status": "queued", "tick": tick, "robot_index": robot_index,
                               "note": f"{STOP_NOTE} while {status}", "at": now})
            if events:
                s.execute(insert(TaskEventRow), events)
            fleet_row = s.get(FleetRow, fleet_id)
            state = robot_state_values(fleet_row) if fleet_row is not None else None
            if state is not None:  # the robot rows take the fleet's last written tick, and the fleet row lets go of it
                robots = Base.metadata.tables["robots"]
                s.connection().execute(  # Core, one executemany (an ORM bulk UPDATE would want primary keys)
                    update(robots).where(robots.c.fleet_id == fleet_id, robots.c.index == bindparam("b_index")),
                    [{"b_index": v[11], **{name: v[k] for k, name in enumerate(ROBOT_STATE_FIELDS[:11]) if name != "task_id"}} for v in state],
                )
                s.execute(update(FleetRow).where(FleetRow.id == fleet_id).values(robot_state=None))
            s.execute(update(RobotRow).where(RobotRow.fleet_id == fleet_id).values(task_id=None, stall=0, best_distance=-1, last_action=-1))
    fleets.stop(fleet_id)


def start_fleet(db: Database, fleets: FleetManager, settings: Settings, owner: str, fleet_id: int) -> None:
    """Start a stopped fleet (or one in error) in this process; starting a running fleet changes nothing."""
    with db.session(read_only=True) as s:
        if get_fleet_row(s, fleet_id).status == RUNNING:
            return
    if not fleets.stop(fleet_id):  # a thread of this process still ending after a stop
        raise Conflict(f"fleet {fleet_id} is still stopping; try again in a moment", field="fleet_id")
    now = utcnow()
    with db.transaction() as s:
        result = s.execute(
            update(FleetRow).where(FleetRow.id == fleet_id, FleetRow.status != RUNNING)
            .values(status=RUNNING, error=None, owner=owner, lease_until=now + timedelta(seconds=settings.lease_seconds), updated_at=now)
        )
        started = getattr(result, "rowcount", 0) == 1
    if started:
        fleets.start(fleet_id)


def delete_fleet(db: Database, fleets: FleetManager, fleet_id: int) -> None:
    """Delete a stopped fleet with its robots, its tasks and their history; any other fleet answers 409."""
    with db.transaction() as s:
        locked = s.execute(update(FleetRow).where(FleetRow.id == fleet_id, FleetRow.status == STOPPED).values(updated_at=utcnow()))
        if getattr(locked, "rowcount", 0) != 1:
            fleet = get_fleet_row(s, fleet_id)
            raise Conflict(f"fleet {fleet_id} is {fleet.status}: stop it first (POST /fleets/{fleet_id}/stop)", field="status")
        task_ids = select(TaskRow.id).where(TaskRow.fleet_id == fleet_id).scalar_subquery()
        s.execute(delete(TaskEventRow).where(TaskEventRow.task_id.in_(task_ids)))
        s.execute(delete(TaskRow).where(TaskRow.fleet_id == fleet_id))
        s.execute(delete(RobotRow).where(RobotRow.fleet_id == fleet_id))
        s.execute(delete(FleetRow).where(FleetRow.id == fleet_id))
    fleets.stop(fleet_id)


def _layout_and_policy(session: Session, body: FleetCreate) -> tuple[LayoutRow, int | None]:
    """The layout the fleet runs on and its policy id: the policy's layout, or (a planner in warehouse.fleet.POLICY_FREE, no policy) the one named."""
    if body.policy_id is None:
        if body.planner == "qtable" or body.layout_id is None:  # FleetCreate refuses these; callers may bypass it
            field = "policy_id" if body.planner == "qtable" else "layout_id"
            raise Invalid(f"required with planner {body.planner!r}", field=field)
        return get_layout(session, body.layout_id), None
    policy = get_policy(session, body.policy_id)
    if body.layout_id is not None and body.layout_id != policy.layout_id:
        get_layout(session, body.layout_id)
        raise Invalid(
            f"policy {policy.id} was trained on layout {policy.layout_id}, not on layout {body.layout_id}", field="layout_id"
        )
    layout = session.get(LayoutRow, policy.layout_id)
    assert layout is not None
    return layout, policy.id


def stored_planner(fleet: FleetRow) -> Planner:
    """The fleet row's planner, checked (the column is a plain string)."""
    for planner in PLANNERS:
        if fleet.planner == planner:
            return planner
    raise ValueError(f"fleet {fleet.id}: unknown planner {fleet.planner!r} in the database")


def get_fleet_row(session: Session, fleet_id: int, field: str = "fleet_id") -> FleetRow:
    fleet = session.get(FleetRow, fleet_id)
    if fleet is None:
        raise NotFound(f"no fleet with id {fleet_id}", field=field)
    return fleet


def fleet_out(fleet: FleetRow, settings: Settings) -> FleetOut:
    return FleetOut(
        id=fleet.id, layout_id=fleet.layout_id, planner=stored_planner(fleet), policy_id=fleet.policy_id, n_robots=fleet.n_robots,
        n_humans=fleet.n_humans, tick_rate_hz=fleet.tick_rate_hz if fleet.tick_rate_hz is not None else settings.tick_rate_hz,
        seed=fleet.seed, status=cast(FleetStatus, fleet.status), tick=fleet.tick, error=fleet.error, created_at=fleet.created_at,
        updated_at=fleet.updated_at, collisions=fleet.collisions, priorities=fleet.priorities,
    )


def fleet_priorities(fleet: FleetRow) -> Priorities | None:
    """The priorities recorded on the fleet (POST /fleets), or None."""
    return Priorities.from_dict(fleet.priorities) if fleet.priorities is not None else None


def fleet_min_dist(fleet: FleetRow) -> float:
    """The fleet's MinDist for its route metrics and near-human flags: its priorities' ``min_dist``, else
    `warehouse.path_metrics.MIN_DIST`."""
    priorities = fleet_priorities(fleet)
    return float(priorities.min_dist) if priorities is not None else MIN_DIST


def list_fleets(session: Session, settings: Settings) -> list[FleetOut]:
    return [fleet_out(f, settings) for f in session.scalars(select(FleetRow).order_by(FleetRow.id))]


def fleet_detail(session: Session, fleet_id: int, settings: Settings, fleets: FleetManager | None = None) -> FleetDetail:
    """The fleet as GET /fleets/{id} shows it; its route metrics when `fleets` (this process) runs it."""
    fleet = get_fleet_row(session, fleet_id)
    layout = session.get(LayoutRow, fleet.layout_id)
    assert layout is not None
    width = layout.width
    robots = live_robots(session, fleet)
    held = [r.task_id for r in robots if r.task_id is not None]
    status_of: dict[int, str] = {}
    if held:
        status_of = {tid: st for tid, st in session.execute(select(TaskRow.id, TaskRow.status).where(TaskRow.id.in_(held)))}
    counts = {st: 0 for st in TASK_STATUSES}
    for st, n in session.execute(
        select(TaskRow.status, func.count()).where(TaskRow.fleet_id == fleet.id).group_by(TaskRow.status)
    ):
        counts[st] = n
    robot_out = []
    for r in robots:
        status = status_of.get(r.task_id, IDLE) if r.task_id is not None else IDLE
        if status not in IN_FLIGHT:  # the task just ended; the fleet lets go of it on its next tick
            status = IDLE
        robot_out.append(
            RobotOut.model_construct(  # every value is a column of a stored row (or the fleet's state): nothing to validate
                id=r.id, index=r.index, cell=divmod(r.cell, width), home_desk=r.home_desk, status=status,
                task_id=r.task_id if status != IDLE else None, moves=r.moves, waits=r.waits, fallbacks=r.fallbacks,
                step_asides=r.step_asides, deliveries=r.deliveries, collisions=r.collisions,
            )
        )
    totals = FleetTotals(
        deliveries=sum(r.deliveries for r in robots), waits=sum(r.waits for r in robots),
        fallbacks=sum(r.fallbacks for r in robots), step_asides=sum(r.step_asides for r in robots),
        collisions=fleet.collisions, tasks=counts,
    )
    base = fleet_out(fleet, settings)
    runtime = fleets.get(fleet.id) if fleets is not None else None
    figures = runtime.route_figures() if runtime is not None else None
    return FleetDetail(
        **base.model_dump(), robots=robot_out, humans=[divmod(int(h), width) for h in fleet.humans], totals=totals,
        route=FleetRoute.model_validate(figures) if figures is not None else None,
    )


def stream_message_from_db(session: Session, fleet_id: int, after_event: int) -> tuple[dict[str, Any], int]:
    """A tick message built from the database, for a fleet another process runs."""
    from api.models import TaskEventRow

    fleet = get_fleet_row(session, fleet_id)
    layout = session.get(LayoutRow, fleet.layout_id)
    assert layout is not None
    robots = live_robots(session, fleet)
    events = list(  # one snapshot (see Database.session): these are the events up to fleet.tick
        session.execute(
            select(TaskEventRow.id, TaskEventRow.task_id, TaskEventRow.status, TaskEventRow.robot_index, TaskEventRow.tick, TaskEventRow.note)
            .join(TaskRow, TaskRow.id == TaskEventRow.task_id)
            .where(TaskRow.fleet_id == fleet.id, TaskEventRow.id > after_event)
            .order_by(TaskEventRow.id)
        )
    )
    last = events[-1][0] if events else after_event
    humans = [divmod(int(h), layout.width) for h in fleet.humans]
    min_dist = fleet_min_dist(fleet)
    near = [any(math.dist(divmod(r.cell, layout.width), h) < min_dist for h in humans) for r in robots]
    message: dict[str, Any] = {
        "type": "tick",
        "fleet_id": fleet.id,
        "tick": fleet.tick,
        "robots": [
            {"id": r.id, "index": r.index, "cell": list(divmod(r.cell, layout.width)), "task_id": r.task_id,
             "waits": r.waits, "fallbacks": r.fallbacks, "deliveries": r.deliveries, "collisions": r.collisions,
             "near_human": near[i]}
            for i, r in enumerate(robots)
        ],
        "humans": [list(h) for h in humans],
        "tasks": [{"task_id": e[1], "status": e[2], "robot_index": e[3], "tick": e[4], "note": e[5]} for e in events],
        "collisions": fleet.collisions,
    }
    return message, last


def last_event_id(session: Session, fleet_id: int) -> int:
    from api.models import TaskEventRow

    value = session.scalar(
        select(func.max(TaskEventRow.id)).join(TaskRow, TaskRow.id == TaskEventRow.task_id).where(TaskRow.fleet_id == fleet_id)
    )
    return int(value or 0)
