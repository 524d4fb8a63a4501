"""Routes that keep away from people within a leg's time budget (`warehouse.route.Priorities.human_detour`).

Each tick, a busy robot whose leg still has time to spare re-ranks its moves
by the best path from each candidate cell to its goal, over at most the ticks
its leg has left: every cell entered earns its Euclidean distance to the
nearest person, where the people are now, less a price per tick
(`DETOUR_PRICE` times the floor's mean distance to the nearest person this
tick). So a route longer than the shortest is taken only where its cells are
that much farther from people, and never beyond the budget: a leg whose
shortest route from its start is D moves may take ``ceil(human_detour x D)``
ticks. A robot behind its budget (it was held up), or stepping out of a dead
end (`warehouse.fleet.RobotState.escape`), keeps its planner's own order.
PIBT then settles the conflicts as ever, so the moves stay collision-free.

The value of every cell is one dynamic programme over the floor per busy
robot and tick (`leg_values`, compiled), ``O(cells x 5 x ticks left)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numba import njit

from warehouse.layout import Layout

DETOUR_PRICE = 2.0
"""Each tick of a leg costs this many times the floor's mean distance to the nearest person (this tick): chosen
on layouts the trade-off study does not report (tune_ring_17, tune_comb_25, rooms_33, narrow_35, ring_31,
lshape_45; `experiments.priority_tradeoff.DETOUR_TUNING`)."""


@njit(cache=True)
def leg_values(moves: np.ndarray, reward: np.ndarray, end: int, steps: int,
               stop: bool) -> np.ndarray:  # pragma: no cover - compiled
    """(cells + 1,) the largest sum of `reward` over the cells entered on a path through `moves` ((cells, k)
    cells a robot can go to in one tick, the wait included, the sentinel ``cells`` for none) from each cell to
    `end` in exactly `steps` ticks, or with `stop` in at most `steps` (the path ends on reaching `end`); -inf
    where there is none, and at the sentinel."""
    n = reward.shape[0]
    value = np.full(n + 1, -np.inf)
    nxt = np.empty(n + 1)
    value[end] = 0.0
    for _ in range(steps):
        nxt[n] = -np.inf
        for c in range(n):
            best = -np.inf
            for k in range(moves.shape[1]):
                y = moves[c, k]
                if y < n:
                    v = reward[y] + value[y]
                    if v > best:
                        best = v
            nxt[c] = best
        if stop:
            nxt[end] = 0.0
        value, nxt = nxt, value
    return value


def wait_moves(layout: Layout, extra_free: Sequence[int] | np.ndarray = ()) -> np.ndarray:
    """(cells, 5): the cells a robot can be at one tick later (four moves and the wait; on the grid the same as
    where it can come from), ``cells`` for none; shelves have none, `extra_free` counts as floor."""
    from warehouse.sim import neighbour_array

    n = layout.n_cells
    free = ~layout.shelf_mask
    free[np.asarray(extra_free, np.int64)] = True
    nb = neighbour_array(layout, wait=True).copy()
    nb[nb < 0] = n
    nb[(nb < n) & ~np.append(free, False)[nb]] = n
    nb[~free] = n
    return nb


def human_field(layout: Layout, humans: Sequence[int] | np.ndarray) -> np.ndarray:
    """(cells,) each cell's Euclidean distance (between cell centres) to the nearest of `humans`."""
    rows, cols = np.divmod(np.arange(layout.n_cells), layout.width)
    hr, hc = np.divmod(np.asarray(humans, np.int64).reshape(-1), layout.width)
    d2 = (rows[:, None] - hr[None, :]) ** 2 + (cols[:, None] - hc[None, :]) ** 2
    out: np.ndarray = np.sqrt(d2.min(axis=1))
    return out


class Detour:
    """The keep-away re-ranking of one planner's robots (module docs); it counts each robot's leg ticks itself."""

    def __init__(self, layout: Layout, budget: float, price: float | None = None) -> None:
        self.layout = layout
        self.budget = float(budget)
        self.price = float(DETOUR_PRICE if price is None else price)
        """Each tick's price, in units of the floor's mean distance to the nearest person (`DETOUR_PRICE`)."""
        self.moves = wait_moves(layout)
        self.free = ~layout.shelf_mask
        self._legs: dict[int, tuple[int, int, int]] = {}
        """Robot -> (goal, the leg's shortest length from where it started, ticks on the leg so far)."""

    def rank(self, prefs: list[list[int]], positions: Sequence[int], goals: Sequence[int], busy: Sequence[int],
             humans: Sequence[int], distances: Callable[[int], Sequence[int] | np.ndarray],
             skip: Callable[[int], bool]) -> None:
        """Re-rank in place the orders `prefs` of the `busy` robots with time to spare (module docs); `distances`
        gives the shortest distances to a goal (below 0 or at least the layout's cell count: out of reach),
        `skip(i)` the robots to leave alone this tick. Counts a tick of every robot's leg."""
        legs, cells = self._legs, self.layout.n_cells
        for i, (g, c) in enumerate(zip(goals, positions, strict=True)):
            leg = legs.get(i)
            if leg is None or leg[0] != g or c == g:
                d = distances(g)[c] if c != g else 0
                legs[i] = (g, int(d) if 0 <= d < cells else 0, 0)  # out of reach: no time to spare
            else:
                legs[i] = (g, leg[1], leg[2] + 1)
        if not humans or not busy:
            return
        near = human_field(self.layout, humans)
        reward = near - self.price * float(near[self.free].mean())
        for i in busy:
            g, c = goals[i], positions[i]
            _goal, shortest, spent = legs[i]
            left = math.ceil(self.budget * shortest) - spent
            dist = distances(g)
            if not 0 <= dist[c] < cells or left <= dist[c] or skip(i):
                continue
            value = leg_values(self.moves, reward, g, left - 1, True)
            score = {y: float(reward[y] + value[y]) for y in prefs[i]}
            ahead = sorted((y for y in prefs[i] if math.isfinite(score[y])), key=lambda y: -score[y])
            prefs[i] = ahead + [y for y in prefs[i] if not math.isfinite(score[y])]
