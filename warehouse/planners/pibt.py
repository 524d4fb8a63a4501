"""The PIBT planners: plain PIBT (``pibt``) and PIBT with Q-value preferences (``qtable``).

Both decide every robot's next cell at once with PIBT's step (`pibt_step`),
so their steps are collision-free by construction whatever the preference
orders; they differ in where the orders come from.

By default (``compiled=True``) they run the numba kernels of
`warehouse.pibt_kernels`: plain PIBT (its jam rule and long-stall rule
included) plans on arrays (`PibtKernels.plan`); the ``qtable`` planner,
whose Q-row reading is Python, takes the compiled list functions
(`distance_preferences`, `q_preferences`, `pibt_step`). Those return the
same cells in the same order, drawing the same random numbers, as the
pure-Python reference `warehouse.pibt`, which ``compiled=False`` runs: the
moves and the random stream are the same either way. The rules of the
``qtable`` orders (which row, which moves, untrained rows, near-ties,
waiting, stalled robots, the jam rule, no step away by choice) are those of
the served fleet, documented in `warehouse.fleet`.

Priorities are PIBT's own rule: a busy robot (goal not its cell) ranks by the
ticks since it started its leg (`RobotProgress.leg_ticks`), ties by robot
index, lower first; idle robots rank below every busy one. The served fleet's
`leg_ticks` carry its dead-end rule (`warehouse.fleet.RobotState.escape`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse import pibt as python_pibt
from warehouse import pibt_kernels
from warehouse.layout import Layout
from warehouse.pibt import Costs, PibtGrid
from warehouse.planners.base import (
    CellPlanner,
    RobotProgress,
    StepReport,
    Tracker,
)
from warehouse.planners.detour import Detour
from warehouse.planners.qrows import QRows
from warehouse.planners.route_costs import RouteCosts
from warehouse.policy import Policy
from warehouse.route import Priorities

JAM_COST = 10
"""The jam rule's default extra cost for the ``qtable`` planner."""
JAM_AFTER = 10
"""Ticks without progress after which a busy robot counts as jammed."""


@dataclass(frozen=True)
class PibtConfig:
    """Options of the ``pibt`` planner (plain PIBT, shortest-distance preferences)."""

    ties: Literal["random", "fixed"] = "random"
    """Candidates at equal distance: in random order (the planner's generator), or in action order."""
    jam_cost: int = 0
    """The jam rule: extra ticks a route is charged for entering a cell a human or a jammed robot stands on
    (0: off, so plain PIBT keeps Okumura et al.'s reachability guarantee)."""
    jam_after: int = JAM_AFTER
    """The jam rule: a busy robot counts as jammed after this many ticks without coming closer."""
    long_stall: int | None = None
    """A busy robot that has not come closer for this many ticks ranks staying last, so it steps back
    rather than wait (None: never; the served fleet uses 3 x its ``fallback_after``)."""
    compiled: bool = True
    """Run the compiled PIBT kernels (`warehouse.pibt_kernels`), or the pure-Python reference (`warehouse.pibt`);
    the same moves either way."""
    priorities: Priorities | None = None
    """The priorities' costs (None: off): entering a cell costs one tick plus its safety cost (`SafetyCosts`:
    shelves, walls and humans nearer than MinDist, eq. 3.2) in units of one move's length cost, in the cost-to-go
    maps and in each robot's ranking, and a turn K_t / 2 per quarter turn (`warehouse.planners.route_costs`)."""

    def __post_init__(self) -> None:
        _check_choice("ties", self.ties, ("random", "fixed"))
        _check_priorities(self.priorities)
        _check_ticks("jam_cost", self.jam_cost, 0)
        _check_ticks("jam_after", self.jam_after, 1)
        if self.long_stall is not None:
            _check_ticks("long_stall", self.long_stall, 0)
        _check_flag("compiled", self.compiled)


@dataclass(frozen=True)
class QTableConfig:
    """Options of the ``qtable`` planner (PIBT with Q-value preferences, the served fleet's default)."""

    policy: Policy | None = None
    """The trained policy whose Q-tables order the moves (required; robot i reads table i mod tables)."""
    fallback_after: int = 6
    """A busy robot that has not come closer for this many ticks takes shortest-distance preferences."""
    q_mask: Literal["static", "training"] = "static"
    """Rank by Q-values over every move the map allows, or put the moves training's masks forbid last."""
    q_wait: Literal["last", "discounted"] = "last"
    """4-column tables: staying ranks after every allowed move, or as if worth gamma x the best allowed Q-value."""
    q_row: Literal["uncontested", "observed"] = "uncontested"
    """Read the robot's row with no neighbour contested, or the row of the contested bits it observes."""
    near_tie_steps: int = 2
    """Moves within gamma ** near_tie_steps of the row's best positive value tie (by distance); 0: exact ties only."""
    q_away: Literal["after-wait", "q"] = "after-wait"
    """Moves that do not bring the robot closer rank after staying, or everything in Q order."""
    jam_cost: int = JAM_COST
    """The jam rule (as `PibtConfig.jam_cost`); on by default for this planner."""
    jam_after: int = JAM_AFTER
    """The jam rule: a busy robot counts as jammed after this many ticks without coming closer."""
    long_stall: int | None = None
    """A busy robot that has not come closer for this many ticks ranks staying last (None: 3 x
    `fallback_after`, the served fleet's rule)."""
    compiled: bool = True
    """Run the compiled PIBT kernels (`warehouse.pibt_kernels`), or the pure-Python reference (`warehouse.pibt`);
    the same moves either way."""
    priorities: Priorities | None = None
    """The priorities' costs, as `PibtConfig.priorities`, added to the Q-values in reward units (the turn and the
    humans' safety cost; None: off; the served fleet passes the policy's own, `Policy.priorities`)."""

    def __post_init__(self) -> None:
        _check_priorities(self.priorities)
        if not isinstance(self.policy, Policy):
            raise ValueError("policy: the qtable planners need a trained policy (policy=Policy), got "
                             f"{type(self.policy).__name__}")
        _check_ticks("fallback_after", self.fallback_after, 0)
        _check_choice("q_mask", self.q_mask, ("static", "training"))
        _check_choice("q_wait", self.q_wait, ("last", "discounted"))
        _check_choice("q_row", self.q_row, ("uncontested", "observed"))
        _check_ticks("near_tie_steps", self.near_tie_steps, 0)
        _check_choice("q_away", self.q_away, ("after-wait", "q"))
        _check_ticks("jam_cost", self.jam_cost, 0)
        _check_ticks("jam_after", self.jam_after, 1)
        if self.long_stall is not None:
            _check_ticks("long_stall", self.long_stall, 0)
        _check_flag("compiled", self.compiled)


def _check_priorities(value: object) -> None:
    if value is not None and not isinstance(value, Priorities):
        raise ValueError(f"priorities: expected a warehouse.route.Priorities or None, got {type(value).__name__}")


class SafetyCosts:
    """The safety priority as route costs: per cell, eq. 3.2's cost of standing there (`core.safety_map`: the
    N closest of the shelves, the walls around the map and the humans, nearer than MinDist, humans weighted),
    in units of one move's cost K_d (1 when K_d is 0), rounded to whole ticks for the route maps (`extra`).

    With a humans' reach above MinDist (`Priorities.human_reach`) each human also adds a clearance field
    (`clearance`) to the humans' part (`warehouse.planners.route_costs.RouteCosts.human_ticks`: the pibt, qtable
    and gpibt planners' maps and rankings), so routes keep to the aisles farther from people and robots keep out
    of a person's reach as they keep out of MinDist. The ``baseline`` planner leaves it out (`extra`'s
    ``clearance``): its windowed search would wait out its window rather than cross a field."""

    def __init__(self, layout: Layout, priorities: Priorities) -> None:
        from warehouse import core  # noqa: PLC0415 - the compiled core loads only for a fleet with priorities

        self.priorities = priorities
        shelves = layout.shelf_mask.astype(np.bool_)
        p = priorities
        self.shaping = core.new_shaping(layout.height, layout.width, shelves, True, length=p.length, energy=0.0,
                                        safety=p.safety, min_dist=p.min_dist, obstacles=p.obstacles,
                                        human_weight=p.human_weight)
        self.free = ~shelves
        self.unit = p.length if p.length > 0 else 1.0
        self._map = np.zeros(layout.n_cells, np.float64)
        self._static: np.ndarray | None = None
        self._safety_map = core.safety_map
        self.reach = p.reach
        """The humans' clearance in cells (`Priorities.reach`); the field is off when it is MinDist."""
        cells = np.arange(layout.n_cells)
        self._rows = (cells // layout.width).astype(np.float64)
        self._cols = (cells % layout.width).astype(np.float64)

    @property
    def on(self) -> bool:
        return self.priorities.safety > 0

    def ticks(self, humans: Sequence[int]) -> np.ndarray:
        """(cells,) float64 safety cost of each cell with the humans on `humans`, in ticks (units of K_d)."""
        self._safety_map(self.shaping, self.free, np.asarray(humans, np.int64), self._map)
        out: np.ndarray = self._map / self.unit
        return out

    def clearance(self, humans: Sequence[int]) -> np.ndarray:
        """(cells,) float64 the humans' clearance field in ticks: per human ``K_s x W x (reach - max(d, MinDist))``
        where d, the cell's Euclidean distance to the human, is below the reach (`Priorities.human_reach`), in units
        of K_d; zeros without humans, with the reach at MinDist, and off the floor."""
        at = np.asarray(humans, np.int64).reshape(-1)
        p = self.priorities
        if not at.size or self.reach <= p.min_dist:
            return np.zeros(self.free.shape[0])
        d = np.hypot(self._rows[:, None] - self._rows[at][None, :], self._cols[:, None] - self._cols[at][None, :])
        gap = np.clip(self.reach - np.maximum(d, p.min_dist), 0.0, None).sum(axis=1)
        out: np.ndarray = np.where(self.free, p.safety * p.human_weight * gap / self.unit, 0.0)
        return out

    def extra(self, humans: Sequence[int], clearance: bool = True) -> np.ndarray:
        """(cells,) int64 extra ticks of entering each cell with the humans on `humans` in a route map (with
        `clearance`, the clearance field included)."""
        cost = self.ticks(humans)
        out: np.ndarray = np.rint(cost + self.clearance(humans) if clearance else cost).astype(np.int64)
        return out

    def static_extra(self) -> np.ndarray:
        """`extra` with no human (the shelves and the walls only), computed once; a copy."""
        if self._static is None:
            self._static = self.extra(())
        out: np.ndarray = self._static.copy()
        return out


def _check_flag(name: str, value: object) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name}: must be True or False, got {value!r}")


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(repr(c) for c in choices)}, got {value!r}")


def _check_ticks(name: str, value: object, least: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or value < least:
        raise ValueError(f"{name}: must be a whole number >= {least}, got {value!r}")


class PibtPlanner(CellPlanner):
    """Plain PIBT (Okumura et al. 2022): preferences by shortest distance (or the jam rule's route costs)."""

    name = "pibt"

    def __init__(self, layout: Layout, config: PibtConfig, rng: np.random.Generator) -> None:
        self.layout = layout
        self.config = config
        self.rng = rng
        self.grid = PibtGrid(layout)
        self.tracker = Tracker(layout)
        self.last = StepReport()
        self.kernels = pibt_kernels.PibtKernels.for_grid(self.grid) if config.compiled else None
        """The compiled kernels of this grid (None: the pure-Python reference runs)."""
        self.safety = (SafetyCosts(layout, config.priorities)
                       if config.priorities is not None and config.priorities.safety > 0 else None)
        """The safety priority's route costs (None: off)."""
        route = (RouteCosts(layout, config.priorities, self.safety) if config.priorities is not None else None)
        self.route = route if route is not None and route.on else None
        """The energy and safety priorities in the preference orders (`warehouse.planners.route_costs`; None: off)."""
        detour = None if config.priorities is None else config.priorities.human_detour
        self.detour = None if detour is None else Detour(layout, detour)
        """Keeping away from people within each leg's time budget (`Priorities.human_detour`; None: off)."""
        self._q_ranked: set[int] = set()
        self._headings = np.full(0, -1, np.int64)
        self._ticks = np.zeros(layout.n_cells)
        """The humans' part of each cell's safety cost this tick, in ticks (`RouteCosts.human_ticks`)."""
        """Robots whose order this tick came from their Q-row with the priorities added (not re-ranked)."""
        # The same three functions with the same signatures, compiled or the reference.
        self.distance_preferences = python_pibt.distance_preferences
        self.q_preferences = python_pibt.q_preferences
        self.pibt_step = python_pibt.pibt_step
        if config.compiled:
            self.distance_preferences = pibt_kernels.distance_preferences
            self.q_preferences = pibt_kernels.q_preferences
            self.pibt_step = pibt_kernels.pibt_step

    def step_cells(
        self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
        progress: Sequence[RobotProgress] | None = None,
    ) -> list[int]:
        tracked = progress is None
        robots: Sequence[RobotProgress] = self.tracker.update(positions, goals) if progress is None else progress
        nxt = self._choose(list(positions), list(goals), list(blocked), robots)
        if tracked:
            self.tracker.moved(positions, goals, self.last, self._reset_on_wait())
        return nxt

    def _reset_on_wait(self) -> bool:
        return False

    def _plain(self) -> bool:
        """Whether the preferences are plain distance orders (`PibtKernels.plan` computes them itself)."""
        return self.detour is None

    def _preferences(self, positions: list[int], goals: list[int], busy: list[int], humans: list[int],
                     robots: Sequence[RobotProgress], dists: list[Costs] | None, report: StepReport) -> list[list[int]]:
        rng = self.rng if self.config.ties == "random" else None
        return self.distance_preferences(self.grid, positions, goals, rng, dists)

    def _choose(self, positions: list[int], goals: list[int], humans: list[int],
                robots: Sequence[RobotProgress]) -> list[int]:
        grid = self.grid
        n = len(positions)
        pos_arr = np.asarray(positions, np.int64).reshape(-1)
        goal_arr = np.asarray(goals, np.int64).reshape(-1)
        # idle: below every busy robot; busy: + 1 + ticks on the leg (the same float operations, per robot)
        prio_arr = (n - np.arange(n, dtype=np.float64)) / (n + 1) - 1.0
        busy_mask = goal_arr != pos_arr
        busy: list[int] = np.flatnonzero(busy_mask).tolist()
        if busy:
            legs = np.fromiter((robots[i].leg_ticks for i in busy), np.float64, len(busy))
            prio_arr[busy_mask] += 1.0 + legs
        dists: list[Costs] | None = None
        map_extra: np.ndarray | None = None
        jam_cost = self.config.jam_cost
        if (jam_cost > 0 or self.safety is not None) and busy:
            # The cost-to-go maps: with the ranking's costs on (`self.route`) the maps are distances and the
            # humans' safety cost enters the ranking only (`warehouse.planners.route_costs`).
            extra = (np.zeros(self.layout.n_cells, np.int64) if self.safety is None
                     else np.rint(self.route.human_ticks(humans)).astype(np.int64) if self.route is not None
                     else self.safety.extra(humans))
            for h in (humans if jam_cost > 0 else ()):
                extra[h] = max(extra[h], jam_cost)
            for i in (busy if jam_cost > 0 else ()):
                if robots[i].stall >= self.config.jam_after:
                    extra[positions[i]] = max(extra[positions[i]], jam_cost)
            if extra.any():
                targets = sorted({goals[i] for i in busy})
                cost_rows = grid.costs(targets, extra)
                row_of = {g: cost_rows[k] for k, g in enumerate(targets)}
                dists = [row_of[g] if g in row_of else grid.distances(g) for g in goals]  # idle robots: unused
                map_extra = extra
        report = StepReport()
        long_stall = self.config.long_stall
        stalled = [] if long_stall is None else [i for i in busy if robots[i].stall >= long_stall]
        route = self.route
        if route is not None:
            self._headings = route.observe(pos_arr)
            self._ticks = route.human_ticks(humans)
        if self.kernels is not None and self._plain() and route is None:
            # Plain PIBT on arrays: distance (or jam-rule cost) preferences, the long-stall rule and
            # the search, each a compiled call (`PibtKernels.plan`).
            rng = self.rng if self.config.ties == "random" else None
            stay_last = None
            if stalled:
                stay_last = np.zeros(n, np.bool_)
                stay_last[stalled] = True
            arr = self.kernels.plan(pos_arr, goal_arr, prio_arr, rng, humans, dists, stay_last)
        else:
            self._q_ranked = set()
            prefs = self._preferences(positions, goals, busy, humans, robots, dists, report)
            if route is not None:  # the energy and safety priorities: each order re-ranked by its move costs
                for i in range(n):
                    if i not in self._q_ranked:
                        cost = grid.distances(goals[i]) if dists is None else dists[i]
                        prefs[i] = route.rank(prefs[i], positions[i], goals[i], int(self._headings[i]), cost,
                                              self._ticks, map_extra)
            if self.detour is not None:  # keeping away from people while a leg has time to spare (detour.py)
                self.detour.rank(prefs, positions, goals, busy, humans, grid.distances,
                                 lambda i: bool(getattr(robots[i], "escape", 0)))
            for i in stalled:
                prefs[i] = [c for c in prefs[i] if c != positions[i]] + [positions[i]]  # long stall: stay last
            arr = np.asarray(self.pibt_step(grid, positions, prefs, prio_arr.tolist(), humans), np.int64)
        nxt: list[int] = arr.tolist()
        if n:  # each robot's move: the action whose neighbour is its next cell, -1 to stay
            hit = self.layout.neighbour_array[pos_arr] == arr.reshape(-1, 1)
            report.actions = np.where(arr == pos_arr, -1, hit.argmax(axis=1)).tolist()
        report.next_cells = nxt
        self.last = report
        return nxt


class QTablePlanner(PibtPlanner):
    """PIBT with each busy robot's preference order read from its Q-row (the served fleet's rules)."""

    name = "qtable"

    def __init__(self, layout: Layout, config: QTableConfig, rng: np.random.Generator) -> None:
        assert config.policy is not None  # QTableConfig refuses None
        self.q = QRows(config.policy)
        long_stall = 3 * config.fallback_after if config.long_stall is None else config.long_stall
        super().__init__(layout, PibtConfig(jam_cost=config.jam_cost, jam_after=config.jam_after,
                                            long_stall=long_stall, compiled=config.compiled,
                                            priorities=config.priorities), rng)
        self.qconfig = config

    def _reset_on_wait(self) -> bool:
        return self.q.wait_col

    def _plain(self) -> bool:
        return False

    def _preferences(self, positions: list[int], goals: list[int], busy: list[int], humans: list[int],
                     robots: Sequence[RobotProgress], dists: list[Costs] | None, report: StepReport) -> list[list[int]]:
        cfg, q, grid = self.qconfig, self.q, self.grid
        by_q = [i for i in busy if robots[i].stall < cfg.fallback_after and goals[i] in q.dest_of]
        prefs = self.distance_preferences(grid, positions, goals, self.rng, dists)
        if by_q:
            human = self.route.human_reward(self._ticks) if self.route is not None else np.zeros(0)
            occ, robot_at = q.occupancy(self.layout.n_cells, positions, humans)
            rows, masks, read = [], [], []
            for i in by_q:
                cell, dest = positions[i], q.dest_of[goals[i]]
                if cfg.q_mask == "static" and cfg.q_row == "uncontested":
                    s, mask = q.encoding.encode(cell, dest, 0), None  # nothing observed is needed
                else:
                    s, mask = q.observe(i, cell, dest, robots[i].last_action, occ, robot_at)
                    if cfg.q_row == "uncontested" and q.with_occ:
                        s = q.encoding.encode(cell, dest, 0)
                    if cfg.q_mask == "static":
                        mask = None  # q_preferences never offers a shelf or an off-grid move
                row = q.table(i)[s]
                if not row.size or bool(np.all(row == row[0])):
                    report.unvisited_rows += 1  # a row training never changed: keep the distance order
                    continue
                if self.route is not None:  # the turn and the humans' safety cost, in reward units
                    row = row - self.route.q_adjustment(cell, int(self._headings[i]), len(row), human)
                allowed = [True] * len(row) if mask is None else [bool(m) for m in mask] + [True] * (len(row) - len(mask))
                rows.append(row)
                masks.append(allowed)
                read.append(i)
            if read:
                q_prefs = self.q_preferences(grid, [positions[i] for i in read], np.asarray(rows, dtype=float),
                                        masks=masks, rng=self.rng, goals=[goals[i] for i in read],
                                        wait_discount=q.gamma if cfg.q_wait == "discounted" else None,
                                        near_tie=q.gamma ** cfg.near_tie_steps if cfg.near_tie_steps > 0 else None,
                                        distances=None if dists is None else [dists[i] for i in read])
                self._q_ranked = set(read)
                for i, p in zip(read, q_prefs, strict=True):
                    if cfg.q_away == "after-wait":  # no step away while staying is possible
                        here = positions[i]
                        cost = grid.distances(goals[i]) if dists is None else dists[i]
                        closer = [c for c in p if c != here and 0 <= cost[c] < cost[here]]
                        rest = [c for c in p if c != here and c not in closer]
                        if self.route is not None:  # among the closer moves: the turn, and people (route_costs)
                            closer, after = self._closer_by_route(i, here, closer)
                            rest = after + rest
                        p = closer + [here] + rest
                    prefs[i] = p
        report.fallback = set(busy) - set(by_q)
        return prefs

    def _closer_by_route(self, i: int, here: int, closer: list[int]) -> tuple[list[int], list[int]]:
        """Robot `i`'s closer moves (in Q order) re-ranked by their turn and the humans' safety cost in ticks
        (stable: the Q order among equal keys), split into those cheaper than waiting (one tick plus the humans'
        cost of staying) and the rest, which rank after staying."""
        route = self.route
        assert route is not None
        heading, human = int(self._headings[i]), self._ticks
        keyed = sorted(closer, key=lambda c: route.turn_ticks(heading, here, c) + float(human[c]))
        wait = 1.0 + float(human[here])
        ahead = [c for c in keyed if route.turn_ticks(heading, here, c) + float(human[c]) < wait]
        return ahead, [c for c in keyed if c not in ahead]
