"""The energy and safety priorities (thesis 3.1, eqs. 3.2-3.3) in the lifelong planners' preference orders.

A planner built with ``priorities=`` (`warehouse.route.Priorities`) keeps a `RouteCosts` that ranks each
robot's candidate cells (its own cell and its free neighbours) by what the move costs, in ticks (units of
one move's length cost K_d; 1 when K_d is 0):

* **time and safety**: a busy robot's candidate costs its cost-to-go (the planner's map: shortest distances, or
  with a safety weight the cheapest routes where entering a cell costs one tick plus its shelves' and walls'
  safety cost, eq. 3.2), plus, for a move, what the map charges for entering the cell, plus the part of the
  cell's safety cost that the humans add where they stand now (eq. 3.2 over the N closest of the shelves,
  the walls and the humans nearer than MinDist, humans weighted by the human weight, minus the same without
  humans; `human_ticks`, recomputed every tick). So waiting costs one tick more than a move along the map,
  and a move toward a person costs that person's part: the humans enter the next tick's cell only, not the
  map, since by the time a robot is farther along its route they will have moved. A humans' reach above MinDist
  (`Priorities.human_reach`) adds each human's clearance field to that part, so a robot keeps out of a person's
  reach as it keeps out of MinDist. A robot waits or steps back rather than walk up to a person when that part
  exceeds a tick, and goes on once the person has gone;
* **energy**: a move that changes the robot's heading costs ``K_t / 2`` per quarter turn (eq. 3.3: a half
  turn ``K_t``), converted to ticks the same way; waiting keeps the heading and turns by nothing. A robot's
  heading is its last move, read from how its cell changed between two calls (-1, no turn cost, before
  its first move or after a jump that is no move). A quarter turn of a tick or more makes waiting as
  cheap as turning, so the energy weight should keep ``K_t / 2`` below K_d.

So among moves of equal cost-to-go the straight one goes first (a warehouse has many shortest paths, and
straight-first picks one with few turns). An idle robot (goal = its cell) ranks its cell by the humans'
part of its safety cost alone and a neighbour by that plus one tick: it steps out of a person's way when
that lowers the cost by more than a move. The planner's candidate order (random or action order among
equal keys) decides the ties, so a key changes an order only where it differs.

Q-table planners add the same terms to the Q-values in reward units before ranking (`q_adjustment`):
the turn's cost, and the part of the safety cost that the humans add (the static part is in the Q-values
already, as training's shaping charged it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from warehouse.layout import Layout
from warehouse.route import Priorities

QUARTER_TURNS = np.array([[0, 2, 1, 1], [2, 0, 1, 1], [1, 1, 0, 2], [1, 1, 2, 0]], np.int64)
"""Quarter turns from heading h (row) to move a (column), both in action order up, down, left, right."""


class CellCosts(Protocol):
    """The safety costs per cell (`warehouse.planners.pibt.SafetyCosts`)."""

    unit: float

    def ticks(self, humans: Sequence[int]) -> np.ndarray: ...

    def clearance(self, humans: Sequence[int]) -> np.ndarray: ...


class RouteCosts:
    """Turn and safety costs of one planner's robots (module docstring)."""

    def __init__(self, layout: Layout, priorities: Priorities, safety: CellCosts | None) -> None:
        self.priorities = priorities
        self.unit = priorities.length if priorities.length > 0 else 1.0
        self.turn = 0.5 * priorities.energy / self.unit
        """Ticks per quarter turn."""
        self.safety = safety
        self.nbrs = layout.neighbour_array
        self.n_cells = layout.n_cells
        self.heading = np.full(0, -1, np.int64)
        self._prev = np.full(0, -1, np.int64)
        self._static: np.ndarray | None = None

    @property
    def on(self) -> bool:
        """Whether any term changes an order (an energy weight, or a safety weight)."""
        return self.turn > 0 or self.safety is not None

    def observe(self, positions: np.ndarray) -> np.ndarray:
        """Each robot's heading after the moves since the last call (a new fleet size starts every robot at -1)."""
        pos = np.asarray(positions, np.int64).reshape(-1)
        if pos.shape != self._prev.shape:
            self.heading = np.full(pos.shape[0], -1, np.int64)
        else:
            for i in np.flatnonzero(pos != self._prev).tolist():
                prev = int(self._prev[i])
                row = self.nbrs[prev] if 0 <= prev < self.n_cells else np.full(4, -1)
                hit = np.flatnonzero(row == pos[i])
                self.heading[i] = int(hit[0]) if hit.size else -1
        self._prev = pos.copy()
        return self.heading

    def cell_ticks(self, humans: Sequence[int]) -> np.ndarray:
        """(cells,) float64 safety cost per cell in ticks with the humans on `humans` (zeros without safety)."""
        if self.safety is None:
            return np.zeros(self.n_cells)
        return self.safety.ticks(humans)

    def human_reward(self, human: np.ndarray) -> np.ndarray:
        """(cells,) `human` (from `human_ticks`) in reward units."""
        out: np.ndarray = human * self.unit
        return out

    def turn_ticks(self, heading: int, cell: int, nxt: int) -> float:
        """Ticks of the turn from `heading` when a robot on `cell` goes to `nxt` (0 for a wait or no heading)."""
        if heading < 0 or nxt == cell or self.turn == 0:
            return 0.0
        hit = np.flatnonzero(self.nbrs[cell] == nxt)
        return self.turn * float(QUARTER_TURNS[heading, int(hit[0])]) if hit.size else 0.0

    def human_ticks(self, humans: Sequence[int]) -> np.ndarray:
        """(cells,) float64 the part of the safety cost the humans on `humans` add, in ticks, their clearance field
        included (`warehouse.planners.pibt.SafetyCosts.clearance`; zeros without safety)."""
        if self.safety is None:
            return np.zeros(self.n_cells)
        if self._static is None:
            self._static = self.safety.ticks(()).copy()
        out: np.ndarray = self.safety.ticks(humans) - self._static + self.safety.clearance(humans)
        return out

    def rank(self, prefs: list[int], cell: int, goal: int, heading: int, cost_to_go: Sequence[float] | np.ndarray,
             human: np.ndarray, static: np.ndarray | None = None) -> list[int]:
        """`prefs` (one robot's candidates in the planner's order) re-ranked by the module docstring's keys:
        `human` the humans' safety ticks per cell (`human_ticks`), `static` the extra ticks the map charges for
        entering a cell (None: none); candidates the cost-to-go marks unreachable (< 0) go last, in their order."""
        keys: list[tuple[int, float]] = []
        for c in prefs:
            if goal == cell:
                keys.append((0, float(human[c]) + (0.0 if c == cell else 1.0)))
                continue
            left = float(cost_to_go[c])
            if left < 0:
                keys.append((1, 0.0))
                continue
            enter = 0.0 if c == cell or static is None else float(static[c])
            keys.append((0, left + enter + float(human[c]) + self.turn_ticks(heading, cell, c)))
        order = sorted(range(len(prefs)), key=lambda k: keys[k])
        return [prefs[k] for k in order]

    def q_adjustment(self, cell: int, heading: int, columns: int, human: np.ndarray) -> np.ndarray:
        """What to subtract from a Q-row (`columns` 4 or 5) of a robot on `cell`: per move its turn's cost and
        the humans' safety cost of the cell it leads to, for the wait the humans' cost of staying, in reward
        units (`human` from `human_reward`)."""
        out = np.zeros(columns)
        for a in range(4):
            v = int(self.nbrs[cell, a])
            if v < 0:
                continue
            out[a] = float(human[v])
            if heading >= 0:
                out[a] += self.turn * self.unit * float(QUARTER_TURNS[heading, a])
        if columns == 5:
            out[4] = float(human[cell])
        return out
