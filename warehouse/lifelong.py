"""Lifelong operation of a served fleet: tasks arrive continuously for a fixed number of ticks.

The fleet is the service's (`warehouse.fleet.FleetSim`, any of its planners:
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

Same layout, planner, policy, robots, humans, ticks and seed: the same result
(apart from the timings).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from warehouse.fleet import (
    ASSIGNED,
    COMPLETED,
    FAILED,
    NEEDS_POLICY,
    QUEUED,
    SIM_PLANNERS,
    FleetSim,
    QueuedTask,
)
from warehouse.layout import Layout
from warehouse.policy import Policy

TASK_STREAM = 5
"""First word of the task generator's seed: ``numpy.random.default_rng([TASK_STREAM, seed])``."""
MAX_ATTEMPTS = 3
"""Tries of a task before the stall rule fails it."""


class TaskStream:
    """The seeded stream of delivery tasks of a lifelong run (module docstring)."""

    def __init__(self, layout: Layout, seed: int) -> None:
        self.n_desks, self.n_goals = len(layout.desks), len(layout.goals)
        self.rng = np.random.default_rng([TASK_STREAM, seed])
        self.issued: list[QueuedTask] = []

    def next(self) -> QueuedTask:
        desk = int(self.rng.integers(self.n_desks))
        goal = int(self.rng.integers(self.n_goals))
        task = QueuedTask(len(self.issued), desk, goal, 0, MAX_ATTEMPTS)
        self.issued.append(task)
        return task

    def again(self, task_id: int, attempts: int) -> QueuedTask:
        """Task `task_id` queued again after `attempts` tries (it keeps its desk, goal and age)."""
        old = self.issued[task_id]
        return QueuedTask(old.id, old.desk, old.goal, attempts, MAX_ATTEMPTS)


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

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_fleet(layout: Layout, planner: str, policy: Policy | None, robots: int, humans: int, ticks: int) -> None:
    """Refuse a run that cannot start, with the argument at fault (ValueError)."""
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
             options: dict[str, Any]) -> None:
    """A few ticks of a throwaway fleet, so that loading the compiled kernels is not timed as planning."""
    sim = FleetSim.new(layout, policy, robots, humans, seed=0, planner=planner, **options)
    stream = TaskStream(layout, 0)
    for _ in range(2):
        sim.tick([stream.next() for _ in range(sim.idle_robots())])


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
    **options: Any,
) -> LifelongResult:
    """Run the fleet for `ticks` ticks on a task queue that never runs dry (module docstring).

    `robots` / `humans` None: the layout's robot / human start cells. `options` go to `FleetSim`
    (``fallback_after``, ``stuck_after``, ``q_mask``, ``q_row``, ``q_wait``, ``human_move_prob``). `on_tick(t)` is called
    after every tick (progress bars).
    """
    n_robots = len(layout.robot_starts) if robots is None else robots
    n_humans = len(layout.human_starts) if humans is None else humans
    check_fleet(layout, planner, policy, n_robots, n_humans, ticks)
    _warm_up(layout, policy, planner, n_robots, n_humans, options)
    sim = FleetSim.new(layout, policy, n_robots, n_humans, seed=seed, planner=planner, **options)
    stream = TaskStream(layout, seed)
    queue: list[QueuedTask] = []
    completed = requeued = failed = 0
    spent: list[float] = []
    for t in range(ticks):
        while len(queue) < sim.idle_robots():
            queue.append(stream.next())
        t0 = time.perf_counter()
        changes = sim.tick(queue)
        spent.append(time.perf_counter() - t0)
        taken = {c.task_id for c in changes if c.status == ASSIGNED}
        if taken:
            queue = [q for q in queue if q.id not in taken]
        for c in changes:
            if c.status == COMPLETED:
                completed += 1
            elif c.status == FAILED:
                failed += 1
            elif c.status == QUEUED:
                requeued += 1
                queue.append(stream.again(c.task_id, c.attempts))
                queue.sort(key=lambda q: q.id)  # the service dispatches the oldest first
        if on_tick is not None:
            on_tick(t + 1)
    ms = sorted(1000.0 * s for s in spent)
    deliveries = sum(r.deliveries for r in sim.robots)
    return LifelongResult(
        layout=layout.name, planner=planner, seed=seed, robots=n_robots, humans=len(sim.humans), ticks=ticks,
        deliveries=deliveries, deliveries_per_100=100.0 * deliveries / ticks,
        completed=completed, requeued=requeued, failed=failed, collisions=sim.collisions,
        waits=sum(r.waits for r in sim.robots), fallbacks=sum(r.fallbacks for r in sim.robots),
        step_asides=sum(r.step_asides for r in sim.robots), unvisited_rows=sim.unvisited_rows,
        ms_per_tick=statistics.fmean(ms), ms_per_tick_p95=ms[min(len(ms) - 1, int(0.95 * len(ms)))],
        ms_per_tick_max=ms[-1],
    )
