"""Shortest distances to goals, computed on demand and kept in one bounded cache per layout.

Every planner, the world's stall rule and the dispatcher need the number of
steps from a cell to a goal around the shelves. A full table for every goal
does not fit on a big map (a 500 x 140 map with 28,000 pick points would need
~4 GB even at two bytes an entry), so a goal's distances are computed when
first asked for, by one compiled breadth-first search over the floor
(`bfs_into`), and kept in a `DistanceCache`:

* **compact rows**: one entry per free cell (shelves have none), ``uint16``
  when the floor has fewer than 65,535 free cells (no distance can reach
  that), else ``int32``; `UNREACHABLE` of the row's type marks a cell the goal
  cannot be reached from;
* **bounded by bytes**: at most ``max_bytes`` of rows (default
  `DEFAULT_CACHE_BYTES`, 1 GiB; the environment variable
  ``WAREHOUSE_DISTANCE_CACHE_MIB`` sets another default); the least recently
  used row goes first, never one used by the current call (`DistanceCache.rows`
  with ``keep``): a single call that needs more distinct goals than fit grows
  the cache to fit that call;
* **shared**: `DistanceCache.for_layout` gives every user of a layout object
  (the planner's kernels, the fleet's stall rule and dispatch) the same cache,
  so robots heading for the same goal share one row, and so do the planner and
  the world.

`DistanceCache.stats` counts hits, misses (searches run), the seconds the
searches took and the bytes held. Nothing here depends on one map.
"""

from __future__ import annotations

import os
import threading
import time
import weakref
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from warehouse.layout import Layout

DEFAULT_CACHE_BYTES = 1 << 30
"""Default memory budget of one layout's distance rows (1 GiB)."""
CACHE_ENV = "WAREHOUSE_DISTANCE_CACHE_MIB"
"""Environment variable: another default budget, in MiB."""
UNREACHABLE16 = np.uint16(0xFFFF)
"""Unreachable in a ``uint16`` row."""


def default_cache_bytes() -> int:
    """The budget a new cache gets: ``WAREHOUSE_DISTANCE_CACHE_MIB`` MiB when set, else 1 GiB."""
    raw = os.environ.get(CACHE_ENV)
    if raw is None or not raw.strip():
        return DEFAULT_CACHE_BYTES
    try:
        mib = float(raw)
    except ValueError:
        raise ValueError(f"{CACHE_ENV}: expected a number of MiB, got {raw!r}") from None
    if not mib > 0:
        raise ValueError(f"{CACHE_ENV}: must be more than 0 MiB, got {raw!r}")
    return int(mib * (1 << 20))


# --------------------------------------------------------------------------- kernels


@njit(cache=True)
def _search(nbrs: np.ndarray, blocked: np.ndarray, goal: int, dist: np.ndarray, queue: np.ndarray) -> int:  # pragma: no cover
    """Breadth-first search from `goal` around shelves into `dist` (one entry per cell, -1 where not yet reached);
    returns how many cells it reached, which are ``queue[:n]``."""
    dist[goal] = 0
    queue[0] = goal
    head, tail = 0, 1
    while head < tail:
        u = queue[head]
        head += 1
        du = dist[u] + 1
        for a in range(4):
            v = nbrs[u, a]
            if v >= 0 and not blocked[v] and dist[v] < 0:
                dist[v] = du
                queue[tail] = v
                tail += 1
    return tail


@njit(cache=True)
def bfs_into(nbrs: np.ndarray, blocked: np.ndarray, free: np.ndarray, goal: int, out: np.ndarray,
             unreachable: int, scratch: np.ndarray, queue: np.ndarray) -> None:  # pragma: no cover
    """Steps from every free cell ``free[k]`` to `goal` around shelves into ``out[k]`` (`unreachable`: none):
    the search runs over the whole grid in `scratch` (one int32 per cell, left at -1), then is packed."""
    tail = _search(nbrs, blocked, goal, scratch, queue)
    for k in range(free.shape[0]):
        d = scratch[free[k]]
        out[k] = d if d >= 0 else unreachable
    for k in range(tail):  # only the cells reached were written
        scratch[queue[k]] = -1


@njit(cache=True)
def full_distances(nbrs: np.ndarray, blocked: np.ndarray, goal: int) -> np.ndarray:  # pragma: no cover
    """Steps from every cell to `goal` around shelves, one int32 per cell (-1: unreachable or a shelf)."""
    n = blocked.shape[0]
    out = np.full(n, -1, np.int32)
    _search(nbrs, blocked, goal, out, np.empty(n, np.int64))
    return out


@njit(cache=True)
def _fill_rows(nbrs: np.ndarray, blocked: np.ndarray, free: np.ndarray, goals: np.ndarray, slot_of: np.ndarray,
               goal_of: np.ndarray, used: np.ndarray, clock: int, table: np.ndarray, unreachable: int,
               may_grow: bool) -> tuple[np.ndarray, int, int, int]:  # pragma: no cover
    """The cache row holding each goal's distances, filling missing rows by BFS (least recently used
    row out, never one used at `clock`). Returns (rows, k, searches, hits): k < len(goals) when goal k
    found no row (the cache is full and `may_grow`, or every row is in use at `clock`): grow, call again."""
    n = goals.shape[0]
    rows = np.empty(n, np.int64)
    queue = np.empty(blocked.shape[0], np.int64)
    scratch = np.full(blocked.shape[0], -1, np.int32)
    cap = table.shape[0]
    filled = 0
    hits = 0
    for i in range(n):
        g = goals[i]
        s = slot_of[g]
        if s < 0:
            for k in range(cap):
                if goal_of[k] < 0:
                    s = k
                    break
            if s < 0:
                if may_grow:
                    return rows, i, filled, hits
                for k in range(cap):
                    if used[k] < clock and (s < 0 or used[k] < used[s]):
                        s = k
                if s < 0:
                    return rows, i, filled, hits
                slot_of[goal_of[s]] = -1
            goal_of[s] = g
            slot_of[g] = s
            bfs_into(nbrs, blocked, free, g, table[s], unreachable, scratch, queue)
            filled += 1
        else:
            hits += 1
        used[s] = clock
        rows[i] = s
    return rows, n, filled, hits


@njit(cache=True)
def nearest_in_order(table: np.ndarray, rows: np.ndarray, col: np.ndarray, unreach: int,
                     cells: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Greedy assignment in order: for each k, the index of the not yet chosen cell nearest to the goal of
    row ``rows[k]`` (unreachable counts as 2**30 steps; ties: the lower index), or -1 when none is left."""
    m = rows.shape[0]
    out = np.full(m, -1, np.int64)
    taken = np.zeros(cells.shape[0], np.bool_)
    for k in range(min(m, cells.shape[0])):
        dist = table[rows[k]]
        best, best_d = -1, np.int64(0)
        for i in range(cells.shape[0]):
            if taken[i]:
                continue
            d = np.int64(dist[col[cells[i]]])
            if d < 0 or d == unreach:
                d = np.int64(1 << 30)
            if best < 0 or d < best_d:
                best, best_d = i, d
        out[k] = best
        taken[best] = True
    return out


def steps_between(cache: DistanceCache, goals: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Steps from ``cells[i]`` to ``goals[i]`` for every i (-1: unreachable), one cache call."""
    with cache.lock:
        rows = cache.rows(goals)
        d: np.ndarray = cache.table[rows, cache.col[np.asarray(cells, np.int64)]].astype(np.int64)
    d[d == cache.unreachable] = -1
    return d


@njit(cache=True)
def _first_not_floor(cells: np.ndarray, blocked: np.ndarray) -> int:  # pragma: no cover
    """Index of the first cell off the grid or on a shelf, or -1."""
    for i in range(cells.shape[0]):
        c = cells[i]
        if c < 0 or c >= blocked.shape[0] or blocked[c]:
            return i
    return -1


# --------------------------------------------------------------------------- the cache


class DistanceCache:
    """A layout's distance rows: computed on demand, shared, least recently used out past `max_bytes`.

    ``table[rows[i], col[cell]]`` is the number of steps from `cell` to goal i (`unreachable`: none)."""

    _by_layout: weakref.WeakKeyDictionary[Any, DistanceCache] = weakref.WeakKeyDictionary()
    _registry_lock = threading.Lock()

    def __init__(self, nbrs: np.ndarray, blocked: np.ndarray, max_bytes: int | None = None) -> None:
        self.nbrs = np.ascontiguousarray(nbrs, np.int64).reshape(-1, 4)
        self.blocked = np.ascontiguousarray(blocked, np.bool_).reshape(-1)
        if self.nbrs.shape[0] != self.blocked.shape[0]:
            raise ValueError(f"nbrs: need one row per cell ({self.blocked.shape[0]}), got {self.nbrs.shape[0]}")
        n_cells = self.blocked.shape[0]
        free = np.flatnonzero(~self.blocked).astype(np.int64)
        self.free = free
        """The free cells, in the order of a row's entries."""
        self.col = np.full(n_cells, 0, np.int64)
        """Column of each free cell in a row (shelves: 0, never read for them)."""
        self.col[free] = np.arange(free.shape[0])
        self.n_free = int(free.shape[0])
        self.dtype = np.dtype(np.uint16) if self.n_free < 0xFFFF else np.dtype(np.int32)
        self.unreachable = int(UNREACHABLE16) if self.dtype == np.uint16 else -1
        """The entry of a cell the goal cannot be reached from."""
        budget = default_cache_bytes() if max_bytes is None else max_bytes
        if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
            raise ValueError(f"max_bytes: must be a whole number of bytes >= 1, got {budget!r}")
        self.max_bytes = budget
        self.row_bytes = max(1, self.n_free) * self.dtype.itemsize
        self.max_rows = max(1, min(budget // self.row_bytes, self.n_free))
        """Rows the budget holds, at most one per free cell (a single call may grow past it: `rows`)."""
        cap = self.max_rows
        # Reserved whole and never copied: the pages of a row are only touched (resident) once it is filled.
        self.table = np.empty((cap, max(1, self.n_free)), self.dtype)
        self._slot_of = np.full(n_cells, -1, np.int64)
        self._goal_of = np.full(cap, -1, np.int64)
        self._used = np.zeros(cap, np.int64)
        self._clock = 0
        self.lock = threading.RLock()
        """Held while a caller reads rows it was given (another thread's call could evict them)."""
        self.hits = 0
        self.misses = 0
        """Searches run (cache misses)."""
        self.bfs_seconds = 0.0
        """Wall time of the calls that ran searches."""

    @classmethod
    def for_layout(cls, layout: Layout) -> DistanceCache:
        """The cache every user of `layout` shares (made on first use, kept while the layout lives)."""
        with cls._registry_lock:
            cache = cls._by_layout.get(layout)
            if cache is None:
                cache = cls(layout.neighbour_array, layout.shelf_mask)
                cls._by_layout[layout] = cache
            return cache

    # ---- lookups

    def check(self, what: str, cells: Any) -> np.ndarray:
        """`cells` as int64; ValueError naming the first that is not a floor cell."""
        arr = np.asarray(cells, dtype=np.int64).reshape(-1)
        bad = int(_first_not_floor(arr, self.blocked))
        if bad >= 0:
            raise ValueError(f"{what}[{bad}]: cell {int(arr[bad])} is not a floor cell of the layout")
        return arr

    def rows(self, goals: Any, keep: bool = True) -> np.ndarray:
        """For each goal cell (checked), its row in `table`, searching for missing ones. The rows of one
        call are never evicted by that call (`keep`: nor by the next one that needs room)."""
        goals = self.check("goals", goals)
        with self.lock:
            t0 = time.perf_counter()
            self._clock += 1 if keep else 0
            clock = self._clock
            searched = 0
            while True:
                may_grow = self.table.shape[0] < self.max_rows
                rows, done, filled, hits = _fill_rows(self.nbrs, self.blocked, self.free, goals, self._slot_of,
                                                      self._goal_of, self._used, clock, self.table,
                                                      self.unreachable, may_grow)
                self.misses += filled
                searched += filled
                if done == goals.shape[0]:
                    # the last pass's hits, less the rows earlier passes of this call filled (a pass cut
                    # short for room is tried again whole, and growing evicts nothing)
                    self.hits += hits - (searched - filled)
                    if filled:
                        self.bfs_seconds += time.perf_counter() - t0
                    return np.asarray(rows)
                cap = self.table.shape[0]
                grown = min(2 * cap, self.max_rows) if may_grow else cap + len(np.unique(goals))
                self._grow(max(grown, cap + 1))

    def _grow(self, cap: int) -> None:
        old = self.table.shape[0]
        table = np.empty((cap, self.table.shape[1]), self.dtype)
        table[:old] = self.table
        self.table = table
        self._goal_of = np.concatenate([self._goal_of, np.full(cap - old, -1, np.int64)])
        self._used = np.concatenate([self._used, np.zeros(cap - old, np.int64)])

    def distance(self, goal: int, cell: int) -> int:
        """Steps from `cell` to `goal` (-1: unreachable or a shelf)."""
        with self.lock:
            row = int(self.rows([goal])[0])
            if not 0 <= cell < self.blocked.shape[0] or self.blocked[cell]:
                return -1
            d = int(self.table[row, self.col[cell]])
        return -1 if d == self.unreachable else d

    def full(self, goal: int) -> np.ndarray:
        """Steps from every cell to `goal`, one int32 per cell (-1: unreachable or a shelf); a new array."""
        with self.lock:
            row = self.table[int(self.rows([goal])[0])]
            out = np.full(self.blocked.shape[0], -1, np.int32)
            free = ~self.blocked
            vals = row[self.col[free]].astype(np.int32)
            vals[row[self.col[free]] == self.unreachable] = -1
            out[free] = vals
        return out

    def stats(self) -> dict[str, float]:
        """Hits, misses (searches), hit rate, search seconds and ms per search, rows and MiB held."""
        asked = self.hits + self.misses
        return {"hits": self.hits, "misses": self.misses, "hit_rate": self.hits / asked if asked else 0.0,
                "bfs_seconds": self.bfs_seconds,
                "bfs_ms_per_goal": 1000.0 * self.bfs_seconds / self.misses if self.misses else 0.0,
                "rows": int((self._goal_of >= 0).sum()),
                "mib": int((self._goal_of >= 0).sum()) * self.row_bytes / (1 << 20),
                "max_mib": self.max_bytes / (1 << 20)}
