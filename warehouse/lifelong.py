"""The one world loop: every lifelong and delivery run, and every tick of the served fleet.

A tick of any world is `world_tick`: the world says where the robots are and
where they are heading (`World.begin_tick`), the planner decides every
robot's next cell through the planner protocol (`warehouse.planners`), and
the world carries the moves out (`World.end_tick`); `run_world` repeats it.
The worlds:

* the served fleet, `warehouse.fleet.FleetSim`: `FleetSim.tick` is one
  `world_tick` (tasks, the stall rule, the compiled move rule
  `warehouse.core.move_fleet`, humans walking, dispatch);
* `TaskWorld`: a `FleetSim` fed by a `TaskQueue` instead of the database:
  lifelong runs (`run_lifelong`, ``warehouse evaluate --lifelong``) and
  delivery runs (`run_deliveries`, the scalability study);
* `GoalWorld`: robots that get their next goal from a function whenever they
  reach one (no tasks, no dispatch), humans standing still or walking the
  seeded random walk (`warehouse.sim.move_humans`): `run_goals`, the PIBT
  studies (`benchmarks/pibt_lifelong.py`).

Lifelong runs (`run_lifelong`): tasks arrive continuously for a fixed number
of ticks. The fleet is the service's (`warehouse.fleet.FleetSim`, any of its planners:
``qtable``, ``pibt``, ``baseline``, ``qtable-greedy``); only the task queue is
simulated here instead of read from the database. The rules:

* **Robots** start on the layout's robot start cells (robot *i* on the *i*-th
  ``R`` in reading order, home desk *i* mod desks, as `FleetSim.new`); more
  robots than start cells are refused (``warehouse layout convert --robots N``
  places more on a MovingAI map, `warehouse.layout.with_robot_starts` on a
  layout with room below its desks). **Humans** start on the layout's human
  start cells (the first `humans` of them) and walk as in the service.
* **Tasks** (`TaskStream`): before every tick the queue is topped up to one
  waiting task per idle robot; task *k* has desk ``rng.integers(desks)``
  and goal ``rng.integers(goals)`` drawn in that order from
  ``numpy.random.default_rng([5, seed])``, and may be tried 3 times. The
  fleet's dispatcher gives each waiting task to the idle robot nearest its
  desk, so a robot back at its desk after a delivery takes the next task on
  the following tick (tasks are dispatched oldest first, as in the service). The robot walks to the task's desk (pick), to the goal
  (delivery) and back to its home desk (the task is then completed), as in
  the service. A task given up by the stall rule (`FleetSim.stuck_after`
  ticks without progress) goes back to the queue with its desk, goal and
  age, or fails after its third try.
* **Throughput** is deliveries (goals reached) per 100 ticks. The planning
  time of a tick is the wall time of `FleetSim.tick` (choosing the moves,
  moving, humans, bookkeeping; it is noisy on a busy machine: compare
  planners within one run; two ticks of a throwaway fleet run first, so
  that loading the compiled kernels is not counted). Collisions are counted by the simulation every
  tick (`FleetSim._check_collisions`), never assumed.

Route metrics (`warehouse.path_metrics`): a `TaskWorld` given a
`PathMetrics` feeds it every tick's robot and human cells and deliveries, so
lifelong and delivery runs report path length and turns per delivery, the
distance from the robots to the nearest human, the robot-ticks within MinDist
of one and the distance to the closest shelves (shelves are the static
obstacles). Measuring changes no move.

Same layout, planner, policy, robots, humans, ticks and seed: the same result
(apart from the timings).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from warehouse.layout import Layout, StaticGrid
from warehouse.path_metrics import MIN_DIST, OBSTACLES, PathMetrics
from warehouse.planners import Planner, RobotProgress, StepReport, build_planner
from warehouse.policy import Policy
from warehouse.sim import move_humans, neighbour_array

if TYPE_CHECKING:  # warehouse.fleet runs its ticks through this module: imported where needed, not at load
    from warehouse.fleet import FleetSim, QueuedTask, TaskChange

TASK_STREAM = 5
"""First word of the task generator's seed: ``numpy.random.default_rng([TASK_STREAM, seed])``."""
MAX_ATTEMPTS = 3
"""Tries of a task before the stall rule fails it."""


# ------------------------------------------------------------------ the loop
class World(Protocol):
    """What the world loop needs from a world."""

    def begin_tick(self) -> tuple[list[int], list[int], list[int], Sequence[RobotProgress] | None]:
        """Robot cells, goals (a robot with nothing to do has its own cell), blocked cells (humans), and
        each robot's progress when the world counts it (None: the planner counts it), all flat cells."""
        ...

    def end_tick(self, next_cells: list[int], report: StepReport) -> None:
        """Carry out the planner's answer (`report`: what it decided beyond the cells)."""
        ...


def world_tick(world: World, planner: Planner) -> float:
    """One tick of `world` planned by `planner`; returns the seconds the planner took."""
    positions, goals, blocked, progress = world.begin_tick()
    t0 = time.perf_counter()
    next_cells = planner.step_cells(positions, goals, blocked, progress)
    spent = time.perf_counter() - t0
    world.end_tick(next_cells, planner.last)
    return spent


@dataclass
class RunTimes:
    """Wall times of a `run_world`, per tick (seconds)."""

    tick_seconds: list[float] = field(default_factory=list)
    """Each whole tick (the world's work and the planner's)."""
    plan_seconds: list[float] = field(default_factory=list)
    """The planner's part of each tick."""


def run_world(world: World, planner: Planner, ticks: int, until: Callable[[], bool] | None = None,
              on_tick: Callable[[int], None] | None = None) -> RunTimes:
    """`world_tick` `ticks` times, or until `until()` is true before a tick; `on_tick(t)` after tick t."""
    times = RunTimes()
    for t in range(ticks):
        if until is not None and until():
            break
        t0 = time.perf_counter()
        times.plan_seconds.append(world_tick(world, planner))
        times.tick_seconds.append(time.perf_counter() - t0)
        if on_tick is not None:
            on_tick(t + 1)
    return times


# ------------------------------------------------------------------ fleets fed by a task queue
class TaskStream:
    """The seeded stream of delivery tasks of a lifelong run (module docstring)."""

    def __init__(self, layout: Layout, seed: int) -> None:
        self.n_desks, self.n_goals = len(layout.desks), len(layout.goals)
        self.rng = np.random.default_rng([TASK_STREAM, seed])
        self.issued: list[QueuedTask] = []

    def next(self) -> QueuedTask:
        from warehouse.fleet import QueuedTask

        desk = int(self.rng.integers(self.n_desks))
        goal = int(self.rng.integers(self.n_goals))
        task = QueuedTask(len(self.issued), desk, goal, 0, MAX_ATTEMPTS)
        self.issued.append(task)
        return task

    def again(self, task_id: int, attempts: int) -> QueuedTask:
        """Task `task_id` queued again after `attempts` tries (it keeps its desk, goal and age)."""
        from warehouse.fleet import QueuedTask

        old = self.issued[task_id]
        return QueuedTask(old.id, old.desk, old.goal, attempts, MAX_ATTEMPTS)


class TaskQueue:
    """The waiting tasks of a run without a database, and what became of them.

    With a `stream` (lifelong runs) the queue is topped up before every tick
    to one waiting task per idle robot, and a task given up by the stall rule
    goes back in age order (the service dispatches the oldest first).
    Without one (delivery runs) it starts with `tasks`, and a task given up
    goes to the back of the queue.
    """

    def __init__(self, tasks: Sequence[QueuedTask] = (), stream: TaskStream | None = None) -> None:
        self.waiting: list[QueuedTask] = list(tasks)
        self.stream = stream
        self.requested = len(self.waiting)
        self._by_id = {q.id: q for q in self.waiting}
        self.ended: dict[int, str] = {}
        """Task id -> completed or failed."""
        self.completed = self.failed = self.requeued = 0

    def top_up(self, idle: int) -> None:
        if self.stream is not None:
            while len(self.waiting) < idle:
                self.waiting.append(self.stream.next())

    def record(self, changes: Sequence[TaskChange]) -> None:
        from warehouse.fleet import ASSIGNED, COMPLETED, FAILED, QUEUED, QueuedTask

        taken = {c.task_id for c in changes if c.status == ASSIGNED}
        if taken:
            self.waiting = [q for q in self.waiting if q.id not in taken]
        for c in changes:
            if c.status == COMPLETED:
                self.completed += 1
                self.ended[c.task_id] = c.status
            elif c.status == FAILED:
                self.failed += 1
                self.ended[c.task_id] = c.status
            elif c.status == QUEUED:
                self.requeued += 1
                if self.stream is not None:
                    self.waiting.append(self.stream.again(c.task_id, c.attempts))
                    self.waiting.sort(key=lambda q: q.id)
                else:
                    old = self._by_id[c.task_id]
                    self.waiting.append(QueuedTask(old.id, old.desk, old.goal, c.attempts, old.max_attempts))

    @property
    def all_ended(self) -> bool:
        """Every task of a delivery run completed or failed."""
        return len(self.ended) == self.requested


class TaskWorld:
    """A `FleetSim` whose tasks come from a `TaskQueue` (a world for `run_world`); with `metrics`, every tick
    also feeds the route metrics."""

    def __init__(self, sim: FleetSim, tasks: TaskQueue, metrics: PathMetrics | None = None) -> None:
        self.sim = sim
        self.tasks = tasks
        self.metrics = metrics
        if metrics is not None:
            metrics.update([r.cell for r in sim.robots], sim.humans)

    def begin_tick(self) -> tuple[list[int], list[int], list[int], Sequence[RobotProgress] | None]:
        self.tasks.top_up(self.sim.idle_robots())
        self.sim.offer(self.tasks.waiting)
        return self.sim.begin_tick()

    def end_tick(self, next_cells: list[int], report: StepReport) -> None:
        sim = self.sim
        sim.end_tick(next_cells, report)
        self.tasks.record(sim.changes)
        if self.metrics is not None:
            self.metrics.update([r.cell for r in sim.robots], sim.humans, deliveries=delivered(sim.changes))


def delivered(changes: Sequence[TaskChange]) -> int:
    """Deliveries among a tick's task changes (a task turning to ``returning`` has reached its goal)."""
    from warehouse.fleet import RETURNING

    return sum(1 for c in changes if c.status == RETURNING)


def route_metrics(layout: Layout, robots: int, min_dist: float = MIN_DIST, obstacles: int = OBSTACLES) -> PathMetrics:
    """The route metrics of a fleet of `robots` on `layout` (shelves are the static obstacles)."""
    return PathMetrics.for_layout(layout, robots, min_dist=min_dist, obstacles=obstacles)


@dataclass(frozen=True)
class LifelongResult:
    """What a lifelong run measured."""

    layout: str
    planner: str
    seed: int
    robots: int
    humans: int
    ticks: int
    deliveries: int
    """Goals reached."""
    deliveries_per_100: float
    """Throughput: deliveries per 100 ticks."""
    completed: int
    """Tasks finished (back at the home desk after the delivery)."""
    requeued: int
    """Tasks given up by the stall rule and queued again."""
    failed: int
    """Tasks given up on their last try."""
    collisions: int
    """Robots on one cell, on a shelf or on a human, counted every tick (0 for the PIBT planners by construction)."""
    waits: int
    """Ticks busy robots stood still."""
    fallbacks: int
    """Moves of stalled robots taken by shortest distance instead of their Q-values (qtable planners)."""
    step_asides: int
    """Moves of idle robots pushed out of a busy robot's way."""
    unvisited_rows: int
    """qtable planner: robot-ticks whose Q-row training never changed, ordered by distance instead."""
    ms_per_tick: float
    """Mean planning time per tick (wall time of `FleetSim.tick`), milliseconds."""
    ms_per_tick_p95: float
    """95th percentile of the planning time per tick, milliseconds."""
    ms_per_tick_max: float
    """Longest tick, milliseconds."""
    ms_per_tick_median: float = 0.0
    """Median planning time per tick, milliseconds."""
    first_tick_ms: float = 0.0
    """The first tick of a fresh fleet in this process (the warm-up fleet's: loading the compiled kernels,
    building the distance rows its robots need), milliseconds."""
    deliveries_per_tick: float = 0.0
    """Throughput: deliveries per tick."""
    path_length_mean: float | None = None
    """Cells moved by the robots per delivery (`warehouse.path_metrics`; None: no delivery or not measured)."""
    turns_per_delivery: float | None = None
    """Quarter turns (90° = 1, 180° = 2) per delivery."""
    human_distance_mean: float | None = None
    """Mean over the robot-ticks of the Euclidean distance to the nearest human (None: no human)."""
    human_distance_min: float | None = None
    """Smallest distance from a robot to a human over the run."""
    ticks_near_humans: int | None = None
    """Robot-ticks with a human closer than `min_dist`."""
    obstacle_distance_mean: float | None = None
    """Mean over the robot-ticks of the mean distance to the 10 closest shelf cells."""
    min_dist: float = MIN_DIST
    """The MinDist of `ticks_near_humans`."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_fleet(layout: Layout, planner: str, policy: Policy | None, robots: int, humans: int, ticks: int) -> None:
    """Refuse a run that cannot start, with the argument at fault (ValueError)."""
    from warehouse.fleet import NEEDS_POLICY, SIM_PLANNERS

    if planner not in SIM_PLANNERS:
        raise ValueError(f"planner: expected one of {', '.join(SIM_PLANNERS)}, got {planner!r}")
    if planner in NEEDS_POLICY and policy is None:
        raise ValueError(f"policy: the {planner} planner needs a policy trained on the layout")
    if ticks < 1:
        raise ValueError(f"ticks: must be at least 1, got {ticks}")
    if robots < 1:
        raise ValueError(f"robots: must be at least 1, got {robots}")
    if robots > len(layout.robot_starts):
        raise ValueError(
            f"robots: {robots} robots but {layout.name} has {len(layout.robot_starts)} robot start cells ('R'); "
            "place more with `warehouse layout convert --robots N` (MovingAI maps) or in the layout file")
    if humans < 0:
        raise ValueError(f"humans: must be 0 or more, got {humans}")
    if humans > len(layout.human_starts):
        raise ValueError(f"humans: {humans} humans but {layout.name} has {len(layout.human_starts)} human start "
                         "cells ('H')")


def _warm_up(layout: Layout, policy: Policy | None, planner: str, robots: int, humans: int,
             options: dict[str, Any]) -> float:
    """A few ticks of a throwaway fleet, so that loading the compiled kernels is not timed as planning.
    Returns the seconds of its first tick."""
    from warehouse.fleet import FleetSim

    sim = FleetSim.new(layout, policy, robots, humans, seed=0, planner=planner, **options)
    times = run_world(TaskWorld(sim, TaskQueue(stream=TaskStream(layout, 0))), sim.planner_object, 2)
    return times.tick_seconds[0]


def run_lifelong(
    layout: Layout,
    policy: Policy | None,
    planner: str = "qtable",
    *,
    robots: int | None = None,
    humans: int | None = None,
    ticks: int = 1000,
    seed: int = 0,
    on_tick: Callable[[int], None] | None = None,
    measure_routes: bool = True,
    min_dist: float = MIN_DIST,
    **options: Any,
) -> LifelongResult:
    """Run the fleet for `ticks` ticks on a task queue that never runs dry (module docstring).

    `robots` / `humans` None: the layout's robot / human start cells. `options` go to `FleetSim`
    (``fallback_after``, ``stuck_after``, ``q_mask``, ``q_row``, ``q_wait``, ``human_move_prob``). `on_tick(t)` is called
    after every tick (progress bars). `measure_routes` False leaves the route metrics out (None), `min_dist` is
    their MinDist (`warehouse.path_metrics`).
    """
    from warehouse.fleet import FleetSim

    n_robots = len(layout.robot_starts) if robots is None else robots
    n_humans = len(layout.human_starts) if humans is None else humans
    check_fleet(layout, planner, policy, n_robots, n_humans, ticks)
    metrics = route_metrics(layout, n_robots, min_dist) if measure_routes else None
    first = _warm_up(layout, policy, planner, n_robots, n_humans, options)
    sim = FleetSim.new(layout, policy, n_robots, n_humans, seed=seed, planner=planner, **options)
    tasks = TaskQueue(stream=TaskStream(layout, seed))
    times = run_world(TaskWorld(sim, tasks, metrics), sim.planner_object, ticks, on_tick=on_tick)
    ms = sorted(1000.0 * s for s in times.tick_seconds)
    deliveries = sum(r.deliveries for r in sim.robots)
    figures = metrics.summary(deliveries) if metrics is not None else {}
    return LifelongResult(
        layout=layout.name, planner=planner, seed=seed, robots=n_robots, humans=len(sim.humans), ticks=ticks,
        deliveries=deliveries, deliveries_per_100=100.0 * deliveries / ticks,
        completed=tasks.completed, requeued=tasks.requeued, failed=tasks.failed, collisions=sim.collisions,
        waits=sum(r.waits for r in sim.robots), fallbacks=sum(r.fallbacks for r in sim.robots),
        step_asides=sum(r.step_asides for r in sim.robots), unvisited_rows=sim.unvisited_rows,
        ms_per_tick=statistics.fmean(ms), ms_per_tick_p95=ms[min(len(ms) - 1, int(0.95 * len(ms)))],
        ms_per_tick_max=ms[-1], ms_per_tick_median=statistics.median(ms), first_tick_ms=1000.0 * first,
        deliveries_per_tick=deliveries / ticks, min_dist=float(min_dist), **figures,
    )


@dataclass(frozen=True)
class DeliveryResult:
    """What a delivery run measured (`run_deliveries`)."""

    requested: int
    completed: int
    """Tasks finished (delivered and back at the home desk)."""
    failed: int
    requeued: int
    """Tasks given up by the stall rule and queued again."""
    ticks: int
    """Ticks until every task ended (or the limit)."""
    finished: bool
    """Every task completed or failed within the limit."""
    deliveries: int
    """Goals reached."""
    collisions: int
    waits: int
    fallbacks: int
    seconds: float
    """Wall time of the ticks."""
    route: dict[str, Any] = field(default_factory=dict)
    """The route metrics (`warehouse.path_metrics.METRIC_KEYS`; empty: not measured)."""


def run_deliveries(sim: FleetSim, deliveries: Sequence[tuple[int, int]], max_ticks: int,
                   max_attempts: int = MAX_ATTEMPTS, measure_routes: bool = True,
                   min_dist: float = MIN_DIST) -> DeliveryResult:
    """`deliveries` ((desk index, goal index) pairs, all queued at tick 0, task k has id k) done by the fleet
    `sim`, ticking until every task completed or failed or `sim.tick_count` reaches `max_ticks`; with
    `measure_routes`, the route metrics too (MinDist `min_dist`)."""
    from warehouse.fleet import QueuedTask

    for k, (d, g) in enumerate(deliveries):
        if not (0 <= d < len(sim.layout.desks) and 0 <= g < len(sim.layout.goals)):
            raise ValueError(f"deliveries[{k}]: ({d}, {g}) names no desk/goal of the layout")
    tasks = TaskQueue([QueuedTask(id=k, desk=d, goal=g, attempts=0, max_attempts=max_attempts)
                       for k, (d, g) in enumerate(deliveries)])
    metrics = route_metrics(sim.layout, len(sim.robots), min_dist) if measure_routes else None
    t0 = time.perf_counter()
    run_world(TaskWorld(sim, tasks, metrics), sim.planner_object, max(0, max_ticks - sim.tick_count),
              until=lambda: tasks.all_ended)
    return DeliveryResult(
        requested=tasks.requested, completed=tasks.completed, failed=tasks.failed, requeued=tasks.requeued,
        ticks=sim.tick_count, finished=tasks.all_ended, deliveries=sum(r.deliveries for r in sim.robots),
        collisions=sim.collisions, waits=sum(r.waits for r in sim.robots),
        fallbacks=sum(r.fallbacks for r in sim.robots), seconds=time.perf_counter() - t0,
        route=metrics.summary() if metrics is not None else {})


# ------------------------------------------------------------------ robots with a goal function
class GoalWorld:
    """Robots that each get a new goal from `next_goal(robot, cell)` whenever they reach theirs.

    The planner's cells are taken as they are (the protocol promises no
    conflict; `conflicts` counts any vertex, swap or human conflict all the
    same). Humans stand still, or with `human_rng` walk after the robots each
    tick (`warehouse.sim.move_humans`, never onto shelves, desks or robots).
    """

    def __init__(self, layout: Layout, starts: Sequence[int], next_goal: Callable[[int, int], int],
                 humans: Sequence[int] = (), human_rng: np.random.Generator | None = None,
                 human_move_prob: float = 0.5) -> None:
        self.layout = layout
        self.positions = list(starts)
        self.next_goal = next_goal
        self.goals = [next_goal(i, c) for i, c in enumerate(self.positions)]
        self.humans = list(humans)
        self.human_rng = human_rng
        self.human_move_prob = human_move_prob
        n = len(self.positions)
        self.reached = [0] * n
        """Goals reached per robot."""
        self.max_wait = [0] * n
        """Per robot, the longest stretch of ticks between two goals (or since the start)."""
        self.conflicts = 0
        self.ticks = 0
        self._since = [0] * n
        if human_rng is not None:
            desks = {layout.index(d) for d in layout.desks}
            self._forbidden = np.array([bool(b) or i in desks for i, b in enumerate(layout.shelf_mask)], np.bool_)
            self._nbrs = neighbour_array(layout)

    def begin_tick(self) -> tuple[list[int], list[int], list[int], Sequence[RobotProgress] | None]:
        return list(self.positions), list(self.goals), list(self.humans), None

    def end_tick(self, next_cells: list[int], report: StepReport) -> None:
        before, humans = self.positions, set(self.humans)
        self.conflicts += count_conflicts(before, next_cells, humans)
        self.positions = pos = list(next_cells)
        for i in range(len(pos)):
            self._since[i] += 1
            self.max_wait[i] = max(self.max_wait[i], self._since[i])
            if pos[i] == self.goals[i]:
                self.reached[i] += 1
                self._since[i] = 0
                self.goals[i] = self.next_goal(i, pos[i])
        if self.human_rng is not None and self.humans:
            occ = [0] * self.layout.n_cells
            for c in pos:
                occ[c] += 1
            for h in self.humans:
                occ[h] += 1
            move_humans(self.humans, occ, self._forbidden, self._nbrs, self.human_rng, self.human_move_prob)
        self.ticks += 1


def count_conflicts(before: Sequence[int], after: Sequence[int], humans: set[int]) -> int:
    """Vertex conflicts (1 if any two robots share a cell), swaps, and moves onto a human's cell."""
    n = int(len(set(after)) != len(after))
    back = {c: i for i, c in enumerate(before)}
    for i, (a, b) in enumerate(zip(before, after, strict=True)):
        j = back.get(b)
        if j is not None and j != i and after[j] == a:
            n += 1
        if b != a and b in humans:
            n += 1
    return n


@dataclass(frozen=True)
class GoalRunResult:
    """What `run_goals` measured."""

    reached: list[int]
    """Goals reached per robot."""
    ticks: int
    max_wait: list[int]
    """Per robot, the longest stretch of ticks between two goals (or since the start)."""
    conflicts: int = 0
    """Vertex, swap and human conflicts counted in the planner's answers (0 by the protocol)."""
    plan_seconds: float = 0.0
    """Wall time the planner took, all ticks."""


def run_goals(
    grid: Layout | StaticGrid,
    starts: Sequence[int],
    next_goal: Callable[[int, int], int],
    ticks: int,
    rng: np.random.Generator | None = None,
    humans: Sequence[int] = (),
    planner: str = "pibt",
    human_rng: np.random.Generator | None = None,
    **options: Any,
) -> GoalRunResult:
    """A `GoalWorld` on `grid` for `ticks` ticks, planned by `planner` (default plain PIBT).

    With `rng` the planner breaks ties at random from it (PIBT: equal distances), else in a fixed order.
    `humans` stand still, or walk with `human_rng` (which may be `rng`: one stream for both).
    `options` go to the planner (`warehouse.planners.PLANNERS`).
    """
    layout = grid.layout if isinstance(grid, StaticGrid) else grid
    if planner == "pibt":
        options.setdefault("ties", "random" if rng is not None else "fixed")
    plan = build_planner(planner, layout, rng if rng is not None else np.random.default_rng(0), **options)
    world = GoalWorld(layout, starts, next_goal, humans, human_rng)
    times = run_world(world, plan, ticks)
    return GoalRunResult(reached=world.reached, ticks=world.ticks, max_wait=world.max_wait,
                         conflicts=world.conflicts, plan_seconds=sum(times.plan_seconds))
