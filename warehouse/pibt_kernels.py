"""PIBT compiled: the moves of `warehouse.pibt`, as numba kernels over arrays.

`pibt_step`, `distance_preferences` and `q_preferences` here take and return
exactly what the functions of the same name in `warehouse.pibt` do, and
return the same cells in the same order for the same inputs (the same
random generator state included: the noise that breaks ties is drawn from
`rng` in the same amount and order as the pure-Python functions draw it).
`PibtKernels` is the array interface behind them, for callers that keep
positions and goals as numpy arrays: `PibtKernels.step` is one tick of plain
PIBT (distance preferences, the priority-inheritance search and the
`Priorities.update`) in one compiled call, `PibtKernels.plan` is the step of
the ``pibt`` planner (`warehouse.planners`: distance or jam-rule cost
preferences, the long-stall rule, any priorities). Lifelong runs go through
the one world loop (`warehouse.lifelong`) with a planner of
`warehouse.planners`, which calls these kernels. Converting
Python lists to arrays and back is most of what the list functions cost, so a
caller that can keep arrays (a planner behind `step(positions, goals)`) should
use `PibtKernels` directly.

The search (`_pibt_core`) is the recursive `decide` of `warehouse.pibt.pibt_step`
written as a loop over an explicit stack (numba compiles no recursion
cheaply, and Python's recursion limit does not apply): each frame is a robot,
the robot pushing it, and how far down its candidate list it has got.

Distances. The shortest distance to a goal is a breadth-first search over
the whole floor. `PibtKernels` reads them from the layout's shared, bounded
`warehouse.distances.DistanceCache` (compact rows, one entry per free cell,
least recently used out past its byte budget; robots with the same goal, the
world's stall rule and the dispatcher share one row), or with ``max_tables``
from a cache of its own holding that many rows. Cost rows given as
``distances=`` / ``costs=`` are read as given (one entry per cell).

`NUMBA_DISABLE_JIT=1` runs the same kernels as plain Python.
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Sequence

import numpy as np
from numba import njit

from warehouse.distances import (
    DistanceCache,
    _first_not_floor,  # index of the first cell off the grid or on a shelf, or -1
)
from warehouse.layout import StaticGrid
from warehouse.pibt import STAY, Costs, PibtGrid, QSource

_ERR_NOT_FLOOR, _ERR_TWICE, _ERR_PREFERENCE = 1, 2, 3


# --------------------------------------------------------------------------- kernels


@njit(cache=True)
def _candidates(nbrs: np.ndarray, blocked: np.ndarray, cell: int, out: np.ndarray) -> int:  # pragma: no cover
    """`PibtGrid.candidates` into `out`: the cell itself, then its free neighbours in action order."""
    out[0] = cell
    m = 1
    for a in range(4):
        v = nbrs[cell, a]
        if v >= 0 and not blocked[v]:
            out[m] = v
            m += 1
    return m


@njit(cache=True)
def _distance_order(nbrs: np.ndarray, blocked: np.ndarray, positions: np.ndarray, table: np.ndarray,
                    rows: np.ndarray, col: np.ndarray, unreach: int, noise: np.ndarray, noise_start: np.ndarray,
                    goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """`warehouse.pibt.distance_preferences`: each robot's candidates sorted by (unreachable, distance,
    noise, candidate index); ``table[rows[i], col[c]]`` is robot i's cost of cell c (negative or
    `unreach`: unreachable), `noise[noise_start[i] + k]` the tie-break of its k-th candidate.
    A robot with ``goals[i]`` its own cell reads no row: its distances are 0 for its cell and 1 for
    each free neighbour, what the row would say (pass goals of -1 to read every row).
    Returns (order, count) with order[i, :count[i]] the list."""
    n = positions.shape[0]
    order = np.empty((n, 5), np.int64)
    count = np.empty(n, np.int64)
    cand = np.empty(5, np.int64)
    idx = np.empty(5, np.int64)
    for i in range(n):
        m = _candidates(nbrs, blocked, positions[i], cand)
        dist = table[rows[i]]
        home = goals[i] == positions[i]
        base = noise_start[i]
        for a in range(m):
            idx[a] = a
            j = a
            while j > 0:
                p, q = idx[j], idx[j - 1]
                if home:
                    dp, dq = np.int64(p != 0), np.int64(q != 0)  # candidate 0 is the robot's cell
                else:
                    dp, dq = dist[col[cand[p]]], dist[col[cand[q]]]
                up, uq = dp < 0 or dp == unreach, dq < 0 or dq == unreach
                if up != uq:
                    less = uq
                elif dp != dq:
                    less = dp < dq
                elif noise[base + p] != noise[base + q]:
                    less = noise[base + p] < noise[base + q]
                else:
                    less = p < q
                if not less:
                    break
                idx[j], idx[j - 1] = q, p
                j -= 1
        for a in range(m):
            order[i, a] = cand[idx[a]]
        count[i] = m
    return order, count


@njit(cache=True)
def _q_order(nbrs: np.ndarray, blocked: np.ndarray, positions: np.ndarray, q: np.ndarray, width: np.ndarray,
             mask: np.ndarray, noise: np.ndarray, table: np.ndarray, rows: np.ndarray, col: np.ndarray,
             unreach: int, with_goals: bool,
             wait_discount: float, with_discount: bool, near_tie: float, with_near_tie: bool
             ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """`warehouse.pibt.q_preferences`: each robot's candidates sorted by (tier, -Q, distance, noise,
    action); `q[i, :width[i]]` is its row (NaN already -inf), `mask` True = allowed."""
    n = positions.shape[0]
    order = np.empty((n, 5), np.int64)
    count = np.empty(n, np.int64)
    tier = np.empty(5, np.float64)
    negq = np.empty(5, np.float64)
    near = np.empty(5, np.float64)
    tie = np.empty(5, np.float64)
    act = np.empty(5, np.int64)
    cell_of = np.empty(5, np.int64)
    idx = np.empty(5, np.int64)
    for i in range(n):
        cell = positions[i]
        m = 0
        best = -np.inf
        any_allowed = False
        for a in range(4):
            j = nbrs[cell, a]
            if j < 0 or blocked[j]:
                continue
            tier[m] = 0.0 if mask[i, a] else 2.0
            negq[m] = -q[i, a]
            act[m], cell_of[m], tie[m] = a, j, noise[i, a]
            m += 1
            if mask[i, a]:
                any_allowed = True
                best = max(best, q[i, a])
        act[m], cell_of[m], tie[m] = STAY, cell, noise[i, STAY]
        if width[i] == 5:
            tier[m] = 0.0 if mask[i, STAY] else 2.0
            negq[m] = -q[i, STAY]
        elif with_discount:
            if not any_allowed:
                best = 0.0
            tier[m] = 0.0
            negq[m] = -(wait_discount * best) if np.isfinite(best) else -best
        else:
            tier[m], negq[m], tie[m] = 1.0, 0.0, 0.0
        m += 1
        for k in range(m):
            if tier[k] == 1.0 or not with_goals:
                near[k] = 0.0
            else:
                d = table[rows[i], col[cell_of[k]]]
                near[k] = np.float64(d) if d >= 0 and d != unreach else np.inf
        if with_near_tie:
            top = 0.0
            first = True
            for k in range(m):
                if tier[k] == 0.0 and (first or -negq[k] > top):
                    top = -negq[k]
                    first = False
            if top > 0 and np.isfinite(top):
                for k in range(m):
                    if tier[k] == 0.0 and -negq[k] >= near_tie * top:
                        negq[k] = -top
        for a in range(m):
            idx[a] = a
            j = a
            while j > 0:
                p, r = idx[j], idx[j - 1]
                if tier[p] != tier[r]:
                    less = tier[p] < tier[r]
                elif negq[p] != negq[r]:
                    less = negq[p] < negq[r]
                elif near[p] != near[r]:
                    less = near[p] < near[r]
                elif tie[p] != tie[r]:
                    less = tie[p] < tie[r]
                else:
                    less = act[p] < act[r]
                if not less:
                    break
                idx[j], idx[j - 1] = r, p
                j -= 1
        for a in range(m):
            order[i, a] = cell_of[idx[a]]
        count[i] = m
    return order, count


@njit(cache=True)
def _merge_order(nbrs: np.ndarray, blocked: np.ndarray, positions: np.ndarray, prefs: np.ndarray,
                 start: np.ndarray, lengths: np.ndarray, human: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, int, int]:  # pragma: no cover
    """Each robot's full try order: its preferences (``prefs[start[i]:start[i] + lengths[i]]``) without
    repeats, then its other candidates in `PibtGrid.candidates` order, without cells humans stand on
    (its own cell always stays). Returns (order, count, bad robot, bad cell) with bad robot >= 0
    for a preference that is not one of the robot's candidates."""
    n = positions.shape[0]
    order = np.empty((n, 5), np.int64)
    count = np.zeros(n, np.int64)
    cand = np.empty(5, np.int64)
    seen = np.empty(5, np.bool_)
    for i in range(n):
        cell = positions[i]
        m = _candidates(nbrs, blocked, cell, cand)
        seen[:] = False
        k = 0
        for p in range(start[i], start[i] + lengths[i]):
            v = prefs[p]
            found = -1
            for a in range(m):
                if cand[a] == v:
                    found = a
                    break
            if found < 0:
                return order, count, i, v
            if not seen[found]:
                seen[found] = True
                if v == cell or not human[v]:
                    order[i, k] = v
                    k += 1
        for a in range(m):
            v = cand[a]
            if not seen[a] and (v == cell or not human[v]):
                order[i, k] = v
                k += 1
        count[i] = k
    return order, count, -1, 0


@njit(cache=True)
def _pibt_core(positions: np.ndarray, at: np.ndarray, order: np.ndarray, count: np.ndarray,
               ranking: np.ndarray) -> np.ndarray:  # pragma: no cover
    """The priority-inheritance search of `warehouse.pibt.pibt_step`; `at[c]`: robot on cell c or -1.

    Robots in `ranking` order (decreasing priority, ties: lower index first; sorted by the caller
    with numpy, which keeps numba's sort out of the compile) each run `decide`: take the first
    candidate not reserved and not the pusher's cell; if a robot that has not decided stands
    there, it must decide now with this robot as its pusher; when it cannot move, it keeps its
    cell (and that reservation) and the pusher tries its next candidate. A robot with no
    candidate left stays. The stack holds (robot, pusher, next candidate index) per level."""
    n = positions.shape[0]
    nxt = np.full(n, -1, np.int64)
    reserved = np.full(at.shape[0], -1, np.int64)
    robot = np.empty(n, np.int64)
    pusher = np.empty(n, np.int64)
    cursor = np.empty(n, np.int64)
    for r in range(n):
        root = ranking[r]
        if nxt[root] >= 0:
            continue
        robot[0], pusher[0], cursor[0] = root, -1, 0
        depth = 1
        returning, ok = False, False
        while depth > 0:
            top = depth - 1
            i, parent = robot[top], pusher[top]
            if returning:
                returning = False
                if ok:
                    depth -= 1
                    returning = True
                    continue
            pushed, found = False, False
            while cursor[top] < count[i]:
                v = order[i, cursor[top]]
                cursor[top] += 1
                if reserved[v] >= 0:
                    continue
                if parent >= 0 and v == positions[parent]:
                    continue  # no swap with the robot pushing this one
                nxt[i] = v
                reserved[v] = i
                k = at[v]
                if k >= 0 and k != i and nxt[k] < 0:
                    robot[depth], pusher[depth], cursor[depth] = k, i, 0
                    depth += 1
                    pushed = True
                else:
                    found = True
                break
            if pushed:
                continue
            depth -= 1
            returning = True
            ok = found
            if not found:
                nxt[i] = positions[i]
                reserved[positions[i]] = i
    return nxt


@njit(cache=True)
def _occupancy(positions: np.ndarray, blocked: np.ndarray) -> tuple[np.ndarray, int, int, int]:  # pragma: no cover
    """Robot per cell (-1: none), and the first fault: (code, robot, cell or other robot), code 0 = none."""
    at = np.full(blocked.shape[0], -1, np.int64)
    bad = _first_not_floor(positions, blocked)
    if bad >= 0:
        return at, _ERR_NOT_FLOOR, bad, positions[bad]
    for i in range(positions.shape[0]):
        c = positions[i]
        if at[c] >= 0:
            return at, _ERR_TWICE, i, at[c]
        at[c] = i
    return at, 0, 0, 0


@njit(cache=True)
def _pibt_lists(nbrs: np.ndarray, blocked: np.ndarray, positions: np.ndarray, prefs: np.ndarray,
                start: np.ndarray, lengths: np.ndarray, ranking: np.ndarray, human: np.ndarray
                ) -> tuple[np.ndarray, int, int, int]:  # pragma: no cover
    """`warehouse.pibt.pibt_step` on arrays: (next cells, fault code, robot, cell) — code 0 = none."""
    at, code, a, b = _occupancy(positions, blocked)
    if code != 0:
        return np.empty(0, np.int64), code, a, b
    order, count, bad, cell = _merge_order(nbrs, blocked, positions, prefs, start, lengths, human)
    if bad >= 0:
        return np.empty(0, np.int64), _ERR_PREFERENCE, bad, cell
    return _pibt_core(positions, at, order, count, ranking), 0, 0, 0


@njit(cache=True)
def _lifelong_tick(nbrs: np.ndarray, blocked: np.ndarray, positions: np.ndarray, goals: np.ndarray,
                   table: np.ndarray, rows: np.ndarray, col: np.ndarray, unreach: int, noise: np.ndarray,
                   noise_start: np.ndarray,
                   waiting: np.ndarray, ranking: np.ndarray, human: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, int, int, int]:  # pragma: no cover
    """One lifelong tick of plain PIBT: distance preferences, PIBT in `ranking` order (of
    priorities ``waiting + tie``), then ``waiting`` reset to 0 for robots on their goal and +1 for the others.
    Returns (next cells, next waiting, fault code, robot, cell)."""
    at, code, a, b = _occupancy(positions, blocked)
    if code != 0:
        return np.empty(0, np.int64), waiting, code, a, b
    order, count = _distance_order(nbrs, blocked, positions, table, rows, col, unreach, noise, noise_start,
                                   np.full(positions.shape[0], -1, np.int64))
    start = np.arange(positions.shape[0]) * 5
    order, count, _, _ = _merge_order(nbrs, blocked, positions, order.reshape(-1), start, count, human)
    nxt = _pibt_core(positions, at, order, count, ranking)
    after = np.empty_like(waiting)
    for i in range(nxt.shape[0]):
        after[i] = 0 if nxt[i] == goals[i] else waiting[i] + 1
    return nxt, after, 0, 0, 0


# --------------------------------------------------------------------------- Python side


class PibtKernels:
    """A layout's arrays for the kernels (neighbours, shelves, candidate counts) and its distance cache.

    Build one per layout (`for_grid` keeps one per `PibtGrid`). Distances come from the layout's shared
    `DistanceCache`; with `max_tables`, from a cache of this object's own holding that many rows."""

    def __init__(self, grid: StaticGrid, max_tables: int | None = None) -> None:
        self.grid = grid
        self.nbrs = np.ascontiguousarray(grid.layout.neighbour_array, np.int64)
        self.blocked = np.array(grid.blocked, np.bool_)
        n_cells = self.blocked.shape[0]
        free = np.concatenate([self.nbrs >= 0, np.ones((n_cells, 1), np.bool_)], axis=1)
        free[:, :4] &= ~self.blocked[np.maximum(self.nbrs, 0)]
        self.degree = free.sum(axis=1).astype(np.int64)
        """Candidates per cell: the cell itself and its free neighbours."""
        if max_tables is None:
            self.cache = DistanceCache.for_layout(grid.layout)
        else:
            if not isinstance(max_tables, int) or max_tables < 1:
                raise ValueError(f"max_tables: need at least 1, got {max_tables}")
            probe = DistanceCache(self.nbrs, self.blocked, max_bytes=1)
            self.cache = DistanceCache(self.nbrs, self.blocked, max_bytes=max_tables * probe.row_bytes)
        self._identity = np.arange(n_cells, dtype=np.int64)
        self._bfs_base = 0
        self._no_humans = np.zeros(n_cells, np.bool_)

    @property
    def max_tables(self) -> int:
        """Distance rows the cache's budget holds."""
        return self.cache.max_rows

    @property
    def table(self) -> np.ndarray:
        """The cache's rows (``table[row, cache.col[cell]]``)."""
        return self.cache.table

    @property
    def bfs_runs(self) -> int:
        """Distance rows computed (cache misses) since this object was made or the count was set."""
        return self.cache.misses - self._bfs_base

    @bfs_runs.setter
    def bfs_runs(self, value: int) -> None:
        self._bfs_base = self.cache.misses - value

    _by_grid: weakref.WeakKeyDictionary[StaticGrid, PibtKernels] = weakref.WeakKeyDictionary()

    @classmethod
    def for_grid(cls, grid: StaticGrid) -> PibtKernels:
        """The kernels of `grid`, made on first use and kept as long as the grid lives."""
        kernels = cls._by_grid.get(grid)
        if kernels is None:
            kernels = cls(grid)
            cls._by_grid[grid] = kernels
        return kernels

    # ---- inputs

    def cells(self, what: str, cells: Sequence[int] | np.ndarray) -> np.ndarray:
        """`cells` as an int64 array; ValueError naming the first that is not a floor cell."""
        arr = np.asarray(cells, dtype=np.int64).reshape(-1) if len(cells) else np.zeros(0, np.int64)
        bad = int(_first_not_floor(arr, self.blocked))
        if bad >= 0:
            raise ValueError(f"{what}[{bad}]: cell {int(arr[bad])} is not a floor cell of the layout")
        return arr

    def humans(self, humans: Sequence[int] | np.ndarray) -> np.ndarray:
        """A blocked-for-this-tick mask over the cells; cells off the grid are ignored."""
        if not len(humans):
            return self._no_humans
        h = np.asarray(humans, dtype=np.int64).reshape(-1)
        mask = np.zeros(self.blocked.shape[0], np.bool_)
        mask[h[(h >= 0) & (h < mask.shape[0])]] = True
        return mask

    def noise(self, positions: np.ndarray, rng: np.random.Generator | None) -> tuple[np.ndarray, np.ndarray]:
        """Tie-break noise per candidate, drawn as `warehouse.pibt.distance_preferences` draws it
        (``rng.random(candidates)`` robot after robot, in one call), and each robot's offset in it."""
        counts = self.degree[positions]
        start = np.zeros(positions.shape[0] + 1, np.int64)
        np.cumsum(counts, out=start[1:])
        total = int(start[-1])
        noise = rng.random(total) if rng is not None else np.zeros(total)
        return noise, start

    def distance_rows(self, goals: np.ndarray) -> np.ndarray:
        """For each goal cell, its row in `table` (read through ``cache.col``), computing missing rows by BFS;
        hold ``cache.lock`` while reading them when other threads share the cache."""
        return self.cache.rows(goals)

    def distances(self, goal: int) -> np.ndarray:
        """Shortest-path steps from every cell to `goal` (int32 per cell, a new array; -1: unreachable)."""
        goals = self.cells("goal", [goal])
        return self.cache.full(int(goals[0]))

    def cost_rows(self, what: str, costs: Sequence[Costs], n: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-robot cost rows (`distances=` of the preference functions) as (table, row per robot):
        rows shared between robots (the same object) are stored once."""
        if len(costs) != n:
            raise ValueError(f"{what}: need one cost row per robot ({n}), got {len(costs)}")
        index: dict[int, int] = {}
        unique: list[Costs] = []
        rows = np.empty(n, np.int64)
        for i, row in enumerate(costs):
            k = index.get(id(row))
            if k is None:
                k = index[id(row)] = len(unique)
                unique.append(row)
            rows[i] = k
        try:
            table = np.asarray(unique) if unique else np.zeros((0, self.blocked.shape[0]), np.int32)
        except ValueError:  # ragged rows
            table = np.zeros(0)
        if table.ndim != 2 or table.shape[1] != self.blocked.shape[0]:
            raise ValueError(f"{what}: every row needs one cost per cell ({self.blocked.shape[0]})")
        # Whole costs that fit go in as int32, the type of the distance cache, so the kernels
        # compile once for both; other costs as float64 (exact for integers up to 2**53).
        if table.dtype.kind in "iub" and (not table.size or (table.min() >= -(2**31) and table.max() < 2**31)):
            return table.astype(np.int32), rows
        return table.astype(np.float64), rows

    # ---- array interface

    def distance_order(self, positions: np.ndarray, goals: np.ndarray, rng: np.random.Generator | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """`distance_preferences` on arrays: (order (n, 5), count (n,)), row i ``order[i, :count[i]]``."""
        positions = self.cells("positions", positions)
        goals = self.cells("goals", goals)
        if goals.shape != positions.shape:
            raise ValueError(f"goals: need one per robot ({positions.shape[0]}), got {goals.shape[0]}")
        noise, start = self.noise(positions, rng)
        c = self.cache
        with c.lock:
            rows = self._busy_rows(positions, goals)
            order, count = _distance_order(self.nbrs, self.blocked, positions, c.table, rows, c.col,
                                           c.unreachable, noise, start, goals)
        return order, count

    def _busy_rows(self, positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """The cache row of each robot's goal; robots on their goal get row 0 (`_distance_order` reads none
        for them), so a fleet of idle robots costs no search."""
        rows = np.zeros(positions.shape[0], np.int64)
        busy = goals != positions
        if busy.all():
            return self.cache.rows(goals)
        if busy.any():
            rows[busy] = self.cache.rows(goals[busy])
        return rows

    def step(self, positions: np.ndarray, goals: np.ndarray, waiting: np.ndarray, tie: np.ndarray,
             rng: np.random.Generator | None = None, humans: Sequence[int] | np.ndarray = ()
             ) -> tuple[np.ndarray, np.ndarray]:
        """One tick of plain PIBT in lifelong operation, compiled: distance preferences (ties by `rng`),
        the step with priorities ``waiting + tie`` (`warehouse.pibt.Priorities`), and the
        `Priorities.update` (0 on the goal, +1 otherwise). Returns (next cells, next waiting)."""
        positions = self.cells("positions", positions)
        goals = self.cells("goals", goals)
        waiting = np.asarray(waiting, dtype=np.int64)
        tie = np.asarray(tie, dtype=np.float64)
        n = positions.shape[0]
        if goals.shape != (n,) or waiting.shape != (n,) or tie.shape != (n,):
            raise ValueError(f"goals, waiting and tie: need one entry per robot ({n}), "
                             f"got {goals.shape[0]}, {waiting.shape} and {tie.shape}")
        noise, start = self.noise(positions, rng)
        c = self.cache
        with c.lock:
            rows = c.rows(goals)
            nxt, after, code, a, b = _lifelong_tick(self.nbrs, self.blocked, positions, goals, c.table, rows, c.col,
                                                    c.unreachable, noise, start, waiting, _ranking(waiting + tie),
                                                    self.humans(humans))
        _raise_fault(code, a, b, positions)
        return nxt, after

    def plan(self, positions: np.ndarray, goals: np.ndarray, priorities: np.ndarray,
             rng: np.random.Generator | None = None, humans: Sequence[int] | np.ndarray = (),
             costs: Sequence[Costs] | None = None, stay_last: np.ndarray | None = None) -> np.ndarray:
        """One PIBT step on arrays: `distance_preferences` (ties by `rng`; with `costs`, per robot a cost
        row replacing the distances), robots flagged in `stay_last` with their own cell moved to the end
        of their order, then `pibt_step` with `priorities`. The cells `warehouse.pibt` gives for the same
        calls, drawing the same random numbers."""
        positions = self.cells("positions", positions)
        goals = self.cells("goals", goals)
        prio = np.asarray(priorities, dtype=np.float64).reshape(-1)
        n = positions.shape[0]
        if goals.shape != (n,) or prio.shape != (n,):
            raise ValueError(f"goals and priorities: need one entry per robot ({n}), "
                             f"got {goals.shape[0]} and {prio.shape[0]}")
        noise, start = self.noise(positions, rng)
        c = self.cache
        with c.lock:
            if costs is None:
                rows = self._busy_rows(positions, goals)
                table, col, unreach = c.table, c.col, c.unreachable  # after rows(), which may grow it
                home = goals
            else:
                (table, rows), col, unreach = self.cost_rows("costs", costs, n), self._identity, -1
                home = np.full(n, -1, np.int64)
            order, count = _distance_order(self.nbrs, self.blocked, positions, table, rows, col, unreach, noise,
                                           start, home)
        if stay_last is not None:
            for i in np.flatnonzero(np.asarray(stay_last, dtype=np.bool_)).tolist():
                row = [int(c) for c in order[i, :count[i]] if c != positions[i]] + [int(positions[i])]
                order[i, :count[i]] = row
        nxt, code, a, b = _pibt_lists(self.nbrs, self.blocked, positions, order.reshape(-1),
                                      np.arange(n, dtype=np.int64) * 5, count, _ranking(prio), self.humans(humans))
        _raise_fault(code, a, b, positions)
        return nxt


def _ranking(priorities: np.ndarray) -> np.ndarray:
    """Robots by decreasing priority, equal priorities by index (`warehouse.pibt.pibt_step`'s order)."""
    if np.isnan(priorities).any():
        raise ValueError(f"priorities[{int(np.flatnonzero(np.isnan(priorities))[0])}]: NaN")
    return np.argsort(-priorities, kind="stable")


def _raise_fault(code: int, a: int, b: int, positions: np.ndarray) -> None:
    """The ValueError for a kernel's fault code (robot `a`; `b` a cell or the other robot)."""
    if code == _ERR_NOT_FLOOR:
        raise ValueError(f"positions[{a}]: cell {b} is not a floor cell of the layout")
    if code == _ERR_TWICE:
        raise ValueError(f"positions[{a}]: cell {int(positions[a])} already holds robot {b}")
    if code == _ERR_PREFERENCE:
        raise ValueError(f"preferences[{a}]: cell {b} is neither robot {a}'s cell {int(positions[a])} "
                         "nor a free neighbour")


def _lists(order: np.ndarray, count: np.ndarray) -> list[list[int]]:
    """Rows ``order[i, :count[i]]`` as lists (sliced from one flat list: fewer Python objects)."""
    flat = order[np.arange(order.shape[1]) < count[:, None]].tolist()
    out, begin = [], 0
    for end in np.cumsum(count).tolist():
        out.append(flat[begin:end])
        begin = end
    return out


def pibt_step(
    grid: PibtGrid,
    positions: Sequence[int],
    preferences: Sequence[Sequence[int]],
    priorities: Sequence[float],
    humans: Sequence[int] = (),
) -> list[int]:
    """`warehouse.pibt.pibt_step`, compiled: the same next cells for the same inputs."""
    n = len(positions)
    if len(preferences) != n or len(priorities) != n:
        raise ValueError(f"preferences and priorities: need one entry per robot ({n}), "
                         f"got {len(preferences)} and {len(priorities)}")
    k = PibtKernels.for_grid(grid)
    pos = k.cells("positions", positions)
    prio = np.asarray(priorities, dtype=np.float64).reshape(-1)
    lengths = np.fromiter(map(len, preferences), np.int64, n)
    start = np.cumsum(lengths) - lengths
    flat = np.fromiter(itertools.chain.from_iterable(preferences), np.int64, int(lengths.sum()))
    nxt, code, a, b = _pibt_lists(k.nbrs, k.blocked, pos, flat, start, lengths, _ranking(prio), k.humans(humans))
    _raise_fault(code, a, b, pos)
    return nxt.tolist()  # type: ignore[no-any-return]


def distance_preferences(
    grid: PibtGrid, positions: Sequence[int], goals: Sequence[int], rng: np.random.Generator | None = None,
    distances: Sequence[Costs] | None = None,
) -> list[list[int]]:
    """`warehouse.pibt.distance_preferences`, compiled: the same lists, the same draws from `rng`."""
    if len(goals) != len(positions):
        raise ValueError(f"goals: need one per robot ({len(positions)}), got {len(goals)}")
    k = PibtKernels.for_grid(grid)
    goal = k.cells("goals", goals)
    pos = k.cells("positions", positions)
    if distances is None:
        return _lists(*k.distance_order(pos, goal, rng))
    table, rows = k.cost_rows("distances", distances, len(pos))
    noise, start = k.noise(pos, rng)
    return _lists(*_distance_order(k.nbrs, k.blocked, pos, table, rows, k._identity, -1, noise, start,
                                   np.full(pos.shape[0], -1, np.int64)))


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
    """`warehouse.pibt.q_preferences`, compiled: the same lists, the same draws from `rng`."""
    k = PibtKernels.for_grid(grid)
    n = len(positions)
    rows = np.zeros(n, np.int64)
    table: np.ndarray = np.zeros((1, 1), np.int32)
    col, unreach = np.zeros(k.blocked.shape[0], np.int64), -1
    goal = None
    if goals is not None:
        if len(goals) != n:
            raise ValueError(f"goals: need one per robot ({n}), got {len(goals)}")
        goal = k.cells("goals", goals)
        if distances is not None:
            table, rows = k.cost_rows("distances", distances, n)
            col = k._identity
    pos = k.cells("positions", positions)
    q, width = _q_rows(q_values, n)
    mask = _q_masks(masks, width)
    noise = rng.random((n, 5)) if rng is not None else np.zeros((n, 5))
    c = k.cache
    with c.lock:
        if goal is not None and distances is None:
            rows = c.rows(goal)
            table, col, unreach = c.table, c.col, c.unreachable
        order, count = _q_order(k.nbrs, k.blocked, pos, q, width, mask, noise, table, rows, col, unreach,
                                goals is not None, 0.0 if wait_discount is None else float(wait_discount),
                                wait_discount is not None, 0.0 if near_tie is None else float(near_tie),
                                near_tie is not None)
    return _lists(order, count)


def _q_rows(q_values: QSource, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Q rows as an (n, 5) float array (NaN -> -inf; 4-column rows padded) and each row's width."""
    if not callable(q_values):
        try:
            arr = np.asarray(q_values, dtype=float)
        except ValueError:  # ragged rows: checked one by one below
            arr = np.zeros(0)
        if arr.ndim == 2 and arr.shape[0] >= n and arr.shape[1] in (4, 5):
            q = np.full((n, 5), -np.inf)
            q[:, :arr.shape[1]] = arr[:n]
            q[np.isnan(q)] = -np.inf
            return q, np.full(n, arr.shape[1], np.int64)
    q = np.full((n, 5), -np.inf)
    width = np.empty(n, np.int64)
    for i in range(n):
        if not callable(q_values) and i >= len(q_values):
            raise ValueError(f"q_values: need a row per robot ({n}), got {len(q_values)}")
        row = np.asarray(q_values(i) if callable(q_values) else q_values[i], dtype=float)
        if row.shape not in ((4,), (5,)):
            raise ValueError(f"q_values[{i}]: expected 4 or 5 values (up, down, left, right[, wait]), got {row.shape}")
        q[i, :row.shape[0]] = np.where(np.isnan(row), -np.inf, row)
        width[i] = row.shape[0]
    return q, width


def _q_masks(masks: np.ndarray | Sequence[Sequence[bool]] | None, width: np.ndarray) -> np.ndarray:
    """Masks as an (n, 5) bool array, each row checked against its Q row's width."""
    n = width.shape[0]
    out = np.ones((n, 5), np.bool_)
    if masks is None:
        return out
    if n and bool((width == width[0]).all()):
        try:
            arr = np.asarray(masks, dtype=bool)
        except ValueError:  # ragged rows: checked one by one below
            arr = np.zeros(0, np.bool_)
        if arr.ndim == 2 and arr.shape[0] >= n and arr.shape[1] == width[0]:
            out[:, :arr.shape[1]] = arr[:n]
            return out
    for i in range(n):
        if i >= len(masks):
            raise ValueError(f"masks: need a row per robot ({n}), got {len(masks)}")
        m = np.asarray(masks[i], dtype=bool)
        if m.shape != (int(width[i]),):
            raise ValueError(f"masks[{i}]: expected shape {(int(width[i]),)}, got {m.shape}")
        out[i, :m.shape[0]] = m
    return out
