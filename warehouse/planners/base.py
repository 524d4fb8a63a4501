"""The planner protocol: what every planner takes, returns and guarantees, and the checks on its input.

A planner decides one tick for a whole fleet: given each robot's cell and
goal it returns each robot's next cell. The public form works on
``(row, col)`` pairs (`Planner.step`); the same call on flat cell indices
(`Planner.step_cells`) is what the world loop (`warehouse.lifelong`) and the
served fleet (`warehouse.fleet.FleetSim`) use every tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from warehouse.layout import Layout

Cell = tuple[int, int]


class RobotProgress(Protocol):
    """What a caller may tell a planner about each robot's leg, when it keeps track itself.

    `warehouse.fleet.RobotState` has these attributes (the served fleet stores
    them across restarts); without them a planner keeps the same counts itself
    (`Tracker`), assuming its moves are carried out.
    """

    @property
    def stall(self) -> int:
        """Ticks since the robot last came closer to its goal on this leg."""
        ...

    @property
    def leg_ticks(self) -> int:
        """Ticks since the robot started heading for its goal, this tick included (PIBT's priority)."""
        ...

    @property
    def last_action(self) -> int:
        """The robot's last move on this leg (0-3: up, down, left, right), -1 after a wait or a new leg."""
        ...


@dataclass
class StepReport:
    """What the last step decided beyond the next cells (counted by the served fleet)."""

    actions: list[int] = field(default_factory=list)
    """Per robot the move it chose (0-3) or -1 to stay, before any conflict pass: planners whose moves go
    through the world's move rule (`qtable-greedy`) may choose conflicting moves; `step` never returns them."""
    fallback: set[int] = field(default_factory=set)
    """Robots whose move order came from shortest distance instead of their Q-values (qtable planners)."""
    cleared: set[int] = field(default_factory=set)
    """Robots that chose the policy's own wait action (their last move no longer counts for no-reversal)."""
    unvisited_rows: int = 0
    """Robots whose Q-row training never changed (all values equal), ordered by distance instead."""
    next_cells: list[int] = field(default_factory=list)
    """Per robot the flat cell the step returned."""
    plans: list[list[int]] | None = None
    """Planners with a route (space-time A*): per robot its planned cells from its current one, one per tick."""

    def route(self, robot: int) -> list[int]:
        """The flat cells `robot` is planned to be on, one per tick, starting with this tick's next cell
        (space-time A*: its windowed route; PIBT: its next cell); empty when it plans to stay put."""
        if self.plans is not None:
            plan = self.plans[robot]
            return plan[1:] if any(c != plan[0] for c in plan) else []
        return [self.next_cells[robot]] if self.actions[robot] >= 0 else []

    @property
    def routes(self) -> list[list[int]]:
        """`route` of every robot."""
        return [self.route(i) for i in range(len(self.actions))]


@runtime_checkable
class Planner(Protocol):
    """One collision-free tick for a fleet.

    ``step(positions, goals)`` takes one ``(row, col)`` per robot for both and
    returns one ``(row, col)`` per robot: the robot's cell (it stays) or one of
    its 4 neighbours on the floor. No two robots get the same cell (no vertex
    conflict), no two robots swap cells (no swap conflict), and nobody enters a
    `blocked` cell (humans standing there this tick). A robot whose goal is its
    own cell has nothing to do: it stays unless a busy robot needs it out of the
    way. Planners may keep state between ticks (priorities, stall counts): call
    `step` once per tick, with the positions that resulted from its last answer.
    """

    name: str
    """The registry name (`warehouse.planners.PLANNERS`)."""
    last: StepReport
    """Details of the last step."""

    def step(
        self, positions: Sequence[Cell], goals: Sequence[Cell], blocked: Sequence[Cell] | None = None,
    ) -> list[Cell]:
        """Next cell per robot, ``(row, col)``; bad input raises ValueError naming the entry at fault."""
        ...

    def step_cells(
        self,
        positions: Sequence[int],
        goals: Sequence[int],
        blocked: Sequence[int] = (),
        progress: Sequence[RobotProgress] | None = None,
    ) -> list[int]:
        """`step` on flat cell indices (row * width + col), unchecked: the world loop's fast path."""
        ...


class CellPlanner:
    """What every planner shares: `step` on ``(row, col)`` cells, checked, over its own `step_cells`."""

    layout: Layout

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell], blocked: Sequence[Cell] | None = None) -> list[Cell]:
        """Next cell per robot, ``(row, col)``; bad input raises ValueError naming the entry at fault."""
        pos, goal, humans = check_step(self.layout, positions, goals, blocked)
        return [self.layout.cell(c) for c in self.step_cells(pos, goal, humans)]

    def step_cells(self, positions: Sequence[int], goals: Sequence[int], blocked: Sequence[int] = (),
                   progress: Sequence[RobotProgress] | None = None) -> list[int]:
        raise NotImplementedError


def layout_from_free(free: np.ndarray) -> Layout:
    """A layout with shelves wherever `free` is False (no desks, goals or starts): the grid a planner needs."""
    grid = np.asarray(free)
    if grid.ndim != 2 or grid.shape[0] < 1 or grid.shape[1] < 1:
        raise ValueError(f"free: need a 2-D boolean array (rows x columns), got shape {grid.shape}")
    if grid.dtype != np.bool_:
        raise ValueError(f"free: need a boolean array (True = traversable), got dtype {grid.dtype}")
    height, width = grid.shape
    shelves = frozenset((int(r), int(c)) for r, c in zip(*np.nonzero(~grid), strict=True))
    text = "\n".join("".join("." if grid[r, c] else "#" for c in range(width)) for r in range(height))
    return Layout(text=text, height=height, width=width, shelves=shelves, desks=(), goals=(), robot_starts=(),
                  human_starts=(), name="free-grid")


def check_free_matches(free: np.ndarray, layout: Layout, what: str) -> None:
    """Refuse a `free` array that is not `layout`'s floor (the grid a policy was trained on)."""
    grid = np.asarray(free)
    expected = ~layout.shelf_mask.reshape(layout.height, layout.width)
    if grid.shape != expected.shape:
        raise ValueError(f"free: shape {grid.shape} but {what} was trained on a {layout.height} x {layout.width} grid")
    if not np.array_equal(grid.astype(bool), expected):
        r, c = (int(v) for v in np.argwhere(grid.astype(bool) != expected)[0])
        raise ValueError(f"free: cell ({r}, {c}) differs from the layout {what} was trained on")


def _flat(layout: Layout, what: str, cells: Sequence[Cell], floor: bool = True) -> list[int]:
    out = []
    for i, cell in enumerate(cells):
        try:
            r, c = cell
            r, c = int(r), int(c)
        except (TypeError, ValueError):
            raise ValueError(f"{what}[{i}]: expected a (row, col) pair, got {cell!r}") from None
        if not (0 <= r < layout.height and 0 <= c < layout.width):
            raise ValueError(f"{what}[{i}]: ({r}, {c}) is outside the {layout.height} x {layout.width} grid")
        flat = r * layout.width + c
        if floor and layout.shelf_mask[flat]:
            raise ValueError(f"{what}[{i}]: ({r}, {c}) is not a free cell")
        out.append(flat)
    return out


def check_step(
    layout: Layout, positions: Sequence[Cell], goals: Sequence[Cell], blocked: Sequence[Cell] | None,
) -> tuple[list[int], list[int], list[int]]:
    """`Planner.step`'s input as flat cells, or ValueError naming the entry at fault."""
    if len(goals) != len(positions):
        raise ValueError(f"goals: need one per robot ({len(positions)}), got {len(goals)}")
    pos = _flat(layout, "positions", positions)
    seen: dict[int, int] = {}
    for i, c in enumerate(pos):
        if c in seen:
            raise ValueError(f"positions[{i}]: {layout.cell(c)} already holds robot {seen[c]}")
        seen[c] = i
    goal = _flat(layout, "goals", goals)
    humans = _flat(layout, "blocked", blocked or (), floor=False)
    for k, c in enumerate(humans):
        if c in seen:
            raise ValueError(f"blocked[{k}]: {layout.cell(c)} holds robot {seen[c]}")
    return pos, goal, humans


@dataclass
class Track:
    """One robot's progress as a planner counts it when the caller does not (`RobotProgress`)."""

    goal: int = -1
    best_distance: int = -1
    stall: int = 0
    leg_ticks: int = 0
    last_action: int = -1


class Tracker:
    """Per robot, `RobotProgress` counted the way the served fleet counts it.

    A leg starts when a robot's goal changes or the robot stands on its goal
    (it is idle). Each tick of a leg adds one to `leg_ticks` and, unless the
    robot came closer to its goal by shortest distance, one to `stall`. The
    moves a planner returns are assumed carried out (`moved`).
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.tracks: list[Track] = []
        self._dist: dict[int, np.ndarray] = {}

    def update(self, positions: Sequence[int], goals: Sequence[int]) -> list[Track]:
        if len(self.tracks) != len(positions):
            self.tracks = [Track() for _ in positions]
        for cell, goal, tr in zip(positions, goals, self.tracks, strict=True):
            if goal == cell or goal != tr.goal:
                tr.goal, tr.best_distance, tr.stall, tr.leg_ticks, tr.last_action = goal, -1, 0, 0, -1
            if goal == cell:
                continue
            dist = self._dist.get(goal)
            if dist is None:
                dist = self._dist[goal] = self.layout.distances_to(goal)
            left = int(dist[cell])
            if tr.best_distance < 0 or left < tr.best_distance:
                tr.best_distance, tr.stall = left, 0
            else:
                tr.stall += 1
            tr.leg_ticks += 1
        return self.tracks

    def moved(self, positions: Sequence[int], goals: Sequence[int], report: StepReport, reset_on_wait: bool) -> None:
        """Record the moves of `report` as carried out (the served fleet's `last_action` rule)."""
        for i, (cell, goal, tr) in enumerate(zip(positions, goals, self.tracks, strict=True)):
            a = report.actions[i]
            if i in report.cleared or (a < 0 and reset_on_wait) or goal == cell:
                tr.last_action = -1
            elif a >= 0:
                tr.last_action = a
