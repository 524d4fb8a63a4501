"""The ``wppl`` planner: windowed PIBT with LNS repair over gpibt's guidance (compiled).

What it does each tick (kernels and rules in `warehouse.wppl_kernels`), after
gpibt's priorities, traffic counts and cost-to-go maps (`warehouse.planners.gpibt`,
whose options it shares):

1. **Rollout**: ``window`` steps of gpibt's PIBT (with the swap rule by
   default), each from the cells the previous one reached: a conflict-free
   path of ``window`` ticks per robot. Its first step is exactly gpibt's step.
2. **Plan reuse** (``reuse``): last tick's solution shifted by one tick and
   extended by one PIBT step, the robots with a new goal replanned by space-time A*; the cheaper of it and the
   rollout is the starting solution.
3. **LNS** (``iters``, ``neighbourhood``): repeatedly remove the paths of a
   few robots (the most delayed one and those in its way, those around a
   junction, or random ones), replan them by space-time A* against the others'
   paths and keep the result when the sum of costs did not rise. A path's cost
   is the tick it reaches the goal, or ``window`` plus the guidance cost-to-go
   from its last cell.
4. Every robot takes the first step of its path; the solution has no vertex or
   swap conflict at any tick, so neither has the step.

With ``budget_ms`` set, map refreshing stops at 60 % of the budget (as in
gpibt) and LNS at 90 % of it or after ``iters`` iterations, whichever comes
first; with ``budget_ms=None`` exactly ``refresh`` maps and ``iters``
iterations run each tick, so a run depends only on its seed. In gpibt's
shared-maps mode (fleets too large for per-robot maps) the planner takes
gpibt's single step.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse import wppl_kernels as wk
from warehouse.layout import Layout
from warehouse.planners.base import RobotProgress, StepReport
from warehouse.planners.gpibt import GpibtConfig, GpibtPlanner

LNS_SHARE = 0.9
"""With a time budget, LNS stops once this share of the tick's budget is spent."""
LNS_CHUNK = 4
"""LNS iterations between two looks at the clock when a time budget is set."""


def _whole(value: object, name: str, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name}: must be a whole number >= {low}, got {value!r}")


@dataclass(frozen=True)
class WpplConfig(GpibtConfig):
    """Options of the ``wppl`` planner: gpibt's (guidance, priorities, rules) plus the window and the search.
    Defaults chosen on POGEMA's warehouse seeds 10-12 and random maps 010-017, never on the instances reported
    (docs/results/pogema/wppl/tuning)."""

    budget_ms: float | None = 20.0
    """Time budget per tick in milliseconds: map refreshing stops once 60 % of it is spent, LNS once 90 % is (None:
    no clock, so exactly ``refresh`` maps and ``iters`` LNS iterations per tick and the run depends only on the seed)."""
    swap: bool = True
    """LaCAM3's swap rule inside the rollout's PIBT (`warehouse.gpibt_kernels.pibt_swap_search`)."""
    window: int = 8
    """Ticks each robot's path is planned ahead (the rollout's steps and space-time A*'s horizon); only the first is
    carried out."""
    neighbourhood: int = 8
    """Robots replanned together in one LNS iteration (at least 2)."""
    iters: int = 300
    """LNS iterations per tick (0: the rollout or the reused plan as they are); with ``budget_ms`` at most this
    many, fewer when the budget runs out."""
    reuse: bool = True
    """Start from last tick's solution shifted by one tick (robots with a new goal replanned) when it costs no
    more than the rollout."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _whole(self.window, "window", 1)
        _whole(self.neighbourhood, "neighbourhood", 2)
        _whole(self.iters, "iters", 0)
        if not isinstance(self.reuse, bool):
            raise ValueError(f"reuse: must be True or False, got {self.reuse!r}")


class WpplPlanner(GpibtPlanner):
    """Windowed PIBT with LNS repair (module docstring): compiled, with a per-tick time budget."""

    name = "wppl"
    needs_dist = True
    config: WpplConfig

    def __init__(self, layout: Layout, config: WpplConfig, rng: np.random.Generator) -> None:
        super().__init__(layout, config, rng)
        self.detour = None  # `Priorities.human_detour` is left out: the LNS repair would undo its order
        try:  # a stream of its own, so gpibt's draws from `rng` stay the same
            self.roll_rng = rng.spawn(1)[0]
        except (TypeError, ValueError):
            self.roll_rng = np.random.default_rng(int(rng.integers(2**63)))
        self.degree = (self.nbrs >= 0).sum(axis=1).astype(np.int64)
        self.junctions = np.flatnonzero(self.degree >= 3).astype(np.int64)
        w = config.window
        self.plan = np.zeros((0, w + 1), np.int64)
        """Last tick's windowed solution (robots x window + 1 cells), for plan reuse."""
        self.plan_goal = np.zeros(0, np.int64)
        self.weights = np.ones(wk.KINDS)
        """The LNS neighbourhood kinds' adaptive weights, kept across ticks."""
        self.tabu = np.zeros(0, np.bool_)
        self.stats = np.zeros(4)
        """Totals over the run: LNS iterations, accepted ones, failed repairs, cost removed."""
        self.reused = 0
        """Ticks that started from the reused plan."""
        self._start = 0.0

    def step_cells(self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
                   progress: Sequence[RobotProgress] | None = None) -> list[int]:
        self._start = time.perf_counter()
        return super().step_cells(positions, goals, blocked, progress)

    def _plan(self, pos: np.ndarray, goal: np.ndarray, busy: np.ndarray, noise: np.ndarray, human: np.ndarray,
              ranking: np.ndarray, stay_last: np.ndarray) -> np.ndarray:
        cfg = self.config
        n, w = pos.shape[0], cfg.window
        if self.tabu.shape[0] != n:
            self.tabu = np.zeros(n, np.bool_)
            self.plan = np.zeros((0, w + 1), np.int64)
        steps = np.empty((w, n, 5))
        steps[0] = noise
        if w > 1:
            steps[1:] = self.roll_rng.random((w - 1, n, 5)) * 1e-3
        paths = np.empty((n, w + 1), np.int64)
        wk.rollout(self.nbrs, pos, goal, self.table, self.dist, steps, human, ranking, cfg.occupied_last,
                   stay_last, cfg.swap, w, paths)
        res = np.empty((w + 1, self.nbrs.shape[0]), np.int64)
        wk.fill_reservations(paths, res)
        if cfg.reuse and self.plan.shape[0] == n:
            replan = goal != self.plan_goal
            if w >= 2:
                replan |= human[self.plan[:, 2]]
            cand = np.empty_like(paths)
            cand_res = np.empty_like(res)
            tail = self.roll_rng.random((n, 5)) * 1e-3
            if wk.reuse_plan(self.nbrs, self.plan, pos, goal, replan, ranking, self.table, self.dist, tail, human,
                             cfg.occupied_last, cfg.swap, w, cand, cand_res) and (wk.solution_cost(cand, goal, self.table, w)
                                            <= wk.solution_cost(paths, goal, self.table, w)):
                paths, res = cand, cand_res
                self.reused += 1
        done = 0
        while done < cfg.iters:
            if cfg.budget_ms is not None and 1000 * (time.perf_counter() - self._start) > LNS_SHARE * cfg.budget_ms:
                break
            chunk = cfg.iters - done if cfg.budget_ms is None else min(LNS_CHUNK, cfg.iters - done)
            wk.lns(self.nbrs, self.degree, self.junctions, goal, self.table, self.dist, human, w, cfg.neighbourhood,
                   chunk, int(self.roll_rng.integers(2**31 - 1)), paths, res, self.weights, self.tabu, self.stats)
            done += chunk
        self.plan = paths
        self.plan_goal = goal.copy()
        return paths[:, 1].copy()

    def _finish(self, positions: Sequence[int], pos: np.ndarray, nxt: np.ndarray, goal: np.ndarray) -> list[int]:
        out = super()._finish(positions, pos, nxt, goal)
        if not self.shared and self.plan.shape[0] == len(out):
            self.last = StepReport(actions=self.last.actions, next_cells=out, plans=self.plan.tolist())
        return out
