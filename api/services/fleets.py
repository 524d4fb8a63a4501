"""Fleets: creating one (rows first, then its runtime thread) and reading its state back from the database."""

from __future__ import annotations

from datetime import timedelta
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from api.db import utcnow
from api.errors import Invalid, NotFound
from api.models import FleetRow, LayoutRow, RobotRow, TaskRow
from api.schemas import FleetCreate, FleetDetail, FleetOut, FleetTotals, RobotOut
from api.services.layouts import get_layout
from api.services.policies import get_policy
from api.settings import Settings
from warehouse.fleet import IDLE, IN_FLIGHT, PLANNERS, TASK_STATUSES, Planner
from warehouse.layout import parse_layout


def create_fleet(session: Session, body: FleetCreate, settings: Settings, owner: str) -> FleetRow:
    """Validate and store a fleet owned (leased) by this process. Commits."""
    layout, policy_id = _layout_and_policy(session, body)
    if body.robots > layout.n_robot_starts:
        raise Invalid(f"{body.robots} robots but the layout has {layout.n_robot_starts} robot start cells ('R')", field="robots")
    if body.humans > layout.n_human_starts:
        raise Invalid(f"{body.humans} humans but the layout has {layout.n_human_starts} human start cells ('H')", field="humans")
    lay = parse_layout(layout.text)
    now = utcnow()
    fleet = FleetRow(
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


def _layout_and_policy(session: Session, body: FleetCreate) -> tuple[LayoutRow, int | None]:
    """The layout the fleet runs on and its policy id: the policy's layout, or (baseline, no policy) the one named."""
    if body.policy_id is None:
        if body.planner != "baseline" or body.layout_id is None:  # FleetCreate refuses these; callers may bypass it
            field = "policy_id" if body.planner != "baseline" else "layout_id"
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
        seed=fleet.seed, status=fleet.status, tick=fleet.tick, error=fleet.error, created_at=fleet.created_at,
        updated_at=fleet.updated_at, collisions=fleet.collisions,
    )


def list_fleets(session: Session, settings: Settings) -> list[FleetOut]:
    return [fleet_out(f, settings) for f in session.scalars(select(FleetRow).order_by(FleetRow.id))]


def fleet_detail(session: Session, fleet_id: int, settings: Settings) -> FleetDetail:
    fleet = get_fleet_row(session, fleet_id)
    layout = session.get(LayoutRow, fleet.layout_id)
    assert layout is not None
    width = layout.width
    robots = list(session.scalars(select(RobotRow).where(RobotRow.fleet_id == fleet.id).order_by(RobotRow.index)))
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
            RobotOut(
                id=r.id, index=r.index, cell=divmod(r.cell, width), home_desk=r.home_desk,
                status=status,  # type: ignore[arg-type]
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
    return FleetDetail(
        **base.model_dump(), robots=robot_out, humans=[divmod(int(h), width) for h in fleet.humans], totals=totals
    )


def stream_message_from_db(session: Session, fleet_id: int, after_event: int) -> tuple[dict[str, Any], int]:
    """A tick message built from the database, for a fleet another process runs."""
    from api.models import TaskEventRow

    fleet = get_fleet_row(session, fleet_id)
    layout = session.get(LayoutRow, fleet.layout_id)
    assert layout is not None
    robots = list(session.scalars(select(RobotRow).where(RobotRow.fleet_id == fleet.id).order_by(RobotRow.index)))
    events = list(  # one snapshot (see Database.session): these are the events up to fleet.tick
        session.execute(
            select(TaskEventRow.id, TaskEventRow.task_id, TaskEventRow.status, TaskEventRow.robot_index, TaskEventRow.tick, TaskEventRow.note)
            .join(TaskRow, TaskRow.id == TaskEventRow.task_id)
            .where(TaskRow.fleet_id == fleet.id, TaskEventRow.id > after_event)
            .order_by(TaskEventRow.id)
        )
    )
    last = events[-1][0] if events else after_event
    message: dict[str, Any] = {
        "type": "tick",
        "fleet_id": fleet.id,
        "tick": fleet.tick,
        "robots": [
            {"id": r.id, "index": r.index, "cell": list(divmod(r.cell, layout.width)), "task_id": r.task_id,
             "waits": r.waits, "fallbacks": r.fallbacks, "deliveries": r.deliveries, "collisions": r.collisions}
            for r in robots
        ],
        "humans": [list(divmod(int(h), layout.width)) for h in fleet.humans],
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
