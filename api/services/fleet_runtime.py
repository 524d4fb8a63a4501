"""Live fleets: one thread per fleet ticks its `FleetSim` in memory and writes it to the database.

The sim is rebuilt from the fleet row (planner, policy if any, layout), its robots and
their tasks, so a fleet comes back after a restart as it was last written.

A tick that changes a task status is written at once, in one transaction:
the fleet row first (conditioned on this process still owning the fleet's
lease and the fleet still running, so a stop or a takeover always wins),
carrying every robot's state in one column (`FleetRow.robot_state`: a tick
costs one row, however many robots move), then the task status changes (each
an UPDATE conditioned on the status the fleet last saw, so a cancel from
another request or process always wins), their events, and the rows of the
robots whose task changed. A tick without a task change is written only as a
periodic snapshot (every `Settings.snapshot_seconds`): the fleet row (robot
and human positions, counters, the tick number and the random generator's
state) and every robot row that is behind. A crash can thus lose the last
snapshot period of positions (2 s by default) but never a task change, and the
state committed with a task change always agrees with it.

Stream messages are built once per tick in the fleet's thread, with their JSON
text (`StreamMessage`): the event loops only send that text, whatever the
number of subscribers.

The fleet reads its queued tasks when told a task arrived (`FleetManager.notify`),
while the last read may have left some behind, and otherwise every
`Settings.task_poll_seconds` (tasks posted to another process); an idle fleet
does no database work between snapshots. After each tick, it is published to
the WebSocket subscribers of this process.

Every tick also feeds the fleet's route metrics (`warehouse.path_metrics`,
in memory, from the fleet's start in this process): a completed task stores
its robot's route (cells moved, turns, smallest distance to a human, from
the task's assignment on), /metrics and the fleet's JSON show the fleet's
figures, and each robot of a tick message says whether a human is nearer
than MinDist (``near_human``).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from typing import TYPE_CHECKING, Any

import numpy as np
import orjson
from sqlalchemy import bindparam, insert, select, update
from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.orm import Session

from api.db import Database, DatabaseBusy, database_failure, utcnow
from api.errors import public_message
from api.logs import RateLimitedLog
from api.models import Base, FleetRow, LayoutRow, PolicyRow, RobotRow, TaskEventRow, TaskRow
from api.schemas import MAX_TICK_RATE_HZ, MIN_TICK_RATE_HZ
from api.services.fleets import fleet_min_dist, fleet_priorities, robot_state_values, stored_planner
from api.settings import Settings
from warehouse.fleet import (
    ASSIGNED,
    CANCELLED,
    COMPLETED,
    FAILED,
    IN_FLIGHT,
    QUEUED,
    RETURNING,
    FleetSim,
    QueuedTask,
    RobotState,
    TaskChange,
    TaskState,
)
from warehouse.layout import Layout, parse_layout
from warehouse.lifelong import delivered
from warehouse.path_metrics import PathMetrics, RouteFigures
from warehouse.policy import Policy, load_policy_bytes

if TYPE_CHECKING:
    from api.metrics import Metrics

log = logging.getLogger("api.fleets")
tasks_log = logging.getLogger("api.tasks")
RATE_WINDOW_SECONDS = 5.0


@dataclass(frozen=True)
class TickStats:
    """What /metrics reports about one fleet's tick loop."""

    tick: int
    rate_hz: float
    """Ticks per second over the last RATE_WINDOW_SECONDS."""
    target_hz: float
    """The fleet's tick rate (0 = as fast as possible)."""
    lag_seconds: float
    """How long ago the next tick was due (0 while on schedule)."""


MAX_TICK_FAILURES = 3
"""Consecutive failed ticks (other than a busy or lost database) after which a fleet is out of service."""


def is_transient(exc: BaseException) -> bool:
    """A busy, locked or unreachable database, or its disk full: worth retrying as it is."""
    return (isinstance(exc, DatabaseBusy | OperationalError) or (isinstance(exc, DBAPIError) and exc.connection_invalidated)
            or database_failure(exc) is not None)


_transient_log = RateLimitedLog(log, every=30.0)
"""A database outage makes every fleet retry twice a second: one line of each kind per 30 s, with a count."""


class LeaseLost(RuntimeError):
    """Another process took the fleet over, or the fleet was stopped: stop ticking it."""


RobotValues = tuple[int, int | None, int, int, int, int, int, int, int, int, int, int]


STREAM_QUEUE = 32
"""Messages a stream subscriber may have waiting; one that falls further behind is resynchronised (see `_offer`)."""


@dataclass
class Subscriber:
    """One stream client of this process: its event loop, its bounded queue, and whether it takes deltas.

    A delta subscriber gets a full message first, then deltas; whenever its queue is full (a slow client),
    what waits is dropped and it gets the newest full message instead (drop to latest, then a resync).
    The fleet's thread never waits for a subscriber: it only hands each message to the subscriber's loop.
    """

    loop: asyncio.AbstractEventLoop
    queue: asyncio.Queue[StreamMessage]
    deltas: bool = False
    resync: bool = True
    dropped: int = 0
    """Messages dropped because the client fell behind."""


class StreamMessage(dict[str, Any]):
    """A stream message and its JSON text, encoded once (orjson) in the fleet's thread for every subscriber, so that
    no event loop spends a tick's encoding."""

    __slots__ = ("text",)

    def __init__(self, data: dict[str, Any]) -> None:
        super().__init__(data)
        self.text = orjson.dumps(data).decode()


def _offer(sub: Subscriber, full: StreamMessage, delta: StreamMessage | None) -> None:
    """On the subscriber's loop: queue this tick's message without blocking (drop to latest when full)."""
    queue = sub.queue
    if queue.full():
        while not queue.empty():
            try:
                queue.get_nowait()
            except asyncio.QueueEmpty:  # pragma: no cover - raced with the consumer
                break
            sub.dropped += 1
        sub.resync = True
    if sub.deltas and delta is not None and not sub.resync:
        queue.put_nowait(delta)
    else:
        queue.put_nowait(full)
        sub.resync = False


_MISSING = object()


def robot_delta(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any] | None:
    """The fields of a robot's stream entry that changed from `old` to `new` (with its `index`), or None.

    A route that only advanced (the new route is the old one without its first k cells) is sent as
    `route_drop: k` instead of the cells; `apply_delta` undoes both exactly.
    """
    if old == new:
        return None
    changed: dict[str, Any] = {}
    for key, value in new.items():
        if old.get(key, _MISSING) != value:
            changed[key] = value
    route = changed.get("route")
    if route is not None:
        previous = old.get("route") or []
        drop = len(previous) - len(route)
        if drop > 0 and previous[drop:] == route:
            del changed["route"]
            changed["route_drop"] = drop
    gone = [key for key in old if key not in new]
    if gone:
        changed["removed"] = gone
    if not changed:
        return None
    changed["index"] = new["index"]
    return changed



def apply_delta(robots: list[dict[str, Any]], message: dict[str, Any]) -> None:
    """Apply a delta stream message to `robots` (the robot entries of the last full message, updated in place).

    What a client does with the stream (the dashboard does the same in JavaScript): a full message
    replaces the state; a delta changes, per robot it names, the fields it carries.
    """
    for change in message["robots"]:
        entry = robots[change["index"]]
        for key, value in change.items():
            if key == "route_drop":
                entry["route"] = entry["route"][value:]
            elif key == "removed":
                for gone in value:
                    entry.pop(gone, None)
            else:
                entry[key] = value


@dataclass
class PolicyCache:
    """Parsed policies and layouts by id (fleets sharing a policy share its tables)."""

    _policies: dict[int, Policy] = field(default_factory=dict)
    _layouts: dict[int, Layout] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def policy(self, session: Session, policy_id: int) -> Policy:
        with self._lock:
            cached = self._policies.get(policy_id)
        if cached is not None:
            return cached
        data = session.scalar(select(PolicyRow.file).where(PolicyRow.id == policy_id))
        if data is None:
            raise LookupError(f"policy {policy_id} is not in the database")
        policy = load_policy_bytes(data)
        with self._lock:
            self._policies[policy_id] = policy
        return policy

    def layout(self, session: Session, layout_id: int) -> Layout:
        with self._lock:
            cached = self._layouts.get(layout_id)
        if cached is not None:
            return cached
        row = session.get(LayoutRow, layout_id)
        if row is None:
            raise LookupError(f"layout {layout_id} is not in the database")
        layout = parse_layout(row.text, name=row.name)
        with self._lock:
            self._layouts[layout_id] = layout
        return layout


_tasks, _fleets, _robots = (Base.metadata.tables[name] for name in ("tasks", "fleets", "robots"))
_QUEUED = (
    select(_tasks.c.id, _tasks.c.desk, _tasks.c.goal, _tasks.c.attempts, _tasks.c.max_attempts, _tasks.c.created_at)
    .where(_tasks.c.fleet_id == bindparam("b_fleet"), _tasks.c.status == QUEUED)
    .order_by(_tasks.c.priority.desc(), _tasks.c.created_at, _tasks.c.id)
    .limit(bindparam("b_limit"))
)
_CANCELLED = select(_tasks.c.id).where(_tasks.c.id.in_(bindparam("b_ids", expanding=True)), _tasks.c.status == CANCELLED)
# The SET columns come from the parameters of each execution.
_FLEET_WRITE = update(_fleets).where(_fleets.c.id == bindparam("b_id"), _fleets.c.owner == bindparam("b_owner"), _fleets.c.status == "running")
_ROBOT_WRITE = update(_robots).where(_robots.c.id == bindparam("b_id"))
_TASK_STATUSES = select(_tasks.c.id, _tasks.c.status).where(_tasks.c.id.in_(bindparam("b_ids", expanding=True))).with_for_update()
"""The statuses of a tick's changed tasks, locked until the tick's commit (FOR UPDATE; SQLite: the write lock covers it)."""
_TASK_CHANGE = update(_tasks).where(_tasks.c.id == bindparam("b_id"), _tasks.c.status == bindparam("b_old"))
"""A task change, only from the status the fleet last saw; the SET columns come from the parameters of each execution."""


class FleetRuntime(threading.Thread):
    """Ticks one fleet until stopped (or until its lease is lost)."""

    def __init__(
        self, db: Database, fleet_id: int, settings: Settings, owner: str, cache: PolicyCache, metrics: Metrics | None = None,
    ) -> None:
        super().__init__(name=f"fleet-{fleet_id}", daemon=True)
        self.db = db
        self.metrics = metrics
        self._tick_times: deque[float] = deque(maxlen=512)
        self._next_due = time.monotonic()
        self.fleet_id = fleet_id
        self.settings = settings
        self.owner = owner
        self.cache = cache
        self.stop_event = threading.Event()
        self.wake = threading.Event()
        self.pending = threading.Event()
        """Set when a task for this fleet arrived: read the queue on the next tick."""
        self.ready = threading.Event()
        self.error: str | None = None
        self.sim: FleetSim | None = None
        self.layout: Layout | None = None
        self.rate = settings.tick_rate_hz
        self._robot_ids: list[int] = []
        self._written: list[RobotValues | None] = []
        self._uncommitted: list[tuple[int, RobotValues]] = []
        self._next_poll = 0.0
        self._next_snapshot = 0.0
        self._subscribers: list[Subscriber] = []
        self._published: dict[str, Any] | None = None
        """The last full stream message (deltas are taken against it)."""
        self._xy: list[list[int]] = []
        """[row, col] of every cell of the fleet's layout, shared by the stream messages (never changed)."""
        self._seq = 0
        """The stream's sequence number: one per message published, full or delta."""
        self._sub_lock = threading.Lock()
        self.after_first_tick: Callable[[], None] | None = None
        self.route: PathMetrics | None = None
        """The fleet's route metrics since it was (re)loaded in this process."""
        self._route_of: dict[int, RouteFigures] = {}
        """The routes of the tasks the tick being written completed, by task id."""
        self._route_ticks = 0
        self._routes_begun: set[int] = set()
        """Tasks whose route began (their assignment) since the fleet was loaded in this process."""

    # ------------------------------------------------------------ metrics
    def tick_stats(self, now: float | None = None) -> TickStats:
        """Tick, measured rate and lag (read from another thread: a slightly stale view is fine)."""
        now = time.monotonic() if now is None else now
        times = [t for t in list(self._tick_times) if now - t <= RATE_WINDOW_SECONDS]
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
        sim = self.sim
        return TickStats(
            tick=sim.tick_count if sim is not None else 0, rate_hz=rate, target_hz=self.rate,
            lag_seconds=max(0.0, now - self._next_due) if sim is not None else 0.0,
        )

    # ------------------------------------------------------------ subscribers
    def subscribe(self, loop: asyncio.AbstractEventLoop, maxsize: int = STREAM_QUEUE, *, deltas: bool = False) -> Subscriber:
        """A new subscriber; `deltas`: a full message first and after each resync, else deltas (else every message is full)."""
        sub = Subscriber(loop, asyncio.Queue(maxsize=maxsize), deltas=deltas)
        with self._sub_lock:
            self._subscribers.append(sub)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        with self._sub_lock:
            if sub in self._subscribers:
                self._subscribers.remove(sub)

    def _publish(self, sim: FleetSim, changes: list[TaskChange]) -> None:
        """Hand this tick to every subscriber: the full message, and (for delta subscribers) what changed since the last one."""
        with self._sub_lock:
            subs = list(self._subscribers)
        full = self.snapshot(sim, changes)
        self._seq += 1
        full["seq"], full["full"] = self._seq, True
        delta: dict[str, Any] | None = None
        previous = self._published
        if previous is not None and any(sub.deltas for sub in subs):
            old_robots = previous["robots"]
            robots = [d for old, new in zip(old_robots, full["robots"], strict=True) if (d := robot_delta(old, new)) is not None]
            delta = {"type": "tick", "seq": self._seq, "full": False, "fleet_id": self.fleet_id, "tick": full["tick"], "robots": robots,
                     "tasks": full["tasks"], "collisions": full["collisions"]}
            if full["humans"] != previous["humans"]:
                delta["humans"] = full["humans"]
        self._published = full
        full_message = StreamMessage(full)
        delta_message = StreamMessage(delta) if delta is not None else None
        for sub in subs:
            try:
                sub.loop.call_soon_threadsafe(_offer, sub, full_message, delta_message)
            except RuntimeError:  # the subscriber's loop is closed
                self.unsubscribe(sub)

    # ------------------------------------------------------------ loading
    def _load(self) -> FleetSim:
        with self.db.transaction() as s:
            fleet = s.get(FleetRow, self.fleet_id)
            if fleet is None:
                raise LookupError(f"fleet {self.fleet_id} is not in the database")
            if fleet.owner != self.owner or fleet.status != "running":
                # Stopped, or another process runs it now: a thread reloading after an error must not touch its tasks.
                raise LeaseLost(str(self.fleet_id))
            layout = self.cache.layout(s, fleet.layout_id)
            planner = stored_planner(fleet)
            # A baseline fleet started from a layout alone has no policy; one started from a policy keeps it.
            policy = self.cache.policy(s, fleet.policy_id) if fleet.policy_id is not None else None
            if fleet.tick_rate_hz is not None:
                rate = fleet.tick_rate_hz
                if not (rate == 0 or MIN_TICK_RATE_HZ <= rate <= MAX_TICK_RATE_HZ):  # NaN fails both
                    raise ValueError(f"tick_rate_hz {rate!r} cannot run: it must be 0 or between {MIN_TICK_RATE_HZ} and {MAX_TICK_RATE_HZ:g}")
                self.rate = rate
            rows = list(s.scalars(select(RobotRow).where(RobotRow.fleet_id == fleet.id).order_by(RobotRow.index)))
            self._robot_ids = [r.id for r in rows]
            self._written = [None] * len(rows)
            state = robot_state_values(fleet)
            if state is not None and len(state) != len(rows):
                state = None
            held = [r.task_id for r in rows if r.task_id is not None]
            tasks = {t.id: t for t in s.scalars(select(TaskRow).where(TaskRow.id.in_(held)))} if held else {}
            robots: list[RobotState] = []
            for row in rows:
                robot = RobotState(
                    index=row.index, cell=row.cell, home_desk=row.home_desk, last_action=row.last_action,
                    best_distance=row.best_distance, stall=row.stall, moves=row.moves, waits=row.waits,
                    fallbacks=row.fallbacks, step_asides=row.step_asides, deliveries=row.deliveries,
                    collisions=row.collisions,
                )
                if state is not None:  # the fleet row's state is of its last written tick; the row's task is as new
                    (robot.cell, _, robot.last_action, robot.best_distance, robot.stall, robot.moves, robot.waits, robot.fallbacks,
                     robot.step_asides, robot.deliveries, robot.collisions, _) = state[row.index]
                task = tasks.get(row.task_id) if row.task_id is not None else None
                if task is not None and task.status in IN_FLIGHT and task.robot_id == row.id:
                    robot.task = TaskState(task.id, task.desk, task.goal, task.status, task.attempts, task.max_attempts)
                robots.append(robot)
            sim = FleetSim(
                layout=layout, policy=policy, robots=robots, humans=[int(h) for h in fleet.humans],
                rng=np.random.default_rng(fleet.seed), tick_count=fleet.tick,
                collisions=fleet.collisions, human_move_prob=self.settings.human_move_prob,
                fallback_after=self.settings.fallback_after_ticks, stuck_after=self.settings.stuck_after_ticks,
                planner=planner, priorities=fleet_priorities(fleet),
            )
            min_dist = fleet_min_dist(fleet)
            if fleet.rng_state is not None:
                sim.set_rng_state(fleet.rng_state)
            self._reconcile(s, sim)
        self.layout = layout
        self.route = PathMetrics.for_layout(layout, len(sim.robots), min_dist=min_dist)
        self.route.update([r.cell for r in sim.robots], sim.humans)
        self._route_ticks = 0
        self._routes_begun = set()  # a task in flight across the (re)load has no whole route: it stores none
        self._next_poll = 0.0  # read the queue on the first tick
        self._next_snapshot = time.monotonic() + self.settings.snapshot_seconds
        return sim

    def _reconcile(self, s: Session, sim: FleetSim) -> None:
        """After a restart: tasks in flight that no robot holds go back to the queue (a bounded number of times)."""
        held = set(sim.held_task_ids())
        orphans = s.scalars(select(TaskRow).where(TaskRow.fleet_id == self.fleet_id, TaskRow.status.in_(IN_FLIGHT)))
        now = utcnow()
        for task in orphans:
            if task.id in held:
                continue
            if task.status == RETURNING:  # its object was delivered: completed, not delivered twice
                status, note = COMPLETED, "completed: its object was delivered; the robot's return was cut short when the service stopped"
                task.status, task.updated_at, task.finished_at = status, now, now
                s.add(TaskEventRow(task_id=task.id, status=status, tick=sim.tick_count, robot_index=task.robot_index, note=note, at=now))
                continue
            status = FAILED if task.attempts >= task.max_attempts else QUEUED
            note = "its robot lost the task when the service stopped; " + ("attempts used up" if status == FAILED else "re-queued")
            task.status, task.robot_id, task.robot_index, task.updated_at = status, None, None, now
            if status == FAILED:
                task.finished_at, task.error = now, note
            s.add(TaskEventRow(task_id=task.id, status=status, tick=sim.tick_count, note=note, at=now))

    # ------------------------------------------------------------ the loop
    def run(self) -> None:
        try:
            self._run()
        except LeaseLost:
            log.info("fleet %s: lease lost (stopped, or another process runs it now)", self.fleet_id,
                     extra={"fleet_id": self.fleet_id})
        except Exception as exc:  # a fleet that cannot run is taken out of service with the reason, the others go on
            log.exception("fleet %s cannot run", self.fleet_id)
            self.error = f"{'could not start' if self.sim is None else 'stopped'}: {public_message(exc)}"
            self._mark_error(self.error)
        finally:
            self.ready.set()

    def _run(self) -> None:
        self.sim = self._load_retrying()
        if self.sim is None:  # stopped while the database was busy
            return
        self.ready.set()
        sim = self.sim
        log.info(
            "fleet %s started at tick %s: planner %s, %d robots, %d humans, %s",
            self.fleet_id, sim.tick_count, sim.planner, len(sim.robots), len(sim.humans),
            f"{self.rate:g} ticks/s" if self.rate > 0 else "as fast as possible",
            extra={"fleet_id": self.fleet_id, "tick": sim.tick_count},
        )
        try:
            self._loop()
        finally:
            tick = self.sim.tick_count if self.sim is not None else None
            log.info("fleet %s stopped at tick %s", self.fleet_id, tick, extra={"fleet_id": self.fleet_id, "tick": tick})
        self._final_write()

    def _loop(self) -> None:
        """Tick until stopped; returns on a stop, raises LeaseLost when the fleet is no longer ours."""
        period = 1.0 / self.rate if self.rate > 0 else 0.0
        idle_period = 1.0 / self.settings.idle_tick_hz
        next_at = time.monotonic()
        self._next_due = next_at
        failures = 0
        while not self.stop_event.is_set():
            sim = self.sim
            if sim is None:
                return
            started = time.monotonic()
            try:
                active = self._tick_once(sim)
                failures = 0
            except LeaseLost:
                raise
            except Exception as exc:
                # A busy or lost database: retry for as long as it takes. Anything else: a few times, then
                # the fleet is out of service (status "error") instead of failing the same way for ever.
                if is_transient(exc):
                    _transient_log.log(logging.WARNING, f"tick {self.fleet_id}", "fleet %s: tick not written (%s); retrying",
                                       self.fleet_id, exc)
                else:
                    failures += 1
                    log.exception("fleet %s: tick failed (%d of %d)", self.fleet_id, failures, MAX_TICK_FAILURES)
                    if failures >= MAX_TICK_FAILURES:
                        raise
                self.error = public_message(exc)
                if self.stop_event.wait(0.5):
                    return
                # The sim may be ahead of what was committed: start again from the database.
                self.sim = self._load_retrying()
                next_at = time.monotonic()
                continue
            finished = time.monotonic()
            self._tick_times.append(finished)
            if self.after_first_tick is not None:
                hook, self.after_first_tick = self.after_first_tick, None
                hook()
            if self.metrics is not None:
                self.metrics.tick_seconds.observe(finished - started)
            if period > 0:
                next_at += period
                delay = next_at - time.monotonic()
                if delay < -period:  # fell far behind: do not try to catch up in a burst
                    next_at = time.monotonic()
                self._next_due = next_at
                if delay > 0 and self.stop_event.wait(delay):
                    return
            elif not active:
                self._next_due = finished + idle_period
                self.wake.wait(idle_period)
                self.wake.clear()
            else:
                self._next_due = finished

    def _final_write(self) -> None:
        """On a clean stop of this thread (a shutdown): write the last state, if the fleet is still ours and running."""
        if self.sim is None:
            return
        try:
            with self.db.session() as s, s.begin():
                self._write(s, self.sim, [], utcnow(), every_robot=True)
            self._committed()
        except LeaseLost:
            pass
        except Exception:
            log.exception("fleet %s: could not write its last snapshot", self.fleet_id)

    def _load_retrying(self) -> FleetSim | None:
        """Load the fleet, waiting out a busy or unreachable database; None if stopped meanwhile."""
        pause = 0.25
        while True:
            try:
                return self._load()
            except Exception as exc:
                if not is_transient(exc):
                    raise
                log.warning("fleet %s: cannot load yet (%s); retrying in %.2f s", self.fleet_id, exc, pause)
            if self.stop_event.wait(pause):
                return None
            pause = min(pause * 2, 5.0)

    def _mark_error(self, message: str) -> None:
        """A fleet that cannot start is taken out of service (status "error") rather than retried for ever."""
        try:
            with self.db.transaction() as s:
                s.execute(
                    update(FleetRow).where(FleetRow.id == self.fleet_id, FleetRow.owner == self.owner)
                    .values(status="error", error=message, updated_at=utcnow())
                )
        except Exception:
            log.exception("fleet %s: could not record the error", self.fleet_id)

    def _tick_once(self, sim: FleetSim) -> bool:
        """One tick: read what may have changed, compute, then write if a task changed or a snapshot is due.

        Reading happens outside the writing transaction (so SQLite's write lock
        is held only while writing); what changed in between is caught by the
        conditional updates. Returns whether the fleet has work (queued or in flight).
        """
        clock = time.monotonic()
        n_idle = sim.idle_robots()
        poll = n_idle > 0 and (self.pending.is_set() or clock >= self._next_poll)
        held = sim.held_task_ids()
        queued: list[QueuedTask] = []
        cancelled: set[int] = set()
        created: dict[int, datetime] = {}
        if poll or held:
            with self.db.session(read_only=True) as s:
                conn = s.connection()  # Core statements built once: no ORM work on the tick path
                if poll:
                    self.pending.clear()  # a task arriving from now on sets it again
                    self._next_poll = clock + self.settings.task_poll_seconds
                    rows = conn.execute(_QUEUED, {"b_fleet": self.fleet_id, "b_limit": n_idle}).all()
                    queued = [QueuedTask(r.id, r.desk, r.goal, r.attempts, r.max_attempts) for r in rows]
                    created = {r.id: r.created_at for r in rows}
                    if len(rows) == n_idle:  # there may be more waiting: look again on the next tick
                        self.pending.set()
                if held:
                    cancelled = set(conn.execute(_CANCELLED, {"b_ids": held}).scalars())
        changes = sim.tick(queued, cancelled)
        self._measure_routes(sim, changes)
        applied = changes
        snapshot_due = clock >= self._next_snapshot
        if changes or snapshot_due:
            now = utcnow()
            with self.db.session() as s, s.begin():
                applied = self._write(s, sim, changes, now, every_robot=snapshot_due)
            self._committed()
            if snapshot_due:
                self._next_snapshot = clock + self.settings.snapshot_seconds
            if applied:
                self._report(applied, created, now)
        if self._subscribers:
            self._publish(sim, applied)
        else:
            self._published = None  # nobody follows the deltas: the next subscriber starts from a full message anyway
        return sim.busy or bool(queued)

    def _measure_routes(self, sim: FleetSim, changes: list[TaskChange]) -> None:
        """Feed the tick to the route metrics; a task assigned starts its robot's route, a task completed takes it."""
        route = self.route
        self._route_of = {}
        if route is None:
            return
        route.update([r.cell for r in sim.robots], sim.humans, deliveries=delivered(changes))
        self._route_ticks += 1
        for ch in changes:
            if ch.status == ASSIGNED and ch.robot is not None:
                route.take_route(ch.robot)
                self._routes_begun.add(ch.task_id)
            elif ch.status == COMPLETED and ch.robot is not None and ch.task_id in self._routes_begun:
                self._route_of[ch.task_id] = route.take_route(ch.robot)
            if ch.status in (COMPLETED, FAILED, QUEUED, CANCELLED):
                self._routes_begun.discard(ch.task_id)

    def route_figures(self) -> dict[str, Any] | None:
        """The fleet's route metrics (`api.schemas.FleetRoute`), read from another thread: a slightly stale view
        is fine. None before the fleet is loaded."""
        route = self.route
        if route is None:
            return None
        return {"ticks": self._route_ticks, "deliveries": route.deliveries, "min_dist": route.min_dist,
                **route.summary(), "robots_near_humans": int(route.near.sum())}

    def _report(self, applied: list[TaskChange], created: dict[int, datetime], now: datetime) -> None:
        """Log and count the task changes of a committed tick."""
        metrics = self.metrics
        for ch in applied:
            extra = {"fleet_id": self.fleet_id, "task_id": ch.task_id, "status": ch.status, "robot": ch.robot, "tick": ch.tick}
            if ch.status == ASSIGNED:
                tasks_log.info("task %s dispatched to robot %s of fleet %s at tick %s", ch.task_id, ch.robot, self.fleet_id, ch.tick, extra=extra)
                if metrics is not None and ch.task_id in created:
                    metrics.dispatch_seconds.observe(max(0.0, (now - created[ch.task_id]).total_seconds()))
            elif ch.status == COMPLETED:
                tasks_log.info("task %s completed by robot %s of fleet %s at tick %s", ch.task_id, ch.robot, self.fleet_id, ch.tick, extra=extra)
                route = self._route_of.get(ch.task_id)
                if metrics is not None and route is not None:
                    metrics.observe_route(route.length, route.turns, route.human_min)
            elif ch.status == FAILED:
                tasks_log.warning("task %s failed on fleet %s at tick %s: %s", ch.task_id, self.fleet_id, ch.tick, ch.note, extra=extra)
            elif ch.status == QUEUED:
                tasks_log.warning("task %s re-queued on fleet %s at tick %s: %s", ch.task_id, self.fleet_id, ch.tick, ch.note, extra=extra)
            elif ch.status == RETURNING:
                tasks_log.debug("task %s delivered by robot %s of fleet %s at tick %s", ch.task_id, ch.robot, self.fleet_id, ch.tick, extra=extra)
            if metrics is not None:
                metrics.task_transitions.labels(ch.status).inc()
                if ch.status == RETURNING:
                    metrics.deliveries.labels(str(self.fleet_id)).inc()

    def _write(self, s: Session, sim: FleetSim, changes: list[TaskChange], now: datetime, *, every_robot: bool) -> list[TaskChange]:
        """The fleet row (which checks the lease) with every robot's state, the task changes, then robot rows; returns the
        changes applied.

        Every robot's state goes into the fleet row's one `robot_state` column, so a tick costs one row however many
        robots move. Robot rows are written for the robots whose task changed (their row's task agrees with the
        task's), and, with `every_robot` (the periodic snapshot, a clean stop), for every robot whose row is behind.
        The fleet row is locked first, as a stop does, so the two never deadlock on PostgreSQL.
        """
        conn = s.connection()
        values = [self._robot_values(r) for r in sim.robots]
        result = conn.execute(
            _FLEET_WRITE,
            {"b_id": self.fleet_id, "b_owner": self.owner, "tick": sim.tick_count, "humans": list(sim.humans),
             "rng_state": sim.rng_state(), "collisions": sim.collisions, "updated_at": now, "error": None,
             "robot_state": orjson.dumps(values).decode()},
        )
        if result.rowcount != 1:
            s.rollback()
            raise LeaseLost(str(self.fleet_id))
        applied = self._apply_changes(s, sim, changes, now) if changes else []
        if len(applied) != len(changes):  # some were refused: their robots let go of those tasks
            values = [self._robot_values(r) for r in sim.robots]
            conn.execute(update(_fleets).where(_fleets.c.id == self.fleet_id).values(robot_state=orjson.dumps(values).decode()))
        written = self._written
        if every_robot:
            dirty = [i for i, v in enumerate(values) if v != written[i]]
        else:
            named = {ch.robot for ch in changes if ch.robot is not None}
            dirty = [i for i, v in enumerate(values)
                     if v != written[i] and (i in named or (written_i := written[i]) is None or v[1] != written_i[1])]
        if dirty:
            conn.execute(_ROBOT_WRITE, [self._robot_params(i, values[i]) for i in dirty])
        self._uncommitted = [(i, values[i]) for i in dirty]
        return applied

    def _committed(self) -> None:
        """The transaction of `_write` committed: remember what the robot rows now hold."""
        for i, v in self._uncommitted:
            self._written[i] = v
        self._uncommitted = []

    @staticmethod
    def _robot_values(r: RobotState) -> RobotValues:
        return (r.cell, r.task.id if r.task else None, r.last_action, r.best_distance, r.stall, r.moves, r.waits,
                r.fallbacks, r.step_asides, r.deliveries, r.collisions, r.index)

    def _robot_params(self, i: int, v: RobotValues) -> dict[str, Any]:
        return {
            "b_id": self._robot_ids[i], "cell": v[0], "task_id": v[1], "last_action": v[2], "best_distance": v[3], "stall": v[4],
            "moves": v[5], "waits": v[6], "fallbacks": v[7], "step_asides": v[8], "deliveries": v[9], "collisions": v[10],
        }

    def _apply_changes(self, s: Session, sim: FleetSim, changes: list[TaskChange], now: datetime) -> list[TaskChange]:
        """Write the tick's task changes: each applies only if its task still has the status the fleet last saw.

        The tasks' statuses are read first, locked (PostgreSQL: FOR UPDATE, so a cancel waits for this
        commit; SQLite: this transaction holds the write lock), so the changes that apply are known
        before writing: a task cancelled (or otherwise changed) since the fleet looked is dropped from
        the sim, as are its later changes of this tick. The others are merged per task (a task may change
        twice in one tick) and written as one executemany per set of columns, their events as one more.
        """
        conn = s.connection()
        ids = sorted({ch.task_id for ch in changes})
        current = dict(conn.execute(_TASK_STATUSES, {"b_ids": ids}).all())
        applied: list[TaskChange] = []
        events: list[dict[str, Any]] = []
        merged: dict[int, dict[str, Any]] = {}
        expected: dict[int, str] = {}
        refused: set[int] = set()
        for ch in changes:
            if ch.task_id in refused:
                continue
            if current.get(ch.task_id) != ch.old_status:
                # Cancelled (or otherwise changed, or deleted) since the fleet last looked: let it go.
                refused.add(ch.task_id)
                sim.drop_task(ch.task_id)
                continue
            values: dict[str, Any] = {"status": ch.status, "updated_at": now, "attempts": ch.attempts}
            if ch.status == QUEUED:
                values.update(robot_id=None, robot_index=None)
            elif ch.robot is not None:
                values.update(robot_id=self._robot_ids[ch.robot], robot_index=ch.robot)
            if ch.status in (COMPLETED, FAILED):
                values["finished_at"] = now
            route = self._route_of.get(ch.task_id) if ch.status == COMPLETED else None
            if route is not None:
                values.update(route_length=route.length, route_turns=route.turns, route_human_min=route.human_min)
            if ch.status == FAILED:
                values["error"] = ch.note
            expected.setdefault(ch.task_id, ch.old_status)
            merged.setdefault(ch.task_id, {}).update(values)
            current[ch.task_id] = ch.status
            applied.append(ch)
            events.append({"task_id": ch.task_id, "status": ch.status, "tick": ch.tick, "robot_index": ch.robot, "note": ch.note, "at": now})
        by_columns: dict[tuple[str, ...], list[dict[str, Any]]] = {}
        for task_id, values in merged.items():
            by_columns.setdefault(tuple(sorted(values)), []).append({"b_id": task_id, "b_old": expected[task_id], **values})
        for params in by_columns.values():
            result = conn.execute(_TASK_CHANGE, params)  # the SET columns are the parameters' other keys
            if conn.dialect.supports_sane_multi_rowcount and result.rowcount != len(params):  # the rows were locked above
                raise RuntimeError(f"fleet {self.fleet_id}: {len(params) - result.rowcount} task changes met a concurrent change")
        if events:
            conn.execute(insert(TaskEventRow), events)
        return applied

    # ------------------------------------------------------------ views
    def snapshot(self, sim: FleetSim, changes: list[TaskChange]) -> dict[str, Any]:
        """The WebSocket message of one tick. Each robot's ``route`` lists the ``[row, col]`` cells its planner's
        last plan puts it on, one per tick (`FleetSim.route`; empty when it stayed); ``near_human`` is true when
        a human stands closer than the fleet's MinDist (its priorities' ``min_dist``, else
        `warehouse.path_metrics.MIN_DIST`; Euclidean)."""
        near = self.route.near.tolist() if self.route is not None else [False] * len(sim.robots)
        xy = self._xy
        if len(xy) != sim.layout.height * sim.layout.width:  # each cell's [row, col], built once per layout
            width = sim.layout.width
            xy = self._xy = [[i // width, i % width] for i in range(sim.layout.height * width)]
        ids = self._robot_ids
        return {
            "type": "tick",
            "fleet_id": self.fleet_id,
            "tick": sim.tick_count,
            "robots": [
                {
                    "id": ids[r.index], "index": r.index, "cell": xy[r.cell], "status": r.status,
                    "task_id": r.task.id if r.task else None, "waits": r.waits, "fallbacks": r.fallbacks,
                    "deliveries": r.deliveries, "collisions": r.collisions,
                    "route": [xy[c] for c in sim.route(r.index)],
                    "near_human": near[r.index],
                }
                for r in sim.robots
            ],
            "humans": [xy[h] for h in sim.humans],
            "tasks": [
                {"task_id": c.task_id, "status": c.status, "previous": c.old_status, "robot_index": c.robot, "tick": c.tick, "note": c.note}
                for c in changes
            ],
            "collisions": sim.collisions,
        }


class FleetManager:
    """The fleets this process runs."""

    def __init__(self, db: Database, settings: Settings, owner: str, metrics: Metrics | None = None) -> None:
        self.db = db
        self.settings = settings
        self.owner = owner
        self.metrics = metrics
        self.cache = PolicyCache()
        self._runtimes: dict[int, FleetRuntime] = {}
        self._lock = threading.Lock()
        self.after_first_tick: Callable[[], None] | None = None
        """Called by each fleet's thread once, after its first tick (the serving process freezes its heap then)."""

    def start(self, fleet_id: int) -> FleetRuntime:
        """This process's thread of the fleet: the running one, or a new one.

        The thread is started under the lock: a thread not yet started is not
        alive, and a second caller in between (a start request and the lease
        supervisor's take-over, say) would otherwise start a second thread of
        the same fleet, and the two would overwrite each other's robot rows.
        """
        with self._lock:
            rt = self._runtimes.get(fleet_id)
            if rt is not None and rt.is_alive():
                return rt
            rt = FleetRuntime(self.db, fleet_id, self.settings, self.owner, self.cache, self.metrics)
            rt.after_first_tick = self.after_first_tick
            self._runtimes[fleet_id] = rt
            rt.start()
        return rt

    def get(self, fleet_id: int) -> FleetRuntime | None:
        with self._lock:
            rt = self._runtimes.get(fleet_id)
        return rt if rt is not None and rt.is_alive() else None

    def runtimes(self) -> list[FleetRuntime]:
        """The live runtimes of this process."""
        with self._lock:
            return [rt for rt in self._runtimes.values() if rt.is_alive()]

    def local_ids(self) -> list[int]:
        with self._lock:
            return [fid for fid, rt in self._runtimes.items() if rt.is_alive()]

    def forget_dead(self) -> list[int]:
        """Drop runtimes whose thread ended; returns their fleet ids."""
        with self._lock:
            dead = [fid for fid, rt in self._runtimes.items() if not rt.is_alive()]
            for fid in dead:
                del self._runtimes[fid]
        return dead

    def notify(self, fleet_id: int) -> None:
        """A task arrived: the fleet reads its queue on its next tick (and an idle fleet at rate 0 ticks now)."""
        rt = self.get(fleet_id)
        if rt is not None:
            rt.pending.set()
            rt.wake.set()

    def stop(self, fleet_id: int, timeout: float = 10.0) -> bool:
        """End this process's thread of the fleet, if any; returns False if it is still running after `timeout` s."""
        with self._lock:
            rt = self._runtimes.pop(fleet_id, None)
        if rt is None:
            return True
        rt.stop_event.set()
        rt.wake.set()
        if rt is not threading.current_thread():
            rt.join(timeout)
        if rt.is_alive():
            with self._lock:  # keep it known, so that a start waits for it rather than running the fleet twice
                self._runtimes.setdefault(fleet_id, rt)
            return False
        return True

    def stop_all(self, timeout: float = 5.0) -> list[int]:
        with self._lock:
            runtimes = list(self._runtimes.values())
            self._runtimes.clear()
        for rt in runtimes:
            rt.stop_event.set()
            rt.wake.set()
        for rt in runtimes:
            rt.join(timeout)
        return [rt.fleet_id for rt in runtimes]

