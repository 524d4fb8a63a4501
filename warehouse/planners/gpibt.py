"""The ``gpibt`` planner: guided PIBT, PIBT over cost-to-go maps that spread traffic (compiled).

What it does each tick (kernels and rules in `warehouse.gpibt_kernels`):

1. Edge costs from the fleet's recent traffic: an edge costs more when robots
   recently crossed it the other way (``contra``) or waited at its end
   (``wait``); the counts decay by ``decay`` per tick.
2. Per robot a cost-to-go map to its goal over those costs (reverse
   Dijkstra): always for a robot whose goal changed, and for up to
   ``refresh`` others, the oldest maps first, while the tick's time budget
   (``budget_ms``) lasts. With ``budget_ms=None`` exactly ``refresh`` maps
   are refreshed per tick, so a run depends on nothing but its seed.
3. PIBT: each robot ranks its cell and its free neighbours by its map (ties
   at random from the planner's generator; an occupied cell 0.5 dearer with
   ``occupied_last``; staying last for a robot whose shortest distance to its
   goal has not improved for ``long_stall`` ticks, the served fleet's rule),
   and PIBT's
   priority-inheritance search decides every robot's next cell, so the step
   has no vertex or swap conflict whatever the maps say.

Priorities are PIBT's: a busy robot ranks by the ticks since its leg started
(`RobotProgress.leg_ticks` when the caller gives it, else counted here), ties
by a random order drawn once; idle robots (goal = cell) rank below every busy one.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse import gpibt_kernels as k
from warehouse.layout import Layout
from warehouse.planners.base import CellPlanner, RobotProgress, StepReport
from warehouse.planners.detour import Detour
from warehouse.planners.route_costs import RouteCosts
from warehouse.route import Priorities

REFRESH_CHUNK = 4
"""Maps refreshed between two looks at the clock when a time budget is set."""
REFRESH_SHARE = 0.6
"""Map refreshing stops once this share of the tick's budget is spent (the rest is for PIBT and the bookkeeping)."""
MAP_BYTES = 512 << 20
"""``maps="auto"``: per-robot maps while they take at most this many bytes (16 per robot and cell), else shared."""
MAP_MODES = ("auto", "robot", "shared")


@dataclass(frozen=True)
class GpibtConfig:
    """Options of the ``gpibt`` planner (guided PIBT). Defaults chosen on POGEMA's warehouse seeds 10-12 and
    random maps 010-017, never on the instances reported (docs/results/pogema/ablation: each ingredient's part)."""

    contra: float = 1.0
    """Extra cost of an edge per robot (decayed count) that recently crossed it the other way (0: off)."""
    wait: float = 0.5
    """Extra cost of entering a cell per busy robot (decayed count) that recently waited on it (0: off)."""
    decay: float = 0.9
    """Per-tick factor of the traffic counts (0: only the last tick counts; must be below 1)."""
    refresh: int = 64
    """Cost-to-go maps refreshed per tick beyond those of robots with a new goal, oldest first (0: none)."""
    budget_ms: float | None = 20.0
    """Time budget per tick in milliseconds: map refreshing stops once 60 % of it is spent (None: no clock, so the run
    depends only on the seed and ``refresh``)."""
    occupied_last: bool = True
    """A cell another robot stands on costs 0.5 more than its map says (a free cell first at about equal cost)."""
    long_stall: int | None = 18
    """A busy robot whose shortest distance to its goal has not come below its best for this many ticks ranks
    staying last, so it steps aside rather than wait (None: never)."""
    maps: str = "auto"
    """Where the guidance comes from: ``robot``, a cost-to-go map per robot (above); ``shared``, for fleets too
    large for those, the layout's shared distance rows plus the traffic on the first step
    (`warehouse.planners.gpibt_shared`); ``auto``, per-robot maps while they fit in 512 MiB (`MAP_BYTES`; 16 bytes
    per robot and cell), else shared."""
    sparse: float | None = None
    """Fleet density (robots per free cell) below which the traffic costs fade: ``contra`` and ``wait`` are
    multiplied by ``min(1, density / sparse)``, so a sparse fleet follows near-shortest paths and a dense one
    spreads out (None: full costs at every density)."""
    swap: bool = False
    """LaCAM3's swap rule inside PIBT: two robots that must pass each other in a corridor rotate through the
    nearest junction instead of pushing each other back (`warehouse.gpibt_kernels.pibt_swap_search`)."""
    priorities: Priorities | None = None
    """The priorities' costs (None: off): with a safety weight every edge also costs the humans' part of its end
    cell's safety cost (`warehouse.planners.pibt.SafetyCosts`, as the humans stand, with the clearance field of a
    humans' reach, `Priorities.human_reach`; every busy robot's map is refreshed each tick), and each robot's ranking adds the candidate's humans' part and its turn's cost
    (`warehouse.planners.route_costs`)."""

    def __post_init__(self) -> None:
        for name in ("contra", "wait"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0:
                raise ValueError(f"{name}: must be a number >= 0, got {value!r}")
        if isinstance(self.decay, bool) or not isinstance(self.decay, int | float) or not 0 <= self.decay < 1:
            raise ValueError(f"decay: must be a number in [0, 1), got {self.decay!r}")
        if isinstance(self.refresh, bool) or not isinstance(self.refresh, int) or self.refresh < 0:
            raise ValueError(f"refresh: must be a whole number >= 0, got {self.refresh!r}")
        if self.budget_ms is not None and (isinstance(self.budget_ms, bool) or not isinstance(self.budget_ms, int | float)
                                           or not self.budget_ms > 0):
            raise ValueError(f"budget_ms: must be a number > 0 or None, got {self.budget_ms!r}")
        if self.sparse is not None and (isinstance(self.sparse, bool) or not isinstance(self.sparse, int | float)
                                        or not 0 < self.sparse <= 1):
            raise ValueError(f"sparse: must be a number in (0, 1] or None, got {self.sparse!r}")
        if self.long_stall is not None and (isinstance(self.long_stall, bool) or not isinstance(self.long_stall, int)
                                            or self.long_stall < 1):
            raise ValueError(f"long_stall: must be a whole number >= 1 or None, got {self.long_stall!r}")
        if self.maps not in MAP_MODES:
            raise ValueError(f"maps: expected one of {', '.join(MAP_MODES)}, got {self.maps!r}")
        for name in ("occupied_last", "swap"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name}: must be True or False, got {getattr(self, name)!r}")
        if self.priorities is not None and not isinstance(self.priorities, Priorities):
            raise ValueError(f"priorities: expected a warehouse.route.Priorities or None, got "
                             f"{type(self.priorities).__name__}")


class GpibtPlanner(CellPlanner):
    """Guided PIBT (module docstring): compiled, with a per-tick time budget."""

    name = "gpibt"
    needs_dist = False
    """Whether every robot's unit-distance row (`dist`) is kept even without the stall and swap rules (a subclass
    that reads it sets this)."""

    def __init__(self, layout: Layout, config: GpibtConfig, rng: np.random.Generator) -> None:
        self.layout = layout
        self.config = config
        self.rng = rng
        self.free = ~np.asarray(layout.shelf_mask, dtype=bool)
        self.n_free = max(1, int(self.free.sum()))
        self.nbrs = k.neighbour_table(self.free, layout.height, layout.width)
        n_cells = layout.n_cells
        self.flow = np.zeros((n_cells, 4))
        self.waits = np.zeros(n_cells)
        self.table = np.zeros((0, n_cells))
        """Row i: robot i's cost-to-go map to `goal_of[i]`."""
        self.goal_of = np.zeros(0, np.int64)
        self.age = np.zeros(0, np.int64)
        """Ticks since each robot's map was computed."""
        self.leg_ticks = np.zeros(0, np.int64)
        self.tie = np.zeros(0)
        self.dist = np.zeros((0, n_cells))
        """Row i: shortest distance (unit costs) to robot i's goal, for the long-stall rule."""
        self.best = np.zeros(0)
        self.stall = np.zeros(0, np.int64)
        self.unit = k.edge_weights(self.nbrs, self.flow, self.waits, 0.0, 0.0)
        self.shared = False
        """Shared-maps mode in force (`GpibtConfig.maps`), decided when the fleet's size is known."""
        self.last = StepReport()
        self.route: RouteCosts | None = None
        """The energy and safety priorities (None: off)."""
        p = config.priorities
        if p is not None and (p.safety > 0 or p.energy > 0):
            from warehouse.planners.pibt import SafetyCosts  # noqa: PLC0415 - pibt's module imports the compiled core

            self.route = RouteCosts(layout, p, SafetyCosts(layout, p) if p.safety > 0 else None)
        self.detour = None if p is None or p.human_detour is None else Detour(layout, p.human_detour)
        """Keeping away from people within each leg's time budget (`Priorities.human_detour`; None: off; the
        shared-maps mode leaves it out)."""
        if self.detour is not None:
            self.needs_dist = True  # the budget counts unit moves (`dist`)

    def uses_shared_maps(self, n: int) -> bool:
        """Whether `n` robots run in shared-maps mode (`GpibtConfig.maps`)."""
        if self.config.maps == "auto":
            return 16 * n * self.layout.n_cells > MAP_BYTES
        return self.config.maps == "shared"

    def _resize(self, n: int) -> None:
        self.shared = self.uses_shared_maps(n)
        if self.shared:
            self._resize_shared(n)
            return
        self.table = np.zeros((n, self.layout.n_cells))
        self.goal_of = np.full(n, -1, np.int64)
        self.age = np.zeros(n, np.int64)
        self.leg_ticks = np.zeros(n, np.int64)
        self.tie = self.rng.permutation(n).astype(np.float64) / (n + 1)
        self.dist = np.zeros((n, self.layout.n_cells))
        self.best = np.full(n, k.UNREACHABLE)
        self.stall = np.zeros(n, np.int64)

    def step_cells(self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
                   progress: Sequence[RobotProgress] | None = None) -> list[int]:
        start = time.perf_counter()
        cfg = self.config
        pos = np.asarray(positions, np.int64)
        goal = np.asarray(goals, np.int64)
        n = pos.shape[0]
        if self.goal_of.shape[0] != n:
            self._resize(n)
        if self.shared:
            return self._step_shared(positions, pos, goal, blocked, progress)
        # Priorities: ticks since the leg started (a new leg on a new goal or on reaching it).
        new_leg, busy, ranking = self._priorities(pos, goal, progress)
        # Cost-to-go maps: robots with a new goal always, then the oldest maps while the budget lasts.
        fade = 1.0 if cfg.sparse is None else min(1.0, n / (self.n_free * cfg.sparse))
        weights = k.edge_weights(self.nbrs, self.flow, self.waits, fade * cfg.contra, fade * cfg.wait)
        self.age += 1
        route = self.route
        ticks = np.zeros(0)
        if route is not None:
            heading = route.observe(pos)
            ticks = route.human_ticks(blocked)
            if route.safety is not None:  # every edge also costs the humans' safety cost of its end, as they stand now
                weights = np.where(self.nbrs >= 0, weights + np.rint(ticks)[np.maximum(self.nbrs, 0)], weights)
        fresh = goal != self.goal_of
        if route is not None and route.safety is not None:
            fresh |= busy  # the humans moved: every busy robot's map again
        must = np.flatnonzero(fresh)
        if must.size:
            k.cost_rows(self.nbrs, weights, goal[must], must, self.table)
            new_goal = np.flatnonzero(goal != self.goal_of)
            if (cfg.long_stall is not None or cfg.swap or self.needs_dist) and new_goal.size:
                k.cost_rows(self.nbrs, self.unit, goal[new_goal], new_goal, self.dist)
            self.goal_of[must] = goal[must]
            self.age[must] = 0
        stay_last = np.zeros(n, np.bool_)
        if cfg.long_stall is not None:
            self.best[new_leg] = k.UNREACHABLE
            left = self.dist[np.arange(n), pos]
            closer = left < self.best
            self.best[closer] = left[closer]
            self.stall[closer | ~busy] = 0
            self.stall[~closer & busy] += 1
            stay_last = busy & (self.stall >= cfg.long_stall)
        if cfg.refresh > 0 and (cfg.contra > 0 or cfg.wait > 0):
            stale = np.flatnonzero((self.age > 0) & busy)
            stale = stale[np.argsort(-self.age[stale], kind="stable")][: cfg.refresh]
            step = max(1, stale.shape[0]) if cfg.budget_ms is None else REFRESH_CHUNK
            for a in range(0, stale.shape[0], step):
                if cfg.budget_ms is not None and 1000 * (time.perf_counter() - start) > REFRESH_SHARE * cfg.budget_ms:
                    break
                rows = stale[a:a + step]
                k.cost_rows(self.nbrs, weights, goal[rows], rows, self.table)
                self.age[rows] = 0
        human = np.zeros(self.layout.n_cells, np.bool_)
        if len(blocked):
            human[np.asarray(blocked, np.int64)] = True
        noise = self.rng.random((n, 5)) * 1e-3
        if route is not None:
            noise += self._route_keys(route, pos, goal, heading, ticks)
        if self.detour is not None:
            self._detour_keys(pos, goal, busy, blocked, noise, progress)
        nxt = self._plan(pos, goal, busy, noise, human, ranking, stay_last)
        return self._finish(positions, pos, nxt, goal)

    # ------------------------------------------------------------------ shared-maps mode

    def _resize_shared(self, n: int) -> None:
        from warehouse.distances import DistanceCache

        self.cache = DistanceCache.for_layout(self.layout)
        self.table = np.zeros((0, self.layout.n_cells))
        self.dist = np.zeros((0, self.layout.n_cells))
        self.goal_of = np.full(n, -1, np.int64)
        self.age = np.zeros(n, np.int64)
        self.leg_ticks = np.zeros(n, np.int64)
        self.tie = self.rng.permutation(n).astype(np.float64) / (n + 1)
        self.best = np.full(n, k.UNREACHABLE)
        self.stall = np.zeros(n, np.int64)

    def _step_shared(self, positions: Sequence[int], pos: np.ndarray, goal: np.ndarray, blocked: Sequence[int],
                     progress: Sequence[RobotProgress] | None) -> list[int]:
        """`step_cells` in shared-maps mode: the same priorities and rules, distances from the shared cache."""
        from warehouse.planners.gpibt_shared import shared_step

        cfg = self.config
        n = pos.shape[0]
        new_leg, busy, ranking = self._priorities(pos, goal, progress)
        self.goal_of[:] = goal
        cache = self.cache
        human = np.zeros(self.layout.n_cells, np.bool_)
        if len(blocked):
            human[np.asarray(blocked, np.int64)] = True
        noise = self.rng.random((n, 5)) * 1e-3
        with cache.lock:
            rows = cache.rows(goal)
            stay_last = np.zeros(n, np.bool_)
            if cfg.long_stall is not None:
                raw = cache.table[rows, cache.col[pos]]
                left = np.where(raw == cache.unreachable, k.UNREACHABLE, raw.astype(np.float64))
                self.best[new_leg] = k.UNREACHABLE
                closer = left < self.best
                self.best[closer] = left[closer]
                self.stall[closer | ~busy] = 0
                self.stall[~closer & busy] += 1
                stay_last = busy & (self.stall >= cfg.long_stall)
            nxt = shared_step(self.nbrs, pos, cache.table, rows, cache.col, cache.unreachable, self.flow,
                              self.waits, float(cfg.contra), float(cfg.wait), noise, human, ranking,
                              cfg.occupied_last, stay_last)
        return self._finish(positions, pos, nxt, goal)

    def _priorities(self, pos: np.ndarray, goal: np.ndarray, progress: Sequence[RobotProgress] | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """PIBT's priorities this tick: which robots start a leg (a new goal, or reaching it), which are busy, and
        the robots in planning order (busy ones by ticks since their leg started, then the drawn tie order)."""
        new_leg = (goal != self.goal_of) | (goal == pos)
        self.leg_ticks[new_leg] = 0
        busy = goal != pos
        self.leg_ticks[busy] += 1
        legs = self.leg_ticks if progress is None else np.array([p.leg_ticks for p in progress], np.int64)
        priority = np.where(busy, 1.0 + legs + self.tie, self.tie - 1.0)
        return new_leg, busy, np.argsort(-priority, kind="stable")

    def _finish(self, positions: Sequence[int], pos: np.ndarray, nxt: np.ndarray, goal: np.ndarray) -> list[int]:
        """The tick's traffic counts decayed and updated with its moves; the moves as cells and as a report."""
        k.decay_flow(self.nbrs, self.flow, self.waits, pos, nxt, goal, float(self.config.decay))
        out: list[int] = nxt.tolist()
        nb = self.layout.neighbours
        self.last = StepReport(actions=[-1 if c == p else nb[p].index(c) for p, c in zip(positions, out, strict=True)],
                               next_cells=out)
        return out

    def _plan(self, pos: np.ndarray, goal: np.ndarray, busy: np.ndarray, noise: np.ndarray, human: np.ndarray,
              ranking: np.ndarray, stay_last: np.ndarray) -> np.ndarray:
        """PIBT over the cost-to-go rows (`gpibt_kernels.plan_step`, or `plan_step_swap` with the swap rule); a
        subclass may adjust the rows it ranks by."""
        cfg = self.config
        if cfg.swap:
            return k.plan_step_swap(self.nbrs, pos, self.table, noise, human, ranking, cfg.occupied_last, stay_last,
                                    goal, self.dist)
        return k.plan_step(self.nbrs, pos, self.table, noise, human, ranking, cfg.occupied_last, stay_last)

    def _detour_keys(self, pos: np.ndarray, goal: np.ndarray, busy: np.ndarray, humans: Sequence[int],
                     noise: np.ndarray, progress: Sequence[RobotProgress] | None) -> None:
        """Each busy robot's candidates in the detour's order (`warehouse.planners.detour`), written into
        `noise` in place: a reachable candidate's map value plus its key becomes its place in that order."""
        assert self.detour is not None
        n = pos.shape[0]
        moving = np.flatnonzero(busy).tolist()
        prefs: list[list[int]] = [[] for _ in range(n)]  # idle robots: left alone
        dirs: dict[int, dict[int, int]] = {}
        for i in moving:
            c = int(pos[i])
            cands = sorted((float(self.table[i, v] + noise[i, d]), v, d)
                           for d in range(5) for v in ((c if d == 4 else int(self.nbrs[c, d])),) if v >= 0)
            prefs[i] = [v for _, v, _ in cands]
            dirs[i] = {v: d for _, v, d in cands}
        before = {i: list(prefs[i]) for i in moving}
        rows = {int(goal[i]): self.dist[i] for i in range(n)}
        self.detour.rank(prefs, pos.tolist(), goal.tolist(), moving, list(humans), lambda g: rows[g],
                         lambda i: bool(progress is not None and getattr(progress[i], "escape", 0)))
        for i in moving:
            if prefs[i] == before[i]:
                continue
            for place, v in enumerate(prefs[i]):
                if self.table[i, v] < k.UNREACHABLE:
                    noise[i, dirs[i][v]] = place - self.table[i, v]

    def _route_keys(self, route: RouteCosts, pos: np.ndarray, goal: np.ndarray, heading: np.ndarray,
                    ticks: np.ndarray) -> np.ndarray:
        """(robots, 5) what the priorities add to each candidate's map value (directions 0-3, then the robot's own
        cell): for a busy robot what the map charges for entering a neighbour (the humans' part of its safety cost,
        in whole ticks), the humans' part of the candidate's safety cost and the turn; an idle robot's keys become
        the humans' part plus one tick for a move (`warehouse.planners.route_costs`)."""
        n = pos.shape[0]
        out = np.zeros((n, 5))
        for i in range(n):
            c = int(pos[i])
            for d in range(5):
                v = c if d == 4 else int(self.nbrs[c, d])
                if v < 0:
                    continue
                if goal[i] == c:  # idle: key = safety cost (+ 1 for a move), replacing the map value
                    out[i, d] = float(ticks[v]) + (0.0 if v == c else 1.0) - float(self.table[i, v])
                else:
                    enter = 0.0 if v == c else float(np.rint(ticks[v]))  # what the map charges between c and v
                    out[i, d] = enter + float(ticks[v]) + route.turn_ticks(int(heading[i]), c, v)
        return out
