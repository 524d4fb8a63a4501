"""PIBT: one collision-free step for a whole fleet (Okumura et al. 2022, AIJ 310).

Priority inheritance with backtracking ("Priority inheritance with
backtracking for iterative multi-agent path finding", Artificial
Intelligence 310, 2022) decides every robot's next cell for one tick. Robots
are taken in priority order; each tries its candidate cells (its own cell
and the free neighbours) in its preference order. A robot that wants a cell
held by a robot that has not decided yet lends that robot its priority
(*inheritance*): the other robot must now move out of the way, may not
swap into the asker's cell, and in turn may push others. If it cannot move
at all, the answer goes back up (*backtracking*) and the asker tries its
next candidate; a robot with no candidate left stays where it is.

What it guarantees:

* **Collision-free by construction**, whatever the preferences: after
  `pibt_step` no two robots share a cell (no vertex conflict) and no two
  robots swap cells (no edge conflict); nobody enters a shelf, leaves the
  grid or enters a cell a human stands on this tick (humans are treated as
  blocked cells for this tick; they move after the robots, as in
  `warehouse.sim`, and never into a robot). The tests check this on many
  random instances.
* **Reachability** (Okumura et al., Theorem 2) needs more: preferences by
  shortest distance to each robot's goal (`distance_preferences`) and
  priorities that rise with the time since a robot's last goal and are
  reset when it reaches one (`Priorities`), ties broken by a fixed order.
  Then the robot of highest priority moves one step closer to its goal
  every tick, so it arrives; its priority drops, another robot becomes the
  highest, and so on: *every robot reaches its goal in finite time*, in
  lifelong operation too, **provided every pair of adjacent cells lies on a
  simple cycle** (the floor graph is biconnected: no dead ends, no 1-wide
  corridor that is a bridge) and there are fewer robots than floor cells.
* **Where it does not hold.** In a dead-end pocket or a 1-wide corridor that
  is a bridge of the floor graph, a robot that must come out can be walled in
  by robots going in: the highest-priority robot pushes the next, which
  pushes the one at the closed end, which has nowhere to go but its
  pusher's cell (a swap) — so nobody moves, and since every waiting robot's
  priority rises by one per tick the order never changes: a *deadlock*,
  never a collision. Where the pushed robots can step aside and come back,
  the same pattern repeats as a *livelock*. The layouts of
  `warehouse/layouts/` (pockets_21, aisles_31, cross_41, big_64) have such
  pockets on purpose; `benchmarks/pibt_lifelong.py` measures it (through the
  world loop, `warehouse.lifelong.run_goals`) (on
  pockets_21 three robots deadlock in a goal pocket within a few hundred
  ticks). Humans standing still in a corridor block it for as long as they
  stand there. With Q-value preferences (`q_preferences`) nothing beyond
  collision-freedom is
  guaranteed: the order may not point toward the goal (the served fleet's
  rules that bring it back to distance order — stalled robots, rows training
  never changed — are in `warehouse.fleet`).
* **Route costs instead of distances** (`PibtGrid.costs`, the served fleets'
  jam rule, `warehouse.fleet`): preferences by the cost of the cheapest
  route when some cells cost extra to enter (humans, jammed robots) keep
  collision-freedom (it never depends on the preferences) but not the
  reachability theorem, which needs shortest distances: a robot may take
  the longer way round, and the charged cells change from tick to tick.

The module is pure: it reads the layout's neighbours, shelves and shortest
distances (`Layout.neighbours`, `Layout.shelf_mask`, `Layout.distances_to`)
and keeps no state between ticks apart from what the caller passes in. The
planners built on it (``pibt``, ``qtable``) are in `warehouse.planners`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from warehouse.layout import Layout, StaticGrid

STAY = 4
"""Action index of waiting in place in a 5-action Q-table (0–3: up, down, left, right)."""

QSource = np.ndarray | Callable[[int], Sequence[float]]
Costs = Sequence[float] | np.ndarray
"""A cost to the goal per cell (-1: unreachable): `PibtGrid.distances` or a row of `PibtGrid.costs`."""
"""Q-values per robot: an (n_robots, 4 or 5) array, or a function robot -> its row."""


class PibtGrid(StaticGrid):
    """The static part of a layout that PIBT needs: moves around shelves and cached shortest distances."""

    def __init__(self, layout: Layout) -> None:
        super().__init__(layout)
        self._nbr_array: np.ndarray | None = None
        self._blocked_array = np.zeros(0, np.bool_)

    def moves(self, cell: int) -> list[tuple[int, int]]:
        """(action, cell) for each move from `cell` that stays on the grid and off the shelves."""
        return [(a, j) for a, j in enumerate(self.nbrs[cell]) if j >= 0 and not self.blocked[j]]

    def candidates(self, cell: int) -> list[int]:
        """Cells a robot on `cell` may occupy next tick: `cell` itself, then its free neighbours in action order."""
        return [cell] + [j for _, j in self.moves(cell)]

    def distances(self, goal: int) -> list[int]:
        """Shortest-path steps from every cell to `goal` around shelves (-1: unreachable), cached."""
        return self.heuristic(goal)

    def costs(self, goals: Sequence[int], extra: np.ndarray) -> np.ndarray:
        """Per goal (rows), the cost of the cheapest route from every cell to it (columns) when entering cell
        c costs ``1 + extra[c]`` ticks (`extra`: non-negative integers per cell; -1: unreachable). With
        `extra` all zero, row k is ``distances(goals[k])``. Dial's bucket Dijkstra, compiled (numba)."""
        if self._nbr_array is None:
            self._nbr_array = np.array(self.nbrs, np.int64)
            self._blocked_array = np.array(self.blocked, np.bool_)
        self.check_cells("goals", goals)
        extra = np.asarray(extra, np.int64)
        if extra.shape != (len(self.blocked),) or (extra.size and extra.min() < 0):
            raise ValueError(f"extra: need {len(self.blocked)} non-negative integers, one per cell")
        return _costs_to(self._nbr_array, self._blocked_array, extra, np.asarray(goals, np.int64))


@njit(cache=True)
def _costs_to(nbrs: np.ndarray, blocked: np.ndarray, extra: np.ndarray, goals: np.ndarray) -> np.ndarray:  # pragma: no cover
    """`PibtGrid.costs`: for each goal, Dijkstra backwards from it with integer step costs ``1 + extra``
    (a bucket queue of ``max step + 1`` rings; a cell is queued once per improvement, at most 4n + 1 times)."""
    n = blocked.shape[0]
    ring = 2 + (extra.max() if n else 0)
    out = np.full((goals.shape[0], n), -1, np.int64)
    head = np.empty(ring, np.int64)
    node = np.empty(4 * n + 1, np.int64)
    link = np.empty(4 * n + 1, np.int64)
    done = np.empty(n, np.bool_)
    for g in range(goals.shape[0]):
        dist = out[g]
        head[:] = -1
        done[:] = False
        goal = goals[g]
        dist[goal] = 0
        node[0], link[0], head[0] = goal, -1, 0
        used, pending, d = 1, 1, 0
        while pending > 0:
            k = head[d % ring]
            if k < 0:
                d += 1
                continue
            head[d % ring] = link[k]
            pending -= 1
            u = node[k]
            if done[u]:
                continue
            done[u] = True
            step = 1 + extra[u]
            for a in range(4):
                v = nbrs[u, a]
                if v < 0 or blocked[v] or done[v]:
                    continue
                nd = d + step
                if dist[v] < 0 or nd < dist[v]:
                    dist[v] = nd
                    b = nd % ring
                    node[used], link[used], head[b] = v, head[b], used
                    used += 1
                    pending += 1
    return out


@dataclass
class Priorities:
    """PIBT's priorities: ticks since each robot's last goal, ties broken by a fixed order.

    ``value(i) = waiting[i] + tie[i]`` with ``tie[i]`` in [0, 1), distinct per
    robot: by default robot 0 highest (``tie[i] = (n - i) / (n + 1)``), or a
    seeded permutation (`shuffled`). `update` adds one tick to every robot
    that did not reach its goal and resets the others to 0.
    """

    n: int
    waiting: list[int] = field(default_factory=list)
    tie: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.n < 0:
            raise ValueError(f"n: must not be negative, got {self.n}")
        if not self.waiting:
            self.waiting = [0] * self.n
        if not self.tie:
            self.tie = [(self.n - i) / (self.n + 1) for i in range(self.n)]
        if len(self.waiting) != self.n or len(self.tie) != self.n:
            raise ValueError(f"waiting and tie: need {self.n} entries each")

    @classmethod
    def shuffled(cls, n: int, rng: np.random.Generator) -> Priorities:
        order = rng.permutation(n)
        return cls(n, tie=[(int(order[i]) + 1) / (n + 1) for i in range(n)])

    def values(self) -> list[float]:
        return [w + t for w, t in zip(self.waiting, self.tie, strict=True)]

    def update(self, reached: Sequence[bool]) -> None:
        if len(reached) != self.n:
            raise ValueError(f"reached: need {self.n} entries, got {len(reached)}")
        self.waiting = [0 if r else w + 1 for w, r in zip(self.waiting, reached, strict=True)]


def pibt_step(
    grid: PibtGrid,
    positions: Sequence[int],
    preferences: Sequence[Sequence[int]],
    priorities: Sequence[float],
    humans: Sequence[int] = (),
) -> list[int]:
    """Every robot's cell for the next tick: no two on one cell, no swaps, no shelf, no human's cell.

    `preferences[i]` lists robot i's candidate cells, best first (its own cell
    for staying, or neighbours); candidates it leaves out are tried last, in
    `PibtGrid.candidates` order, so the search is always complete. Higher
    `priorities` go first; equal priorities go by robot index (lower first).
    Cells in `humans` are blocked for this tick.
    """
    n = len(positions)
    if len(preferences) != n or len(priorities) != n:
        raise ValueError(f"preferences and priorities: need one entry per robot ({n}), "
                         f"got {len(preferences)} and {len(priorities)}")
    grid.check_cells("positions", positions)
    at: dict[int, int] = {}
    for i, c in enumerate(positions):
        if c in at:
            raise ValueError(f"positions[{i}]: cell {c} already holds robot {at[c]}")
        at[c] = i
    human_cells = set(humans)
    order_of: list[list[int]] = []
    for i, cell in enumerate(positions):
        allowed = grid.candidates(cell)
        allowed_set = set(allowed)
        seen: set[int] = set()
        order: list[int] = []
        for v in preferences[i]:
            if v not in allowed_set:
                raise ValueError(f"preferences[{i}]: cell {v} is neither robot {i}'s cell {cell} nor a free neighbour")
            if v not in seen:
                seen.add(v)
                order.append(v)
        order += [v for v in allowed if v not in seen]
        order_of.append([v for v in order if v == cell or v not in human_cells])

    nxt: list[int] = [-1] * n
    reserved: dict[int, int] = {}

    def decide(i: int, parent: int) -> bool:
        for v in order_of[i]:
            if v in reserved:
                continue
            if parent >= 0 and v == positions[parent]:
                continue  # no swap with the robot that is pushing this one
            nxt[i] = v
            reserved[v] = i
            k = at.get(v, -1)
            if k >= 0 and k != i and nxt[k] < 0 and not decide(k, i):
                # k could not leave, so it stays on v (it now holds the reservation); try the next cell.
                continue
            return True
        nxt[i] = positions[i]
        reserved[positions[i]] = i
        return False

    limit = sys.getrecursionlimit()
    if n + 100 > limit:
        sys.setrecursionlimit(n + 100)
    try:
        for i in sorted(range(n), key=lambda a: (-priorities[a], a)):
            if nxt[i] < 0:
                decide(i, -1)
    finally:
        sys.setrecursionlimit(limit)
    return nxt


def distance_preferences(
    grid: PibtGrid, positions: Sequence[int], goals: Sequence[int], rng: np.random.Generator | None = None,
    distances: Sequence[Costs] | None = None,
) -> list[list[int]]:
    """Plain PIBT's preferences: candidates by shortest distance to each robot's goal, nearest first.

    Ties (equal distance) go by `PibtGrid.candidates` order, or at random
    with `rng`. Unreachable cells (distance -1) come last. With `distances` (per
    robot, a cost to its goal per cell, e.g. `PibtGrid.costs`), those
    replace the shortest distances.
    """
    if len(goals) != len(positions):
        raise ValueError(f"goals: need one per robot ({len(positions)}), got {len(goals)}")
    grid.check_cells("goals", goals)
    out = []
    for i, (cell, goal) in enumerate(zip(positions, goals, strict=True)):
        dist: Costs = grid.distances(goal) if distances is None else distances[i]
        cands = grid.candidates(cell)
        noise = rng.random(len(cands)).tolist() if rng is not None else [0.0] * len(cands)
        keyed = sorted(range(len(cands)),
                       key=lambda k: (dist[cands[k]] < 0, dist[cands[k]], noise[k], k))
        out.append([cands[k] for k in keyed])
    return out


def q_preferences(
    grid: PibtGrid,
    positions: Sequence[int],
    q_values: QSource,
    masks: np.ndarray | Sequence[Sequence[bool]] | None = None,
    rng: np.random.Generator | None = None,
    goals: Sequence[int] | None = None,
    wait_discount: float | None = None,
    near_tie: float | None = None,
    distances: Sequence[Costs] | None = None,
) -> list[list[int]]:
    """The Q-table planner's preferences: candidates by each robot's Q-values, highest first.

    Rows have 4 values (up, down, left, right) or 5 (the fifth, `STAY`, is
    waiting). Moves into shelves or off the grid are never candidates. With
    `masks` (same shape, True = allowed), a masked move ranks after every
    allowed one. The number of actions is read from the row: with 5 columns
    waiting ranks by its Q-value (column `STAY`); with 4 it comes right
    after the allowed moves (before the masked ones), or, with
    `wait_discount` (the learner's gamma), it ranks as if its Q-value were
    ``wait_discount * max(allowed Q-values)``: the value of waiting one tick
    and then taking the best move when steps cost nothing but discounting. Ties go by
    action order, or at random with `rng`; NaN counts as the lowest value.
    With `goals` (one cell per robot), equal Q-values go first by shortest
    distance to the robot's goal (a table that knows nothing then orders
    like `distance_preferences`), and only then by `rng` or action order.
    With `near_tie` (a fraction, e.g. gamma ** 2), every allowed candidate
    whose Q-value is at least ``near_tie`` × the best (positive) one counts
    as equal to the best, so among those the nearest to the goal goes first.
    With `distances` (per robot, a cost to its goal per cell, e.g.
    `PibtGrid.costs`; needs `goals`), those replace the shortest distances
    in this tie-break.
    """
    if goals is not None:
        if len(goals) != len(positions):
            raise ValueError(f"goals: need one per robot ({len(positions)}), got {len(goals)}")
        grid.check_cells("goals", goals)
    out = []
    for i, cell in enumerate(positions):
        row = np.asarray(q_values(i) if callable(q_values) else q_values[i], dtype=float)
        if row.shape not in ((4,), (5,)):
            raise ValueError(f"q_values[{i}]: expected 4 or 5 values (up, down, left, right[, wait]), got {row.shape}")
        row = np.where(np.isnan(row), -np.inf, row)
        mask = np.ones(row.shape, dtype=bool) if masks is None else np.asarray(masks[i], dtype=bool)
        if mask.shape != row.shape:
            raise ValueError(f"masks[{i}]: expected shape {row.shape}, got {mask.shape}")
        noise = rng.random(5).tolist() if rng is not None else [0.0] * 5
        dist: Costs | None = None
        if goals is not None:
            dist = grid.distances(goals[i]) if distances is None else distances[i]

        def near(j: int, dist: Costs | None = dist) -> float:
            if dist is None:
                return 0.0
            return float(dist[j]) if dist[j] >= 0 else float("inf")

        # (tier, -Q, distance, tie, action): tier 0 allowed, 1 masked; 4-action stay sits between the tiers.
        keyed: list[tuple[float, float, float, float, int, int]] = []
        for a, j in grid.moves(cell):
            keyed.append((0.0 if mask[a] else 2.0, -float(row[a]), near(j), noise[a], a, j))
        if row.shape == (5,):
            keyed.append((0.0 if mask[STAY] else 2.0, -float(row[STAY]), near(cell), noise[STAY], STAY, cell))
        elif wait_discount is not None:
            allowed_q = [float(row[a]) for a, _ in grid.moves(cell) if mask[a]]
            best = max(allowed_q) if allowed_q else 0.0
            wait_q = wait_discount * best if np.isfinite(best) else best
            keyed.append((0.0, -wait_q, near(cell), noise[STAY], STAY, cell))
        else:
            keyed.append((1.0, 0.0, 0.0, 0.0, STAY, cell))
        if near_tie is not None:
            top = max((-k[1] for k in keyed if k[0] == 0.0), default=0.0)
            if top > 0 and np.isfinite(top):
                keyed = [(k[0], -top, *k[2:]) if k[0] == 0.0 and -k[1] >= near_tie * top else k for k in keyed]
        keyed.sort()
        out.append([j for *_, j in keyed])
    return out
