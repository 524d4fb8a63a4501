"""The fleet simulation the service runs: robots moved by a planner, humans walking.

Pure logic, no database: `FleetSim.tick` takes the queued tasks and the
cancelled task ids and returns the task status changes of the tick; the
fleet runtime persists them. A tick is one `warehouse.lifelong.world_tick`:
`FleetSim.begin_tick` (tasks, the stall rule, goals), the planner's step
through the planner protocol (`warehouse.planners`, built from the fleet's
fields by `FleetSim.planner_options`; the fleet passes its robots' progress,
which it stores across restarts), then `FleetSim.end_tick` (the world's move
rule, counters, dispatch). Each robot's planned route is `FleetSim.route`.
Planners (`FleetSim.planner`):

* ``qtable`` (default): PIBT (`warehouse.pibt`, priority inheritance with
  backtracking) decides every robot's next cell at once, and each busy
  robot's preference order over its candidate cells comes from its Q-row
  (`warehouse.pibt.q_preferences`; `warehouse.planners.QTablePlanner`). The
  rules, in order:

  1. **Which row** (`q_row`): by default (``"uncontested"``) the row of the
     robot's cell and destination with no neighbour contested (contested
     bits 0, the same encoding as training). In training the contested bits
     and the dynamic mask are how a robot avoids others; under PIBT that is
     PIBT's job, and the rows of rarely seen bit patterns are the least
     trained, so their first choices point away from the destination more
     often (docs/design-notes.md). ``"observed"`` reads the row of the bits
     the robot observes, as `warehouse.qlearning.run_episodes`' ``observe``
     does.
  2. **Which moves** (`q_mask`): by default (``"static"``) only shelves and
     the grid's edge restrict the order; with ``"training"`` the moves
     training's dynamic mask and no-reversal rule forbid rank after the
     allowed ones.
  3. **Rows training never changed** (all values equal, e.g. all zero): the
     robot takes plain PIBT's shortest-distance order instead (counted in
     `unvisited_rows`, not persisted).
  4. **Ties and near-ties** (`near_tie_steps`, default 2): moves whose
     Q-value is at least gamma ** 2 × the row's best (positive) value count
     as equal to the best; equal values go by shortest distance to the
     destination, then at random. gamma ** 2 is what a detour of one step
     out and one back costs in a converged table (rewards only at the
     destinations, discount gamma per step), so a smaller gap is no real
     detour in the values, only training noise; a converged row's order is
     unchanged (its best moves all lead closer). 0: exact ties only.
  5. **Waiting** (`q_wait`): a table with a fifth column ranks staying by
     that column (`warehouse.pibt.STAY`). With 4 columns staying ranks after
     every allowed move by default (``"last"``); ``"discounted"`` ranks it as
     if its value were gamma × the row's best allowed value (waiting a tick,
     then taking the best move; not the default, see docs/design-notes.md).
  6. **Stalled robots**: a robot that has not come closer to its destination
     for `fallback_after` ticks takes shortest-distance preferences until it
     does (counted in ``fallbacks``).
  7. **The jam rule** (`jam_cost`, default `JAM_COST` = 10 for ``qtable``;
     `jam_after` = 10): wherever rules 3, 4 and 6 order by distance, the
     distance is the cost of the cheapest route to the destination when
     entering a cell a human stands on, or a busy robot that has not come
     closer for `jam_after` ticks (*jammed*), costs `jam_cost` ticks more
     than a free cell (`warehouse.pibt.PibtGrid.costs`, Dijkstra, this
     tick's positions). Robots then route round a human standing in a 1-wide
     aisle, and round a queue of robots stuck behind one, instead of joining
     it, which a human boxed in a 1-wide aisle otherwise makes them do.
     Guarantees: the same as the rest of the qtable rules (collision-freedom
     by construction, nothing about deadlocks). Where nothing is jammed and
     no human is in the way the order is unchanged.
  8. **No step away by choice** (`q_away`, default ``"after-wait"``): in
     a Q-ordered robot's list (rules 1, 2, 4, 5; rows of rule 3 and stalled
     robots are already in distance order), the moves that bring it closer to its destination
     (shorter route cost, rule 7's costs where the jam rule charges cells,
     else shortest distance) keep their Q-order and come first, then
     staying, then the other moves in Q-order. So a robot whose best move is
     taken waits for it rather than step away (each step away costs two
     ticks, out and back); it still steps away when pushed (PIBT then
     offers it every other cell) or long-stalled (docs/design-notes.md has
     the throughput it gains). ``"q"``: the Q-order throughout.
     Guarantees: collision-freedom,
     as every PIBT order; nothing else.
* ``pibt``: plain PIBT, shortest-distance preferences
  (`warehouse.pibt.distance_preferences`, ties at random); no policy needed.
  The jam rule is off by default (plain PIBT keeps Okumura et al.'s
  reachability guarantee, which needs shortest-distance preferences); with
  ``jam_cost`` > 0 it orders by the same route costs as rule 7 above.
* ``baseline``: prioritised space-time A* (`warehouse.planning`); no policy
  needed.
* ``qtable-greedy`` (not served; kept for comparison in the scalability
  study): each robot takes its greedy Q-move, and stalled robots take
  shortest-path fallback steps.

One world: whatever the planner chose, the robots move and the humans walk
by the compiled core's step of the lifelong world (`_move`,
`warehouse.core.move_fleet`), the rule training's lifelong stage learns in
(`warehouse.core.settle_moves`): a move off the grid, into a shelf, a human,
a cell a lower-index robot claimed, a swap, or into the cell of a robot that
stays is refused, and the robot waits in its cell. This module keeps
dispatch and task bookkeeping; the planners are in `warehouse.planners`.

With both PIBT planners priorities are PIBT's own rule: the ticks since a
robot started its leg, i.e. since it last reached a destination (ties by
robot index, lower first); idle robots rank below every busy one and stay
put unless a busy robot pushes them (a ``step_aside``), and humans are
blocked cells for the tick; humans then walk, never into a robot. **Long
stall**: a busy robot that has not come closer for 3 × `fallback_after`
ticks ranks staying last (it steps back rather than wait), so that a human
boxed in a 1-wide aisle between robots gets a way out (a heuristic: no
guarantee). No two robots share a cell or swap cells, nobody enters a shelf or a
human, by construction (`warehouse.pibt.pibt_step`). On deadlocks see
`warehouse.pibt` and docs/service.md: the highest-priority robot reaches its
goal on floors without dead ends or bridges; in pockets and 1-wide
corridors robots can block each other (never collide), and the stall rule
gives the task up after `stuck_after` ticks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from warehouse import core
from warehouse.distances import DistanceCache, nearest_in_order, steps_between
from warehouse.encoding import StateEncoding
from warehouse.layout import Layout
from warehouse.lifelong import world_tick
from warehouse.planners import Planner as PlannerProtocol
from warehouse.planners import RobotProgress, StepReport, build_planner
from warehouse.planners.pibt import JAM_AFTER as JAM_AFTER  # the jam rule's defaults, re-exported
from warehouse.planners.pibt import JAM_COST as JAM_COST
from warehouse.planners.qrows import QRows
from warehouse.policy import Policy
from warehouse.route import Priorities
from warehouse.sim import neighbour_array

QUEUED, ASSIGNED, PICKING, DELIVERING, RETURNING = "queued", "assigned", "picking", "delivering", "returning"
COMPLETED, CANCELLED, FAILED = "completed", "cancelled", "failed"
IN_FLIGHT = (ASSIGNED, PICKING, DELIVERING, RETURNING)
TERMINAL = (COMPLETED, CANCELLED, FAILED)
TASK_STATUSES = (QUEUED, *IN_FLIGHT, *TERMINAL)
IDLE = "idle"
Planner = Literal["qtable", "pibt", "baseline", "gpibt", "wppl"]
"""The planners the service runs: PIBT on the policy's Q-tables, plain PIBT, prioritised space-time A*, guided PIBT
and windowed guided PIBT with LNS repair."""
POLICY_FREE: tuple[Planner, ...] = ("pibt", "baseline", "gpibt", "wppl")
"""The service's planners that run without a policy (on a layout alone)."""
PLANNERS: tuple[Planner, ...] = ("qtable", *POLICY_FREE)
"""Every `Planner`, in the order the API and the dashboard list them (the same members as the Literal)."""
SimPlanner = Literal[Planner, "qtable-gpibt", "qtable-wppl", "qtable-greedy"]
"""`Planner`, plus guided PIBT and windowed PIBT with LNS with the policy's learned excess, and the greedy Q-moves
behind the world's move rule (lifelong runs and studies)."""
SIM_PLANNERS: tuple[SimPlanner, ...] = (*PLANNERS, "qtable-gpibt", "qtable-wppl", "qtable-greedy")
NEEDS_POLICY: tuple[SimPlanner, ...] = ("qtable", "qtable-gpibt", "qtable-wppl", "qtable-greedy")



@dataclass
class TaskState:
    """The task a robot is doing."""

    id: int
    desk: int
    goal: int
    status: str
    attempts: int
    max_attempts: int


@dataclass(frozen=True)
class QueuedTask:
    """A task waiting for a robot, as the dispatcher sees it (already in dispatch order)."""

    id: int
    desk: int
    goal: int
    attempts: int
    max_attempts: int


@dataclass(frozen=True)
class TaskChange:
    """One status change of one task, to be persisted with its tick."""

    task_id: int
    old_status: str
    status: str
    robot: int | None
    tick: int
    attempts: int
    note: str | None = None


@dataclass
class RobotState:
    index: int
    cell: int
    home_desk: int
    task: TaskState | None = None
    last_action: int = -1
    best_distance: int = -1
    """Closest the robot has come to its current destination on this leg (-1: leg not started)."""
    stall: int = 0
    """Ticks since the robot last came closer to its destination."""
    leg_ticks: int = 0
    """Ticks since the robot started its leg: its PIBT priority (not persisted; a restart starts it at 0), plus
    `escape` while that is set."""
    escape: int = 0
    """A robot that starts a leg in a dead end (`Layout.dead_end_mask`) ranks above every robot until it is out:
    the amount added to its `leg_ticks` for that (0: none). Without it, PIBT deadlocks in a pocket: the robot
    that has just arrived at the pocket's end ranks lowest, and the robots behind it, heading for the same end,
    would have to back out for it to leave (not persisted)."""
    moves: int = 0
    waits: int = 0
    fallbacks: int = 0
    step_asides: int = 0
    deliveries: int = 0
    collisions: int = 0

    @property
    def status(self) -> str:
        return self.task.status if self.task is not None else IDLE


@dataclass
class _Intent:
    action: int
    fallback: bool = False
    step_aside: bool = False


@dataclass
class FleetSim:
    """State and rules of one live fleet."""

    layout: Layout
    policy: Policy | None
    """The Q-tables robots act on (not needed by the baseline planner)."""
    robots: list[RobotState]
    humans: list[int]
    rng: np.random.Generator
    tick_count: int = 0
    collisions: int = 0
    human_move_prob: float = 0.5
    fallback_after: int = 6
    stuck_after: int = 400
    q_mask: Literal["static", "training"] = "static"
    """qtable planner: rank by Q-values over every move the map allows, or put the moves training's masks forbid last."""
    q_wait: Literal["last", "discounted"] = "last"
    """qtable planner, 4-column tables: staying ranks as if worth gamma x the best allowed Q-value, or after every allowed move."""
    q_row: Literal["uncontested", "observed"] = "uncontested"
    """qtable planner: read the robot's row with no neighbour contested, or the row of the contested bits it observes."""
    near_tie_steps: int = 2
    """qtable planner: moves within gamma ** near_tie_steps of the row's best positive value tie (by distance); 0: exact ties only."""
    q_away: Literal["after-wait", "q"] = "after-wait"
    """qtable planner: moves that do not bring the robot closer rank after staying, or everything in Q order."""
    jam_cost: int | None = None
    """PIBT planners, the jam rule: extra ticks a route is charged for entering a cell a human or a jammed robot
    stands on (0: off; None: the planner's default, `JAM_COST` for qtable, 0 for plain PIBT)."""
    jam_after: int = JAM_AFTER
    """PIBT planners, the jam rule: a busy robot counts as jammed after this many ticks without coming closer."""
    unvisited_rows: int = 0
    """qtable planner: preference orders read from a row whose values are all equal (never trained), so by distance."""
    planner: SimPlanner = "qtable"
    """Who chooses the moves: PIBT on the stored Q-tables, plain PIBT, prioritised space-time A*, guided PIBT
    (``gpibt``, `warehouse.planners.gpibt`) or windowed guided PIBT with LNS repair (``wppl``,
    `warehouse.planners.wppl`); see the modules."""
    compiled_pibt: bool = True
    """PIBT planners: run the compiled kernels (`warehouse.pibt_kernels`) or the pure-Python reference
    (`warehouse.pibt`); the same moves either way."""
    priorities: Priorities | None = None
    """The qtable, pibt, gpibt and baseline planners: the priorities' route costs (safety around shelves, walls and
    humans, `warehouse.planners.pibt.SafetyCosts`; turns, `warehouse.planners.route_costs`); None: the policy's own
    priorities (`Policy.priorities`, None for a policy trained without), else off."""

    def __post_init__(self) -> None:
        lay = self.layout
        if self.planner not in SIM_PLANNERS:
            raise ValueError(f"planner: expected one of {', '.join(SIM_PLANNERS)}, got {self.planner!r}")
        if self.jam_cost is not None and (not isinstance(self.jam_cost, int) or self.jam_cost < 0):
            raise ValueError(f"jam_cost: must be a whole number of ticks >= 0, got {self.jam_cost!r}")
        if self.q_away not in ("after-wait", "q"):
            raise ValueError(f"q_away: expected 'after-wait' or 'q', got {self.q_away!r}")
        if self.jam_after < 1:
            raise ValueError(f"jam_after: must be at least 1, got {self.jam_after}")
        if self.policy is None:
            if self.planner in NEEDS_POLICY:
                raise ValueError(f"policy: the {self.planner} planner needs a policy")
        else:
            self.encoding: StateEncoding = self.policy.encoding
        self._planner: PlannerProtocol = build_planner(self.planner, lay, self.rng, **self.planner_options())
        self._nbrs = lay.neighbours
        self._shelf: list[bool] = lay.shelf_mask.tolist()
        desk_cells = {lay.index(d) for d in lay.desks}
        self._human_forbidden = np.array([self._shelf[i] or i in desk_cells for i in range(lay.n_cells)], np.bool_)
        self._nbr_array = neighbour_array(lay)
        self._blocked = np.array(self._shelf, np.bool_)
        self._seen = np.full(lay.n_cells, -1, np.int64)  # scratch of core.settle_moves, left at -1
        self._mover_at = np.full(lay.n_cells, -1, np.int64)
        n, cells = len(self.robots), lay.n_cells
        # The arrays of `_move` (core.move_fleet), kept from tick to tick.
        self._world: dict[str, np.ndarray] = {
            "pos": np.zeros(n, np.int64), "active": np.ones(n, np.bool_), "actions": np.zeros(n, np.int64),
            "targets": np.zeros(n, np.int64), "crashed": np.zeros(n, np.int64), "occ": np.zeros(cells, np.int64),
            "robot_at": np.zeros(cells, np.int64), "human_occ": np.zeros(cells, np.int64),
            "hraw": np.zeros(1, np.uint64), "hst": np.zeros(5, np.int64)}
        self._move_kernel: Any = None
        self._n_desks = len(lay.desks)
        self._dest_cells = [lay.index(d) for d in lay.destinations]
        self._distances = DistanceCache.for_layout(lay)
        """Shortest distances to the destinations, computed when first needed (`warehouse.distances`)."""
        self._dist = _DestinationRows(self._distances, self._dest_cells)
        self._jam_cost = int(getattr(getattr(self._planner, "config", None), "jam_cost", 0))
        """The jam rule's extra cost in force (0: off)."""
        self._wait_col = self.policy is not None and self.policy.wait
        """5-action tables: column 4 (`warehouse.pibt.STAY`) is waiting; always allowed, and a wait clears
        the no-reversal rule (``last_action`` -1), as in training."""
        self._report: StepReport | None = None
        self._tick_in: tuple[Sequence[QueuedTask], set[int] | frozenset[int]] = ((), frozenset())
        self._changes: list[TaskChange] = []

    def planner_options(self) -> dict[str, Any]:
        """The options of this fleet's planner (`warehouse.planners.PLANNERS`), from the fleet's fields (read once,
        when the fleet is built)."""
        long_stall = 3 * self.fallback_after
        priorities = self.priorities if self.priorities is not None else (
            self.policy.priorities if self.policy is not None else None)
        extra: dict[str, Any] = {} if priorities is None else {"priorities": priorities}
        if self.planner == "qtable":
            return {"policy": self.policy, "fallback_after": self.fallback_after, "q_mask": self.q_mask,
                    "q_wait": self.q_wait, "q_row": self.q_row, "near_tie_steps": self.near_tie_steps,
                    "q_away": self.q_away, "jam_cost": JAM_COST if self.jam_cost is None else self.jam_cost,
                    "jam_after": self.jam_after, "long_stall": long_stall, "compiled": self.compiled_pibt, **extra}
        if self.planner == "pibt":
            return {"jam_cost": 0 if self.jam_cost is None else self.jam_cost, "jam_after": self.jam_after,
                    "long_stall": long_stall, "compiled": self.compiled_pibt, **extra}
        if self.planner == "baseline":
            return extra
        if self.planner == "qtable-greedy":
            return {"policy": self.policy, "fallback_after": self.fallback_after}
        if self.planner in ("gpibt", "wppl"):
            return {"budget_ms": None, **extra}  # by iteration count: a fleet's run depends on its seed, never the clock
        if self.planner in ("qtable-gpibt", "qtable-wppl"):
            return {"policy": self.policy, "budget_ms": None, **extra}
        return {}

    # ------------------------------------------------------------ construction
    @classmethod
    def new(
        cls,
        layout: Layout,
        policy: Policy | None,
        n_robots: int,
        n_humans: int,
        seed: int,
        **options: Any,
    ) -> FleetSim:
        """A fleet at its start cells: robot i on the i-th 'R' cell, humans on the 'H' cells."""
        robots = [
            RobotState(index=i, cell=layout.index(layout.robot_starts[i]), home_desk=i % len(layout.desks))
            for i in range(n_robots)
        ]
        humans = [layout.index(c) for c in layout.human_starts[:n_humans]]
        return cls(layout=layout, policy=policy, robots=robots, humans=humans, rng=np.random.default_rng(seed), **options)

    def rng_state(self) -> dict[str, Any]:
        return dict(self.rng.bit_generator.state)

    def set_rng_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state

    # ------------------------------------------------------------ queries
    def destination(self, robot: RobotState) -> int | None:
        """Index into `layout.destinations` of where the robot is heading, or None."""
        task = robot.task
        if task is None:
            return None
        if task.status == PICKING:
            return task.desk
        if task.status == DELIVERING:
            return self._n_desks + task.goal
        if task.status == RETURNING:
            return robot.home_desk
        return None

    def distance(self, dest: int, cell: int) -> int:
        return self._distances.distance(self._dest_cells[dest], cell)

    @property
    def busy(self) -> bool:
        return any(r.task is not None for r in self.robots)

    def idle_robots(self) -> int:
        return sum(1 for r in self.robots if r.task is None)

    def held_task_ids(self) -> list[int]:
        return [r.task.id for r in self.robots if r.task is not None]

    def drop_task(self, task_id: int) -> None:
        """Forget a task (it was cancelled, or the database refused a change): its robot becomes idle."""
        for r in self.robots:
            if r.task is not None and r.task.id == task_id:
                self._end_leg(r)
                r.task = None

    # ------------------------------------------------------------ the tick
    def tick(self, queued: Sequence[QueuedTask] = (), cancelled: set[int] | frozenset[int] = frozenset()) -> list[TaskChange]:
        """Advance one tick (`warehouse.lifelong.world_tick`); return the task status changes it made (in order)."""
        self.offer(queued, cancelled)
        world_tick(self, self._planner)
        return self._changes

    def offer(self, queued: Sequence[QueuedTask] = (), cancelled: set[int] | frozenset[int] = frozenset()) -> None:
        """The queued tasks (in dispatch order) and the cancelled task ids the next tick works with."""
        self._tick_in = (queued, cancelled)

    @property
    def changes(self) -> list[TaskChange]:
        """The task status changes of the last tick, in order."""
        return self._changes

    def begin_tick(self) -> tuple[list[int], list[int], list[int], Sequence[RobotProgress]]:
        """The world loop's first half: cancellations, legs advanced on arrival, the stall rule, then what
        the planner needs: robot cells, goals (an idle robot's goal is its own cell), humans, progress."""
        t = self.tick_count + 1
        changes: list[TaskChange] = []
        self._changes = changes
        queued, cancelled = self._tick_in
        for task_id in cancelled:
            self.drop_task(task_id)
        for r in self.robots:
            if r.task is not None and r.task.status == ASSIGNED:
                self._set_status(r, PICKING, t, changes)
        for r in self.robots:
            if r.task is not None:  # `_arrive` advances legs of robots with a task only
                self._arrive(r, t, changes)
        positions = [r.cell for r in self.robots]
        goals = list(positions)
        heading = [(r, dest) for r in self.robots if (dest := self.destination(r)) is not None]
        left = steps_between(self._distances, np.array([self._dest_cells[d] for _, d in heading], np.int64),
                             np.array([r.cell for r, _ in heading], np.int64)).tolist()
        dead_end = self.layout.dead_end_mask
        for (r, dest), steps_left in zip(heading, left, strict=True):
            if self._stuck(r, dest, t, changes, steps_left):
                continue
            if r.escape and not dead_end[r.cell]:  # out of the dead end: back to its own priority
                r.leg_ticks, r.escape = max(0, r.leg_ticks - r.escape), 0
            r.leg_ticks += 1
            goals[r.index] = self._dest_cells[dest]
        return positions, goals, list(self.humans), self.robots

    def end_tick(self, next_cells: list[int], report: StepReport) -> None:
        """The world loop's second half: the planner's moves through the world's move rule (`_move`), the
        robots' counters, legs advanced on arrival, dispatch, and the collision count."""
        t = self.tick_count + 1
        changes = self._changes
        queued, _ = self._tick_in
        self._tick_in = ((), frozenset())
        self.unvisited_rows += report.unvisited_rows
        self._report = report
        pibt_family = self.planner in ("qtable", "pibt")
        # The chosen moves: for PIBT those of `next_cells`; qtable-greedy's may conflict, and the world's
        # move rule refuses those.
        actions = list(report.actions)
        if not pibt_family:
            for r in self.robots:
                if actions[r.index] < 0 and r.task is not None:
                    r.waits += 1  # held back, or the policy's wait
                if r.index in report.cleared:
                    r.last_action = -1
        reset_on_wait = pibt_family and self._wait_col
        refused = self._move(actions)
        for r, action, no in zip(self.robots, actions, refused, strict=True):
            if action < 0 or no:
                if r.task is not None and (pibt_family or no):
                    r.waits += 1
                if reset_on_wait:
                    r.last_action = -1
                continue
            r.moves += 1
            if r.task is None:
                r.step_asides += 1
                r.last_action = -1
            else:
                r.last_action = action
                if r.index in report.fallback:
                    r.fallbacks += 1
        for r in self.robots:
            if r.task is not None:  # `_arrive` advances legs of robots with a task only
                self._arrive(r, t, changes)
        self._dispatch(queued, t, changes)
        self._check_collisions()
        self.tick_count = t

    @property
    def _tables(self) -> list[np.ndarray]:
        """The Q-table of each robot (qtable planners), as the planner reads them; assignable."""
        q = self._q_rows()
        return [q.table(r.index) for r in self.robots]

    @_tables.setter
    def _tables(self, tables: list[np.ndarray]) -> None:
        self._q_rows().set_tables(tables)

    def _q_rows(self) -> QRows:
        q = getattr(self._planner, "q", None)
        if not isinstance(q, QRows):
            raise ValueError(f"the {self.planner} planner reads no Q-tables")
        return q

    def _occupancy(self) -> list[int]:
        """Humans and robots per cell."""
        return QRows.occupancy(self.layout.n_cells, [r.cell for r in self.robots], self.humans)[0]

    def _observe(self, r: RobotState, dest: int, occ: list[int], robot_at: list[int]) -> tuple[int, list[int] | None]:
        """The robot's table row and the moves it may choose from (as in training; qtable planners)."""
        return self._q_rows().observe(r.index, r.cell, dest, r.last_action, occ, robot_at)

    @property
    def planner_object(self) -> PlannerProtocol:
        """The planner deciding this fleet's moves (`warehouse.planners`, built from `planner_options`)."""
        return self._planner

    def route(self, robot: int) -> list[int]:
        """The flat cells robot `robot`'s last plan puts it on, one per tick, starting with the cell planned
        for the last tick (space-time A*: its windowed route; PIBT: its next cell; empty when it stayed)."""
        if not 0 <= robot < len(self.robots):
            raise ValueError(f"robot: expected 0 to {len(self.robots) - 1}, got {robot}")
        return [] if self._report is None else self._report.route(robot)

    def _set_status(self, r: RobotState, status: str, t: int, changes: list[TaskChange], note: str | None = None) -> None:
        task = r.task
        assert task is not None
        changes.append(TaskChange(task.id, task.status, status, r.index, t, task.attempts, note))
        task.status = status
        self._end_leg(r)
        if status in (PICKING, DELIVERING, RETURNING) and self.layout.dead_end_mask[r.cell]:
            r.escape = 1 + max(x.leg_ticks for x in self.robots)
            r.leg_ticks = r.escape

    @staticmethod
    def _end_leg(r: RobotState) -> None:
        r.best_distance = -1
        r.stall = 0
        r.last_action = -1
        r.leg_ticks = 0
        r.escape = 0

    def _arrive(self, r: RobotState, t: int, changes: list[TaskChange]) -> None:
        """Advance the robot's legs while it stands on its destination (stage 4's pick, deliver, return)."""
        while r.task is not None:
            dest = self.destination(r)
            if dest is None or r.cell != self._dest_cells[dest]:
                return
            status = r.task.status
            if status == PICKING:
                self._set_status(r, DELIVERING, t, changes)
            elif status == DELIVERING:
                r.deliveries += 1
                self._set_status(r, RETURNING, t, changes)
            else:
                self._set_status(r, COMPLETED, t, changes)
                r.task = None

    # ------------------------------------------------------------ the world's rules
    def _stuck(self, r: RobotState, dest: int, t: int, changes: list[TaskChange], steps_left: int | None = None) -> bool:
        """Track the robot's progress on its leg (`steps_left`: its distance to `dest`, looked up when None);
        after `stuck_after` ticks without any, give its task up."""
        if steps_left is None:
            steps_left = self.distance(dest, r.cell)
        if r.best_distance < 0 or steps_left < r.best_distance:
            r.best_distance, r.stall = steps_left, 0
        else:
            r.stall += 1
        if r.stall >= self.stuck_after:
            self._give_up(r, t, changes)
            return True
        return False

    def _move(self, actions: list[int]) -> list[int]:
        """Move the robots (`actions[i]` < 0: stay) and walk the humans: `warehouse.core.move_fleet`, the
        world of training's lifelong stage (`core.settle_moves`: a refused move leaves the robot in its
        cell). Returns each robot's refusal (0: it moved, or stayed as asked; else `core.CRASH_*`)."""
        w = self._world
        w["pos"][:] = [r.cell for r in self.robots]
        w["actions"][:] = actions
        w["humans"] = np.array(self.humans, np.int64)  # the compiled code depends on the arrays' types, not sizes
        stream = core.RawStream(self.rng, refill=2 * len(self.humans) + 1) if self.humans else None
        if stream is not None:
            r = stream.reserve(2 * len(self.humans) + 1)
            w["hraw"], w["hst"] = r.raw, r.st
        args = (self._nbr_array, self._blocked, self._human_forbidden, w["pos"], w["active"], w["actions"],
                w["targets"], w["crashed"], w["occ"], w["robot_at"], w["human_occ"], w["humans"], self._seen,
                self._mover_at, w["hraw"], w["hst"], self.human_move_prob)
        if self._move_kernel is None:  # the argument types never change: look the compiled code up once
            self._move_kernel = core.compiled(core.move_fleet, args)
        self._move_kernel(*args)
        if stream is not None:
            stream.sync()
        for robot, cell in zip(self.robots, w["pos"].tolist(), strict=True):
            robot.cell = cell
        self.humans[:] = w["humans"].tolist()
        return w["crashed"].tolist()  # type: ignore[no-any-return]

    def _give_up(self, r: RobotState, t: int, changes: list[TaskChange]) -> None:
        """A failure in flight: re-queue the task, or fail it once it has used its attempts."""
        task = r.task
        assert task is not None
        why = f"robot {r.index} made no progress for {self.stuck_after} ticks"
        if task.attempts >= task.max_attempts:
            changes.append(TaskChange(task.id, task.status, FAILED, r.index, t, task.attempts, f"{why}; attempt {task.attempts} of {task.max_attempts}, failed"))
        else:
            changes.append(TaskChange(task.id, task.status, QUEUED, None, t, task.attempts, f"{why}; re-queued after attempt {task.attempts} of {task.max_attempts}"))
        self._end_leg(r)
        r.task = None

    # ------------------------------------------------------------ dispatch
    def _dispatch(self, queued: Sequence[QueuedTask], t: int, changes: list[TaskChange]) -> None:
        """Queued tasks (priority, then age) each go to the idle robot nearest to the task's desk (ties: the
        lower robot index), one compiled pass over the idle robots per task (`distances.nearest_in_order`)."""
        idle = [r for r in self.robots if r.task is None]
        tasks = list(queued)[:len(idle)]
        if not tasks:
            return
        cache = self._distances
        with cache.lock:
            rows = cache.rows(np.array([self._dest_cells[q.desk] for q in tasks], np.int64))
            chosen = nearest_in_order(cache.table, rows, cache.col, cache.unreachable,
                                      np.array([r.cell for r in idle], np.int64)).tolist()
        for q, k in zip(tasks, chosen, strict=True):
            best = idle[k]
            best.task = TaskState(q.id, q.desk, q.goal, ASSIGNED, q.attempts + 1, q.max_attempts)
            self._end_leg(best)
            changes.append(TaskChange(q.id, QUEUED, ASSIGNED, best.index, t, q.attempts + 1))

    # ------------------------------------------------------------ invariants
    def _check_collisions(self) -> None:
        """Count what must never happen: two robots on one cell, a robot on a shelf or on a human."""
        cells = self._world["pos"]  # the cells `_move` just gave every robot
        if not self.humans and np.unique(cells).shape[0] == cells.shape[0] and not self._blocked[cells].any():
            return  # nothing to count (the usual case), checked on arrays
        seen: dict[int, RobotState] = {}
        human_cells = set(self.humans)
        for r in self.robots:
            bad = self._shelf[r.cell] or r.cell in human_cells
            other = seen.get(r.cell)
            if other is not None:
                other.collisions += 1
                bad = True
            if bad:
                r.collisions += 1
                self.collisions += 1
            seen[r.cell] = r


class _DestinationRows:
    """``rows[dest][cell]``: steps from `cell` to destination `dest` (one int32 per cell, -1: unreachable),
    each row made from the shared distance cache when asked for (not kept here)."""

    def __init__(self, cache: DistanceCache, dest_cells: list[int]) -> None:
        self._cache = cache
        self._cells = dest_cells

    def __len__(self) -> int:
        return len(self._cells)

    def __getitem__(self, dest: int) -> np.ndarray:
        return self._cache.full(self._cells[dest])
