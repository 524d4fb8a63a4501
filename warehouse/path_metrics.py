"""Route metrics of a fleet, tick by tick: the thesis's path metrics (3.1, 4.1) plus distance to people.

`PathMetrics` is fed every tick's robot cells and human cells (flat cell
indices of one grid) and, optionally, how many deliveries the tick made; it
keeps running totals and per-robot route counters, so a run reports

* ``path_length_mean``: cells moved per delivery (the Euclidean length of
  every move, 1 for the four-connected moves of the warehouse, summed over
  the robots, divided by the deliveries);
* ``turns_per_delivery``: turns per delivery, a turn weighing the angle
  between a robot's move and its previous move in quarter turns (90° = 1,
  180° = 2, 45° = 0.5); a wait keeps the heading, so wait-then-move in the
  same direction is no turn; a robot's first move turns by 0;
* ``human_distance_mean`` / ``human_distance_min``: over the robot-ticks,
  the mean and the minimum Euclidean distance between cell centres from the
  robot to its nearest human (None without humans). Euclidean, as the
  thesis's obstacle distances (eq. 3.2) and `warehouse.route`;
* ``ticks_near_humans``: robot-ticks with a human closer than ``min_dist``
  (strictly: eq. 3.2 costs nothing at distance exactly MinDist), default 3
  as in the thesis;
* ``obstacle_distance_mean``: over the robot-ticks, the mean Euclidean
  distance from the robot's cell to its ``obstacles`` (default 10) closest
  static obstacle cells, as `warehouse.route.path_metrics` averages it over
  a path's cells (the map border is no obstacle; None on a map without any).

The per-robot route counters (``route_length``, ``route_turns``,
``route_human_min``) are what a task record stores: `take_route` reads and
restarts them when a robot finishes a route. A tick is one compiled pass over
the robots (robots × humans for the nearest human); `update_episode` runs a
whole episode's ticks in one call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from warehouse.layout import Layout

MIN_DIST = 3.0
"""Distance to a human below which a robot-tick counts as near (the thesis's MinDist)."""
OBSTACLES = 10
"""Closest static obstacles averaged for ``obstacle_distance_mean`` (the thesis's N)."""
METRIC_KEYS = ("path_length_mean", "turns_per_delivery", "human_distance_mean", "human_distance_min",
               "ticks_near_humans", "obstacle_distance_mean")
"""The figures `PathMetrics.summary` reports, in order."""


_ACC = 9
"""Totals of `PathMetrics`: length, turns, human distance sum, its robot-ticks, near robot-ticks, obstacle
distance sum, its robot-ticks, robot-ticks, smallest human distance."""


@njit(cache=True)
def _first_off(cells: np.ndarray, n: int) -> int:  # pragma: no cover - compiled
    """Index of the first cell outside 0..n-1, or -1."""
    for i in range(cells.shape[0]):
        if cells[i] < 0 or cells[i] >= n:
            return i
    return -1


@njit(cache=True)
def _tick(pos: np.ndarray, prev: np.ndarray, prev_live: np.ndarray, live: np.ndarray, has_prev: bool,
          humans: np.ndarray, width: int, head_r: np.ndarray, head_c: np.ndarray, route_length: np.ndarray,
          route_turns: np.ndarray, route_human_min: np.ndarray, cell_obstacle: np.ndarray, min_dist: float,
          near: np.ndarray, nearest: np.ndarray, acc: np.ndarray) -> None:  # pragma: no cover - compiled
    """One tick of `PathMetrics.update`, in place on its arrays (`_ACC` for `acc`)."""
    n_h = humans.shape[0]
    hr = np.empty(n_h)
    hc = np.empty(n_h)
    for j in range(n_h):
        hr[j] = humans[j] // width
        hc[j] = humans[j] % width
    for i in range(pos.shape[0]):
        r = pos[i] // width
        c = pos[i] % width
        if has_prev and prev_live[i] and pos[i] != prev[i]:
            mr = r - prev[i] // width
            mc = c - prev[i] % width
            step = math.sqrt(mr * mr + mc * mc)
            turn = 0.0
            if head_r[i] != 0 or head_c[i] != 0:
                cos = (head_r[i] * mr + head_c[i] * mc) / (math.sqrt(head_r[i] ** 2 + head_c[i] ** 2) * step)
                turn = math.acos(min(1.0, max(-1.0, cos))) / (math.pi / 2)
                turn = math.floor(turn * 1e9 + 0.5) / 1e9  # exact quarters on the four-connected grid
            acc[0] += step
            acc[1] += turn
            route_length[i] += step
            route_turns[i] += turn
            head_r[i] = mr
            head_c[i] = mc
        near[i] = False
        nearest[i] = np.inf
        if not live[i]:
            continue
        acc[7] += 1
        ob = cell_obstacle[pos[i]]
        if not math.isnan(ob):
            acc[5] += ob
            acc[6] += 1
        if n_h == 0:
            continue
        best = np.inf
        for j in range(n_h):
            d = (r - hr[j]) ** 2 + (c - hc[j]) ** 2
            if d < best:
                best = d
        best = math.sqrt(best)
        nearest[i] = best
        acc[2] += best
        acc[3] += 1
        if best < acc[8]:
            acc[8] = best
        if best < min_dist:
            near[i] = True
            acc[4] += 1
        if best < route_human_min[i]:
            route_human_min[i] = best


@njit(cache=True)
def _episode(pos: np.ndarray, humans: np.ndarray, live: np.ndarray, width: int, head_r: np.ndarray,
             head_c: np.ndarray, route_length: np.ndarray, route_turns: np.ndarray, route_human_min: np.ndarray,
             cell_obstacle: np.ndarray, min_dist: float, near: np.ndarray, nearest: np.ndarray,
             acc: np.ndarray) -> None:  # pragma: no cover - compiled
    """`_tick` for every tick of an episode (rows of `pos`, `humans`, `live`), the first tick placing the robots."""
    for t in range(pos.shape[0]):
        p = t - 1 if t > 0 else 0
        _tick(pos[t], pos[p], live[p], live[t], t > 0, humans[t], width, head_r, head_c, route_length, route_turns,
              route_human_min, cell_obstacle, min_dist, near, nearest, acc)


def cell_obstacle_distance(free: np.ndarray, n: int = OBSTACLES) -> np.ndarray:
    """H x W: per cell the mean Euclidean distance to its `n` closest obstacle (non-free) cells; NaN on a map
    without obstacles."""
    from warehouse.route import _closest_obstacles

    dists = _closest_obstacles(np.ascontiguousarray(free, dtype=np.bool_), int(n))
    finite = np.isfinite(dists)
    count = finite.sum(axis=2)
    total = np.where(finite, dists, 0.0).sum(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.asarray(np.where(count > 0, total / np.maximum(count, 1), np.nan))


def turn_quarters(prev: tuple[int, int], move: tuple[int, int]) -> float:
    """The angle between two non-zero moves in quarter turns (0 same direction, 1 at 90°, 2 reversed)."""
    dot = prev[0] * move[0] + prev[1] * move[1]
    norm = math.hypot(*prev) * math.hypot(*move)
    return math.acos(max(-1.0, min(1.0, dot / norm))) / (math.pi / 2)


@dataclass(frozen=True)
class RouteFigures:
    """One robot's figures since its route began (`PathMetrics.take_route`)."""

    length: float
    """Cells moved."""
    turns: float
    """Quarter turns (90° = 1)."""
    human_min: float | None
    """Smallest distance to a human along it (None: no human on the floor)."""


class PathMetrics:
    """Running route metrics of `robots` robots on the grid `free` (H x W, True where a robot may stand).

    `update(robots, humans)` once per tick (the first call only places the robots); `summary()` the figures
    (module docstring). `start_episode()` forgets positions and headings (a reset, not a move).
    """

    def __init__(self, free: np.ndarray, robots: int, *, min_dist: float = MIN_DIST,
                 obstacles: int = OBSTACLES) -> None:
        free = np.asarray(free, dtype=np.bool_)
        if free.ndim != 2:
            raise ValueError(f"free: expected an H x W boolean grid, got shape {free.shape}")
        if not (isinstance(min_dist, int | float) and math.isfinite(min_dist) and min_dist > 0):
            raise ValueError(f"min_dist: must be a finite number > 0, got {min_dist!r}")
        if isinstance(obstacles, bool) or not isinstance(obstacles, int) or obstacles < 1:
            raise ValueError(f"obstacles: must be a whole number >= 1, got {obstacles!r}")
        if robots < 0:
            raise ValueError(f"robots: must be 0 or more, got {robots}")
        self.width = int(free.shape[1])
        self.n_cells = int(free.size)
        self.min_dist = float(min_dist)
        self.obstacles = obstacles
        self.n_robots = robots
        self._cell_obstacle = np.ascontiguousarray(cell_obstacle_distance(free, obstacles).ravel())
        self.deliveries = 0
        self._acc = np.zeros(_ACC)
        self._acc[8] = np.inf
        self._all_live = np.ones(robots, np.bool_)
        self.route_length = np.zeros(robots)
        self.route_turns = np.zeros(robots)
        self.route_human_min = np.full(robots, np.inf)
        self.near = np.zeros(robots, np.bool_)
        """Per robot: a human closer than `min_dist` at the last tick."""
        self.nearest_human = np.full(robots, np.inf)
        """Per robot: distance to the nearest human at the last tick (inf: none)."""
        self.start_episode()

    @classmethod
    def for_layout(cls, layout: Layout, robots: int, *, min_dist: float = MIN_DIST,
                   obstacles: int = OBSTACLES) -> PathMetrics:
        """Metrics on a warehouse layout: shelves are the static obstacles (desks, goals and floor are free)."""
        free = ~np.asarray(layout.shelf_mask).reshape(layout.height, layout.width)
        return cls(free, robots, min_dist=min_dist, obstacles=obstacles)

    def start_episode(self) -> None:
        """The next `update` places the robots again: no move, no turn, headings forgotten."""
        self._prev: np.ndarray | None = None
        self._prev_live = self._all_live
        self._head_r = np.zeros(self.n_robots, np.int64)
        self._head_c = np.zeros(self.n_robots, np.int64)

    def _cells(self, cells: Sequence[int] | np.ndarray, what: str, count: int | None) -> np.ndarray:
        arr = np.array(cells, dtype=np.int64).reshape(-1)  # a copy: callers may pass arrays they change in place
        if count is not None and arr.shape[0] != count:
            raise ValueError(f"{what}: expected {count} cells, got {arr.shape[0]}")
        bad = _first_off(arr, self.n_cells)
        if bad >= 0:
            raise ValueError(f"{what}: cell {int(arr[bad])} is off the {self.n_cells}-cell grid")
        return arr

    def update(self, robots: Sequence[int] | np.ndarray, humans: Sequence[int] | np.ndarray = (),
               deliveries: int = 0, active: Sequence[bool] | np.ndarray | None = None) -> None:
        """One tick: every robot's cell, every human's cell (flat indices), the tick's deliveries, and which
        robots are on the floor (`active`; None: all). A robot's move counts when it was on the floor at the
        last tick (its last move may take it off); its distances count while it is on the floor."""
        pos = self._cells(robots, "robots", self.n_robots)
        hum = self._cells(humans, "humans", None)
        if active is None:
            live = self._all_live
        else:
            live = np.array(active, dtype=np.bool_).reshape(-1)
            if live.shape[0] != self.n_robots:
                raise ValueError(f"active: expected {self.n_robots} flags, got {live.shape[0]}")
        if deliveries < 0:
            raise ValueError(f"deliveries: must be 0 or more, got {deliveries}")
        self.deliveries += int(deliveries)
        has_prev = self._prev is not None
        _tick(pos, self._prev if self._prev is not None else pos, self._prev_live, live, has_prev, hum, self.width,
              self._head_r, self._head_c, self.route_length, self.route_turns, self.route_human_min,
              self._cell_obstacle, self.min_dist, self.near, self.nearest_human, self._acc)
        self._prev = pos
        self._prev_live = live

    def update_episode(self, robots: np.ndarray, humans: np.ndarray, active: np.ndarray | None = None) -> None:
        """A whole episode at once: `start_episode`, then `update` for every tick t with ``robots[t]``,
        ``humans[t]`` and ``active[t]`` (ticks x robots, ticks x humans, ticks x robots arrays); one compiled
        call instead of one per tick. Deliveries are not counted (give them to `summary`)."""
        pos = np.array(robots, dtype=np.int64)
        hum = np.array(humans, dtype=np.int64)
        if pos.ndim != 2 or pos.shape[1] != self.n_robots:
            raise ValueError(f"robots: expected ticks x {self.n_robots} cells, got shape {pos.shape}")
        if hum.ndim != 2 or hum.shape[0] != pos.shape[0]:
            raise ValueError(f"humans: expected {pos.shape[0]} ticks of human cells, got shape {hum.shape}")
        live = np.ones(pos.shape, np.bool_) if active is None else np.array(active, dtype=np.bool_)
        if live.shape != pos.shape:
            raise ValueError(f"active: expected shape {pos.shape}, got {live.shape}")
        for what, cells in (("robots", pos), ("humans", hum)):
            bad = _first_off(cells.reshape(-1), self.n_cells)
            if bad >= 0:
                raise ValueError(f"{what}: cell {int(cells.reshape(-1)[bad])} is off the {self.n_cells}-cell grid")
        self.start_episode()
        if not pos.shape[0]:
            return
        _episode(pos, hum, live, self.width, self._head_r, self._head_c, self.route_length, self.route_turns,
                 self.route_human_min, self._cell_obstacle, self.min_dist, self.near, self.nearest_human, self._acc)
        self._prev = pos[-1].copy()
        self._prev_live = live[-1].copy()

    @property
    def length(self) -> float:
        """Cells moved, all robots."""
        return float(self._acc[0])

    @property
    def turns(self) -> float:
        """Quarter turns, all robots."""
        return float(self._acc[1])

    @property
    def near_ticks(self) -> int:
        """Robot-ticks with a human closer than `min_dist`."""
        return int(self._acc[4])

    @property
    def robot_ticks(self) -> int:
        """Robot-ticks measured (robots on the floor, every `update`)."""
        return int(self._acc[7])

    @property
    def human_min(self) -> float:
        """Smallest robot-to-human distance seen (inf: none)."""
        return float(self._acc[8])

    def take_route(self, robot: int) -> RouteFigures:
        """Robot `robot`'s figures since its last `take_route` (or the start), and restart its counters."""
        if not 0 <= robot < self.n_robots:
            raise ValueError(f"robot: expected 0..{self.n_robots - 1}, got {robot}")
        hm = float(self.route_human_min[robot])
        out = RouteFigures(length=float(self.route_length[robot]), turns=float(self.route_turns[robot]),
                           human_min=hm if math.isfinite(hm) else None)
        self.route_length[robot] = 0.0
        self.route_turns[robot] = 0.0
        self.route_human_min[robot] = np.inf
        return out

    def summary(self, deliveries: int | None = None) -> dict[str, Any]:
        """The figures of `METRIC_KEYS` (None where undefined: no delivery, no human, no obstacle).
        `deliveries` overrides the count fed to `update`."""
        n = self.deliveries if deliveries is None else int(deliveries)
        a = self._acc
        return {
            "path_length_mean": float(a[0]) / n if n else None,
            "turns_per_delivery": float(a[1]) / n if n else None,
            "human_distance_mean": float(a[2] / a[3]) if a[3] else None,
            "human_distance_min": self.human_min if math.isfinite(self.human_min) else None,
            "ticks_near_humans": self.near_ticks,
            "obstacle_distance_mean": float(a[5] / a[6]) if a[6] else None,
        }

    def merge(self, other: PathMetrics) -> None:
        """Add `other`'s totals (another run on the same grid) to these; the per-robot counters are kept."""
        self.deliveries += other.deliveries
        self._acc[:8] += other._acc[:8]
        self._acc[8] = min(self._acc[8], other._acc[8])
