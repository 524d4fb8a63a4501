"""``baseline``: prioritised space-time A* replanned every tick (`warehouse.planning.BaselineController`).

Every tick each robot with a goal is planned by windowed space-time A*
around the routes of the robots planned before it (robot index order), then
robots without a goal park out of the way; humans' cells are obstacles for
the next tick. With priorities the routes are the cheapest by their safety and turn costs
(`BaselineConfig.priorities`). A conflict pass (`warehouse.planning.resolve_moves`) turns
into waits any move that would still collide. Each robot's planned route is
kept in the step's report (`StepReport.route`) (the served fleet shows it on the dashboard).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from warehouse.layout import Layout
from warehouse.pibt import PibtGrid
from warehouse.planners.base import CellPlanner, RobotProgress, StepReport
from warehouse.planners.pibt import SafetyCosts, _check_priorities, _check_ticks
from warehouse.planners.route_costs import RouteCosts
from warehouse.planning import BaselineController, resolve_moves
from warehouse.route import Priorities


@dataclass(frozen=True)
class BaselineConfig:
    """Options of the ``baseline`` planner."""

    window: int = 24
    """Planning horizon in ticks (windowed HCA*); beyond it robots are not coordinated."""
    priorities: Priorities | None = None
    """Route costs by the priorities, as `PibtConfig.priorities` (None: off): with a safety weight every tick on a
    cell costs one tick plus its safety cost (`SafetyCosts`), so routes are the cheapest, not the shortest; with an
    energy weight a move that turns costs K_t / 2 per quarter turn in ticks (units of K_d, as
    `warehouse.planners.route_costs` converts it), so the search state carries the robot's heading and of two
    routes of equal length the one with fewer turns wins. Without an energy weight the search is the plain one."""

    def __post_init__(self) -> None:
        _check_ticks("window", self.window, 1)
        _check_priorities(self.priorities)


class BaselinePlanner(CellPlanner):
    """Prioritised space-time A* with a reservation table and a conflict pass (module docstring)."""

    name = "baseline"

    def __init__(self, layout: Layout, config: BaselineConfig, rng: np.random.Generator) -> None:
        self.layout = layout
        self.config = config
        self.controller = BaselineController(layout, window=config.window)
        self.safety = (SafetyCosts(layout, config.priorities)
                       if config.priorities is not None and config.priorities.safety > 0 else None)
        """The safety priority's route costs (None: off)."""
        self._costs = PibtGrid(layout) if self.safety is not None else None
        """Cheapest-cost-to-go maps over the safety costs (the A* heuristic with the safety priority; None: off)."""
        route = RouteCosts(layout, config.priorities, None) if config.priorities is not None else None
        self.route = route if route is not None and route.turn > 0 else None
        """The energy priority's turn costs and the robots' headings (None: off)."""
        self.last = StepReport()

    def step_cells(
        self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
        progress: Sequence[RobotProgress] | None = None,
    ) -> list[int]:
        cells = list(positions)
        dests = [-1 if g == c else g for c, g in zip(cells, goals, strict=True)]  # no goal: park out of the way
        grid = self.controller.grid
        # no clearance field (`Priorities.human_reach`): a windowed search would rather wait out its window than
        # cross one, so a robot in reach of a person would stop
        cost, heuristics = None, None
        if self.safety is not None and self._costs is not None:
            extra = self.safety.extra(blocked, clearance=False)
            cost = extra.tolist()
            # the heuristic: each destination's cheapest cost to go over these cell costs (consistent), so a
            # route the window cuts off is scored on the cost still to pay and crossing costly cells toward the
            # goal never looks worse than waiting outside them
            targets = sorted({d for d in dests if d >= 0})
            if targets:
                rows = self._costs.costs(targets, extra)
                heuristics = {d: rows[k].tolist() for k, d in enumerate(targets)}
        if self.route is None:
            routes = self.controller.plans(cells, dests, list(blocked), cost, heuristics=heuristics)
        else:
            headings = self.route.observe(np.asarray(cells, np.int64)).tolist()
            routes = self.controller.plans(cells, dests, list(blocked), cost, self.route.turn, headings, heuristics)
        wanted = [r[1] if len(r) > 1 else c for r, c in zip(routes, cells, strict=True)]
        nxt = resolve_moves(cells, wanted, blocked, grid.nbrs, grid.blocked)
        nbrs = self.layout.neighbours
        self.last = StepReport(
            actions=[-1 if c == p else nbrs[p].index(c) for p, c in zip(cells, nxt, strict=True)],
            next_cells=nxt, plans=routes)
        return nxt
