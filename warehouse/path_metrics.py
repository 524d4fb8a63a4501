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
restarts them when a robot finishes a route. Every tick costs a few numpy
operations over the robots plus one compiled robots × humans pass.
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


@njit(cache=True)
def nearest_distances(rr: np.ndarray, rc: np.ndarray, hr: np.ndarray, hc: np.ndarray) -> np.ndarray:  # pragma: no cover
    """Euclidean distance from each robot (rows `rr`, columns `rc`) to its nearest human (`hr`, `hc`); inf
    without humans."""
    out = np.empty(rr.shape[0])
    for i in range(rr.shape[0]):
        best = np.inf
        for j in range(hr.shape[0]):
            dr = rr[i] - hr[j]
            dc = rc[i] - hc[j]
            d = dr * dr + dc * dc
            if d < best:
                best = d
        out[i] = math.sqrt(best)
    return out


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
        self._cell_obstacle = cell_obstacle_distance(free, obstacles).ravel()
        self.length = 0.0
        self.turns = 0.0
        self.deliveries = 0
        self.robot_ticks = 0
        """Robot-ticks measured (every robot, every `update`)."""
        self.near_ticks = 0
        self._human_sum = 0.0
        self._human_ticks = 0
        self.human_min = math.inf
        self._obstacle_sum = 0.0
        self._obstacle_ticks = 0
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
        self._prev_live: np.ndarray | None = None
        self._head_r = np.zeros(self.n_robots, np.int64)
        self._head_c = np.zeros(self.n_robots, np.int64)

    def _cells(self, cells: Sequence[int] | np.ndarray, what: str, count: int | None) -> np.ndarray:
        arr = np.asarray(cells, dtype=np.int64).reshape(-1)
        if count is not None and arr.shape[0] != count:
            raise ValueError(f"{what}: expected {count} cells, got {arr.shape[0]}")
        if arr.size and (int(arr.min()) < 0 or int(arr.max()) >= self.n_cells):
            bad = int(arr[(arr < 0) | (arr >= self.n_cells)][0])
            raise ValueError(f"{what}: cell {bad} is off the {self.n_cells}-cell grid")
        return arr

    def update(self, robots: Sequence[int] | np.ndarray, humans: Sequence[int] | np.ndarray = (),
               deliveries: int = 0, active: Sequence[bool] | np.ndarray | None = None) -> None:
        """One tick: every robot's cell, every human's cell (flat indices), the tick's deliveries, and which
        robots are on the floor (`active`; None: all). A robot's move counts when it was on the floor at the
        last tick (its last move may take it off); its distances count while it is on the floor."""
        pos = self._cells(robots, "robots", self.n_robots)
        hum = self._cells(humans, "humans", None)
        live = None if active is None else np.asarray(active, dtype=np.bool_).reshape(-1)
        if live is not None and live.shape[0] != self.n_robots:
            raise ValueError(f"active: expected {self.n_robots} flags, got {live.shape[0]}")
        if deliveries < 0:
            raise ValueError(f"deliveries: must be 0 or more, got {deliveries}")
        self.deliveries += int(deliveries)
        rr, rc = np.divmod(pos, self.width)
        if self._prev is not None:
            pr, pc = np.divmod(self._prev, self.width)
            dr, dc = rr - pr, rc - pc
            moved = (dr != 0) | (dc != 0)
            if self._prev_live is not None:  # a robot on the floor at the last tick made this tick's move
                moved &= self._prev_live
            if moved.any():
                idx = np.flatnonzero(moved)
                mr, mc = dr[idx], dc[idx]
                step = np.hypot(mr, mc)
                hr, hc = self._head_r[idx], self._head_c[idx]
                had = (hr != 0) | (hc != 0)
                cos = (hr * mr + hc * mc) / np.where(had, np.hypot(hr, hc) * step, 1.0)
                turn = np.where(had, np.arccos(np.clip(cos, -1.0, 1.0)) / (math.pi / 2), 0.0)
                turn = np.round(turn, 9)  # exact quarters on the four-connected grid
                self.length += float(step.sum())
                self.turns += float(turn.sum())
                self.route_length[idx] += step
                self.route_turns[idx] += turn
                self._head_r[idx] = mr
                self._head_c[idx] = mc
        self._prev = pos
        self._prev_live = live
        sel = slice(None) if live is None else live
        n_live = self.n_robots if live is None else int(live.sum())
        self.robot_ticks += n_live
        obst = self._cell_obstacle[pos[sel]]
        ok = np.isfinite(obst)
        self._obstacle_sum += float(obst[ok].sum())
        self._obstacle_ticks += int(ok.sum())
        if hum.size and n_live:
            hr_, hc_ = np.divmod(hum, self.width)
            dist = nearest_distances(rr.astype(np.float64), rc.astype(np.float64), hr_.astype(np.float64),
                                     hc_.astype(np.float64))
            if live is not None:
                dist = np.where(live, dist, np.inf)
            near = dist < self.min_dist
            counted = dist[sel]
            self._human_sum += float(counted.sum())
            self._human_ticks += n_live
            self.human_min = min(self.human_min, float(counted.min()))
            self.near_ticks += int(near.sum())
            np.minimum(self.route_human_min, dist, out=self.route_human_min)
            self.near = near
            self.nearest_human = dist
        else:
            self.near = np.zeros(self.n_robots, np.bool_)
            self.nearest_human = np.full(self.n_robots, np.inf)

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
        return {
            "path_length_mean": self.length / n if n else None,
            "turns_per_delivery": self.turns / n if n else None,
            "human_distance_mean": self._human_sum / self._human_ticks if self._human_ticks else None,
            "human_distance_min": self.human_min if math.isfinite(self.human_min) else None,
            "ticks_near_humans": self.near_ticks,
            "obstacle_distance_mean": self._obstacle_sum / self._obstacle_ticks if self._obstacle_ticks else None,
        }

    def merge(self, other: PathMetrics) -> None:
        """Add `other`'s totals (another run on the same grid) to these; the per-robot counters are kept."""
        self.length += other.length
        self.turns += other.turns
        self.deliveries += other.deliveries
        self.robot_ticks += other.robot_ticks
        self.near_ticks += other.near_ticks
        self._human_sum += other._human_sum
        self._human_ticks += other._human_ticks
        self.human_min = min(self.human_min, other.human_min)
        self._obstacle_sum += other._obstacle_sum
        self._obstacle_ticks += other._obstacle_ticks
