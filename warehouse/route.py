"""The thesis's section-3.1 global planner: one robot, a known 2D grid, priority-shaped rewards.

Tabular Q-learning over the cells of a static grid with eight actions (four
straight, four diagonal), trained toward one destination so that the greedy
policy leads there from any free cell (thesis 3.1, Algorithm 1). The reward
of a step into cell ``s`` is eq. 3.5, ``r_d + r_saf + r_t + r_g``:

* **path length** (eq. 3.1): ``-K_d`` for a straight move, ``-sqrt(2) K_d``
  for a diagonal one;
* **safety** (eq. 3.2): ``sum_i min(0, -K_s (MinDist - d_i))`` over the N
  obstacle cells closest to ``s`` (Euclidean distance between cell centres),
  so an obstacle farther than MinDist costs nothing;
* **energy** (eq. 3.3, 2D case): ``-(K_t / pi) * angle``, with ``angle`` in
  [0, pi] the turn between the previous move and this one (the first move of
  an episode turns by 0);
* **arrival / collision** (eq. 3.4): +100 on reaching the destination,
  -100 on hitting an obstacle; either ends the episode.

A move off the map or into an obstacle is a collision; so is a diagonal move
whose two orthogonal neighbours are not both free (a robot cannot squeeze
between two obstacle corners, nor clip one). The map border is not an
obstacle for the safety term: it has no extent beyond the map.

Training (3.1.2): ε-greedy with ε decaying linearly from 1 to 0.1 over the
episodes, exploring starts (a new random free start cell every ``k`` episodes,
kept for those ``k`` episodes; with ``k = 0`` always the given start), eq. 3.6 while the episode runs and eq. 3.7 on its last
step. Ties between equal Q-values are broken at random. The whole training
loop is one compiled kernel; everything is reproducible from (grid, goal,
start, priorities, config, seed).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

# Actions in the thesis's order of Figure 11: four straight, then four diagonal.
ACTIONS: tuple[tuple[int, int], ...] = (
    (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1),
)
ACTION_NAMES = ("up", "down", "left", "right", "up-left", "up-right", "down-left", "down-right")
_DR = np.array([a[0] for a in ACTIONS], dtype=np.int64)
_DC = np.array([a[1] for a in ACTIONS], dtype=np.int64)
OBSTACLE_CHARS = frozenset("#@OTW")
# Path colours of the policy picture, one per priority set (the thesis draws red, then green).
_PATH_COLOURS = ("#d62728", "#2ca02c", "#1f77b4", "#9467bd")
GOAL_REWARD = 100.0
HIT_REWARD = -100.0


class RouteError(ValueError):
    """Input the planner cannot use; the message names the field or cell that is wrong."""


@dataclass(frozen=True)
class Priorities:
    """The user's weights on the three priorities of thesis 3.1.1, and the safety term's reach."""

    length: float = 2.0
    """K_d, eq. 3.1: cost per unit of path length."""
    safety: float = 0.0
    """K_s, eq. 3.2: cost per unit an obstacle is nearer than `min_dist`."""
    energy: float = 1.5
    """K_t, eq. 3.3: cost of a half turn (scaled linearly with the turn angle)."""
    min_dist: float = 3.0
    """MinDist: obstacles at this Euclidean distance (cells) or farther cost nothing."""
    obstacles: int = 10
    """N: how many of the closest obstacles the safety term and the distance metric count."""
    human_weight: float = 3.0
    """The warehouse's safety term only: a human nearer than `min_dist` counts this many times a
    static obstacle at the same distance (humans matter more). The single-robot planner has no humans."""
    human_reach: float | None = None
    """The served planners' routing only: the humans' clearance in cells (None: `min_dist`, nothing added). Above
    `min_dist`, a human also costs a cell ``K_s x human_weight x (human_reach - max(d, min_dist))`` for d below
    `human_reach` (d the cell's Euclidean distance to the human): a field that falls off from MinDist to zero at
    `human_reach`, so routes keep to the aisles farther from people and idle robots back away further. Training's
    shaping and the measured MinDist stay eq. 3.2's."""
    human_detour: float | None = None
    """The served ``pibt``, ``gpibt`` and ``qtable`` planners' routing only: a time budget for keeping away from
    people (None: off). A leg whose shortest route is D moves may take up to ``ceil(human_detour x D)`` ticks, and
    while it has time to spare the robot takes the route whose cells are farthest from the nearest person, each
    tick priced (`warehouse.planners.detour`); at least 1. Training's shaping stays eq. 3.2's."""

    def __post_init__(self) -> None:
        for name in ("length", "safety", "energy", "human_weight"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise RouteError(f"priorities: {name} must be a finite number, got {value!r}")
            if value < 0:
                raise RouteError(f"priorities: {name} must be >= 0, got {value}")
        if (not isinstance(self.min_dist, int | float) or isinstance(self.min_dist, bool)
                or not math.isfinite(self.min_dist) or self.min_dist <= 0):
            raise RouteError(f"min_dist must be a finite number > 0, got {self.min_dist!r}")
        if isinstance(self.obstacles, bool) or not isinstance(self.obstacles, int) or self.obstacles < 1:
            raise RouteError(f"obstacles must be an integer >= 1, got {self.obstacles!r}")
        reach = self.human_reach
        if reach is not None and (not isinstance(reach, int | float) or isinstance(reach, bool)
                                  or not math.isfinite(reach) or reach < self.min_dist):
            raise RouteError(f"priorities: human_reach must be a finite number >= min_dist ({self.min_dist:g}) "
                             f"or None, got {reach!r}")
        detour = self.human_detour
        if detour is not None and (not isinstance(detour, int | float) or isinstance(detour, bool)
                                   or not math.isfinite(detour) or detour < 1):
            raise RouteError(f"priorities: human_detour must be a finite number >= 1 or None, got {detour!r}")

    @property
    def reach(self) -> float:
        """The humans' clearance for routing: `human_reach`, or `min_dist` when unset."""
        return self.min_dist if self.human_reach is None else float(self.human_reach)

    @property
    def any_weight(self) -> bool:
        """Whether any of the three weights is above 0 (all 0 shapes nothing)."""
        return self.length > 0 or self.safety > 0 or self.energy > 0

    def as_dict(self) -> dict[str, float | int]:
        """The JSON form (policy metadata, the service): every field by name, `human_reach` and `human_detour`
        only when set."""
        optional = ("human_reach", "human_detour")
        out: dict[str, float | int] = {k: v for k, v in asdict(self).items() if k not in optional}
        for name in optional:
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    @classmethod
    def from_dict(cls, data: Any, where: str = "priorities") -> Priorities:
        """`as_dict`'s inverse; a missing field takes its default, an unknown one is an error naming it."""
        if not isinstance(data, dict):
            raise RouteError(f"{where}: must be a JSON object, got {type(data).__name__}")
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise RouteError(f"{where}: unknown field {unknown[0]!r} (fields: {', '.join(sorted(known))})")
        return cls(**data)


def parse_priorities(text: str, *, min_dist: float = 3.0, obstacles: int = 10,
                     human_weight: float = 3.0, human_reach: float | None = None,
                     human_detour: float | None = None) -> Priorities:
    """``"length=2,safety=1,energy=2"`` → `Priorities`; names not given weigh 0."""
    values = {"length": 0.0, "safety": 0.0, "energy": 0.0}
    seen: set[str] = set()
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, sep, raw = part.partition("=")
        name = name.strip()
        if not sep:
            raise RouteError(f"priorities: {part!r} is not NAME=VALUE (names: length, safety, energy)")
        if name not in values:
            raise RouteError(f"priorities: unknown priority {name!r} (names: length, safety, energy)")
        if name in seen:
            raise RouteError(f"priorities: {name} is given twice")
        seen.add(name)
        try:
            values[name] = float(raw)
        except ValueError:
            raise RouteError(f"priorities: {name} must be a number, got {raw.strip()!r}") from None
    if not seen:
        raise RouteError("priorities: give at least one of length=, safety=, energy=")
    return Priorities(values["length"], values["safety"], values["energy"], min_dist, obstacles, human_weight,
                      human_reach, human_detour)


@dataclass(frozen=True)
class RouteConfig:
    """Training schedule of the section-3.1 planner.

    The thesis's 2D runs (4.1) used alpha 0.1, gamma 0.9 and 10,000 episodes; its
    later runs of the same planner (4.2, 4.3) gamma 0.99. The defaults here are
    alpha 0.1, gamma 0.99 and 100,000 episodes, chosen on Maps 1-4: with gamma 0.9
    the safety set's policy on Map 3 does not reach the goal from every cell (see
    docs/design-notes.md); the training stays well under a second.
    """

    episodes: int = 100_000
    """Ite_Max: training episodes."""
    alpha: float = 0.1
    """Learning rate of eq. 3.6/3.7."""
    gamma: float = 0.99
    """Discount factor."""
    epsilon_start: float = 1.0
    """ε of the first episode."""
    epsilon_end: float = 0.1
    """ε of the last episode (linear decay between)."""
    explore_every: int = 5
    """Exploring starts: a new random free start cell every this many episodes (thesis 4.2: 5); 0: always the given start."""
    max_steps: int = 0
    """Step limit of a training episode; 0: four times the number of free cells."""
    seed: int = 0
    """Seed of the training's random numbers (ε draws, ties, exploring starts)."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise RouteError(f"episodes must be >= 1, got {self.episodes}")
        if not 0 < self.alpha <= 1:
            raise RouteError(f"alpha must be in (0, 1], got {self.alpha}")
        if not 0 <= self.gamma <= 1:
            raise RouteError(f"gamma must be in [0, 1], got {self.gamma}")
        if not (0 <= self.epsilon_end <= self.epsilon_start <= 1):
            raise RouteError("epsilon must decay within [0, 1]: need 0 <= epsilon_end <= epsilon_start <= 1")
        if self.explore_every < 0:
            raise RouteError(f"explore_every must be >= 0, got {self.explore_every}")
        if self.max_steps < 0:
            raise RouteError(f"max_steps must be >= 0, got {self.max_steps}")


# --------------------------------------------------------------------------- maps


@dataclass(frozen=True)
class RouteMap:
    """A static grid: True where a robot may stand."""

    free: np.ndarray = field(repr=False)
    name: str = "map"

    @property
    def height(self) -> int:
        return int(self.free.shape[0])

    @property
    def width(self) -> int:
        return int(self.free.shape[1])

    def check_cell(self, cell: tuple[int, int], what: str) -> None:
        r, c = cell
        if not (0 <= r < self.height and 0 <= c < self.width):
            raise RouteError(f"{what} {r},{c} is outside the {self.height}x{self.width} map {self.name}")
        if not self.free[r, c]:
            raise RouteError(f"{what} {r},{c} is an obstacle on map {self.name}")


def parse_grid(text: str, name: str = "map") -> RouteMap:
    """A grid from text: a MovingAI ``.map`` (its header is skipped) or a layout's rows.

    ``#``, ``@``, ``O``, ``T`` and ``W`` are obstacles; every other character is
    free floor. Lines starting with ``;`` are comments.
    """
    lines = [ln.rstrip() for ln in text.splitlines()]
    if lines and lines[0].startswith("type "):
        try:
            lines = lines[lines.index("map") + 1:]
        except ValueError:
            raise RouteError(f"{name}: a MovingAI map needs a 'map' line before its rows") from None
    rows = [ln for ln in lines if ln and not ln.startswith(";")]
    if not rows:
        raise RouteError(f"{name}: the map has no rows")
    width = len(rows[0])
    for i, row in enumerate(rows):
        if len(row) != width:
            raise RouteError(f"{name}: row {i} has {len(row)} cells, the first row has {width}")
    free = np.array([[ch not in OBSTACLE_CHARS for ch in row] for row in rows], dtype=bool)
    if not free.any():
        raise RouteError(f"{name}: the map has no free cell")
    return RouteMap(free, name)


def builtin_maps() -> list[str]:
    """Names of the shipped route maps (the thesis's Maps 1-4 rebuilt from the figures' descriptions)."""
    folder = resources.files("warehouse").joinpath("route_maps")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".txt"))


def load_map(source: str) -> RouteMap:
    """A route map by name (``map1`` … ``map4``, or a built-in warehouse layout name) or by file path."""
    pkg = resources.files("warehouse")
    for folder in ("route_maps", "layouts"):
        candidate = pkg.joinpath(folder, f"{source}.txt")
        if candidate.is_file():
            return parse_grid(candidate.read_text(encoding="utf-8"), name=source)
    path = Path(source)
    if not path.is_file():
        known = ", ".join(builtin_maps())
        raise RouteError(f"layout {source!r}: no such file, and not a built-in map ({known}) or layout name")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise RouteError(f"layout {source!r}: not a text file") from None
    return parse_grid(text, name=str(path))


# --------------------------------------------------------------------------- obstacle distances


@njit(cache=True)
def _closest_obstacles(free: np.ndarray, n: int) -> np.ndarray:  # pragma: no cover - compiled
    """Per cell, the Euclidean distances to its `n` closest obstacle cells, ascending (inf where fewer)."""
    h, w = free.shape
    out = np.full((h, w, n), np.inf)
    total = h * w - int(free.sum())
    need = min(n, total)
    best = np.empty(n)
    for r in range(h):
        for c in range(w):
            if need == 0:
                continue
            radius = 1
            while True:
                count = 0
                for i in range(n):
                    best[i] = np.inf
                for rr in range(max(0, r - radius), min(h, r + radius + 1)):
                    for cc in range(max(0, c - radius), min(w, c + radius + 1)):
                        if free[rr, cc]:
                            continue
                        d = math.sqrt((rr - r) ** 2 + (cc - c) ** 2)
                        count += 1
                        if d < best[n - 1]:
                            j = n - 1
                            while j > 0 and best[j - 1] > d:
                                best[j] = best[j - 1]
                                j -= 1
                            best[j] = d
                # Every obstacle outside the square is farther than `radius`.
                if count >= need and best[need - 1] <= radius:
                    break
                if radius > h + w:
                    break
                radius *= 2
            for i in range(n):
                out[r, c, i] = best[i]
    return out


def closest_obstacles(grid: RouteMap, n: int) -> np.ndarray:
    """H x W x n distances to the n closest obstacle cells of every cell (inf where the map has fewer)."""
    return _closest_obstacles(np.ascontiguousarray(grid.free), int(n))


def safety_reward(dists: np.ndarray, priorities: Priorities) -> np.ndarray:
    """Eq. 3.2 for every cell: sum over the N closest obstacles of min(0, -K_s (MinDist - d))."""
    gap = np.where(np.isfinite(dists), priorities.min_dist - dists, 0.0)
    return np.asarray(np.minimum(0.0, -priorities.safety * gap).sum(axis=2))


# --------------------------------------------------------------------------- training


@njit(cache=True)
def _step(free: np.ndarray, r: int, c: int, a: int, dr: np.ndarray, dc: np.ndarray) -> tuple[int, int, bool]:  # pragma: no cover
    h, w = free.shape
    nr = r + dr[a]
    nc = c + dc[a]
    if nr < 0 or nr >= h or nc < 0 or nc >= w or not free[nr, nc]:
        return nr, nc, True
    if dr[a] != 0 and dc[a] != 0 and not (free[r + dr[a], c] and free[r, c + dc[a]]):
        return nr, nc, True
    return nr, nc, False


@njit(cache=True)
def _turn(prev: int, a: int, dr: np.ndarray, dc: np.ndarray) -> float:  # pragma: no cover
    if prev < 0:
        return 0.0
    dot = dr[prev] * dr[a] + dc[prev] * dc[a]
    norm = math.sqrt(dr[prev] ** 2 + dc[prev] ** 2) * math.sqrt(dr[a] ** 2 + dc[a] ** 2)
    x = min(1.0, max(-1.0, dot / norm))
    return math.acos(x)


@njit(cache=True)
def _greedy(q: np.ndarray, s: int) -> int:  # pragma: no cover
    best = q[s, 0]
    pick = 0
    ties = 1
    for a in range(1, q.shape[1]):
        v = q[s, a]
        if v > best:
            best = v
            pick = a
            ties = 1
        elif v == best:
            ties += 1
            if np.random.random() * ties < 1.0:
                pick = a
    return pick


@njit(cache=True)
def _train(free: np.ndarray, goal_r: int, goal_c: int, start_r: int, start_c: int, safety: np.ndarray,
           k_d: float, k_t: float, episodes: int, alpha: float, gamma: float, eps0: float, eps1: float,
           explore_every: int, max_steps: int, seed: int, dr: np.ndarray, dc: np.ndarray,
           q: np.ndarray) -> int:  # pragma: no cover - compiled
    """Algorithm 1; returns how many episodes reached the goal."""
    np.random.seed(seed)
    h, w = free.shape
    cells = np.empty(h * w, dtype=np.int64)
    n_free = 0
    for s in range(h * w):
        if free[s // w, s % w] and not (s // w == goal_r and s % w == goal_c):
            cells[n_free] = s
            n_free += 1
    reached = 0
    sqrt2 = math.sqrt(2.0)
    sr, sc = start_r, start_c
    for ep in range(episodes):
        eps = eps0 if episodes == 1 else eps0 + (eps1 - eps0) * ep / (episodes - 1)
        if explore_every > 0 and ep % explore_every == 0:
            s0 = cells[np.random.randint(n_free)]
            sr, sc = s0 // w, s0 % w
        r, c = sr, sc
        prev = -1
        for _t in range(max_steps):
            s = r * w + c
            a = np.random.randint(8) if np.random.random() < eps else _greedy(q, s)
            nr, nc, hit = _step(free, r, c, a, dr, dc)
            reward = -k_d * (sqrt2 if dr[a] != 0 and dc[a] != 0 else 1.0)
            reward -= k_t / math.pi * _turn(prev, a, dr, dc)
            if hit:
                q[s, a] = (1 - alpha) * q[s, a] + alpha * (reward + HIT_REWARD)
                break
            reward += safety[nr, nc]
            if nr == goal_r and nc == goal_c:
                q[s, a] = (1 - alpha) * q[s, a] + alpha * (reward + GOAL_REWARD)
                reached += 1
                break
            s1 = nr * w + nc
            best = q[s1, 0]
            for b in range(1, 8):
                if q[s1, b] > best:
                    best = q[s1, b]
            q[s, a] = (1 - alpha) * q[s, a] + alpha * (reward + gamma * best)
            r, c = nr, nc
            prev = a
    return reached


@njit(cache=True)
def _policy(q: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    out = np.empty(q.shape[0], dtype=np.int64)
    for s in range(q.shape[0]):
        best = q[s, 0]
        pick = 0
        for a in range(1, q.shape[1]):
            if q[s, a] > best:
                best = q[s, a]
                pick = a
        out[s] = pick
    return out


@njit(cache=True)
def _reaches(free: np.ndarray, policy: np.ndarray, goal_r: int, goal_c: int, dr: np.ndarray,
             dc: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Per cell: 1 when following the greedy policy from it reaches the goal, else 0 (-1 on obstacles)."""
    h, w = free.shape
    state = np.zeros(h * w, dtype=np.int8)  # 0 unknown, 1 reaches, 2 fails, 3 on the current walk
    goal = goal_r * w + goal_c
    state[goal] = 1
    walk = np.empty(h * w, dtype=np.int64)
    for s0 in range(h * w):
        if not free[s0 // w, s0 % w] or state[s0] != 0:
            continue
        n = 0
        s = s0
        result = 2
        while True:
            if state[s] == 1:
                result = 1
                break
            if state[s] == 2 or state[s] == 3:
                result = 2
                break
            state[s] = 3
            walk[n] = s
            n += 1
            r, c = s // w, s % w
            nr, nc, hit = _step(free, r, c, policy[s], dr, dc)
            if hit:
                break
            s = nr * w + nc
        for i in range(n):
            state[walk[i]] = result
    out = np.full((h, w), -1, dtype=np.int8)
    for s in range(h * w):
        if free[s // w, s % w]:
            out[s // w, s % w] = 1 if state[s] == 1 else 0
    return out


# --------------------------------------------------------------------------- the result


@dataclass(frozen=True)
class RouteResult:
    """A trained policy toward one goal, the greedy path from the start, and the thesis's path metrics."""

    map_name: str
    goal: tuple[int, int]
    start: tuple[int, int]
    priorities: Priorities
    config: RouteConfig
    path: list[tuple[int, int]]
    """Cells of the greedy path from `start` (included) to the goal, or as far as it got."""
    reached: bool
    path_length: float
    """Sum of the moves' lengths: 1 for straight, sqrt(2) for diagonal (cells)."""
    obstacle_distance: float
    """Mean over the path's cells of the mean distance to its N closest obstacles (cells)."""
    turns: int
    """Moves whose direction differs from the previous move's."""
    coverage: float
    """Share of the free cells from which the greedy policy reaches the goal."""
    seconds: float
    """Training and planning time (wall clock, compiled kernels loaded)."""
    training_success: float
    """Share of training episodes that reached the goal."""
    policy: np.ndarray = field(repr=False)
    """H x W greedy action per cell (index into `ACTIONS`); meaningless on obstacles."""
    reaches: np.ndarray = field(repr=False)
    """H x W: 1 where the policy reaches the goal, 0 where it does not, -1 on obstacles."""
    free: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, Any]:
        """The JSON the CLI prints."""
        return {
            "map": self.map_name,
            "goal": list(self.goal),
            "start": list(self.start),
            # the single-robot planner has no humans: the humans' fields play no part in its routes
            "priorities": {k: v for k, v in asdict(self.priorities).items()
                           if k not in ("human_weight", "human_reach", "human_detour")},
            "episodes": self.config.episodes,
            "seed": self.config.seed,
            "reached": self.reached,
            "path_length": round(self.path_length, 4),
            "obstacle_distance": round(self.obstacle_distance, 4),
            "turns": self.turns,
            "coverage": round(self.coverage, 4),
            "seconds": round(self.seconds, 4),
            "training_success": round(self.training_success, 4),
            "path": [list(c) for c in self.path],
        }


def path_metrics(path: list[tuple[int, int]], dists: np.ndarray) -> tuple[float, float, int]:
    """(length, mean distance to the N closest obstacles, turns) of a path of cells."""
    length = 0.0
    turns = 0
    prev: tuple[int, int] | None = None
    for (r0, c0), (r1, c1) in zip(path, path[1:], strict=False):
        move = (r1 - r0, c1 - c0)
        length += math.sqrt(2.0) if move[0] and move[1] else 1.0
        if prev is not None and move != prev:
            turns += 1
        prev = move
    per_cell = []
    for r, c in path:
        d = dists[r, c]
        d = d[np.isfinite(d)]
        if d.size:
            per_cell.append(float(d.mean()))
    obstacle = float(np.mean(per_cell)) if per_cell else math.inf
    return length, obstacle, turns


_LOADED: list[bool] = []


def _load_kernels() -> None:
    """Compile (or load from numba's cache) the kernels once, so `seconds` times the planning alone."""
    if _LOADED:
        return
    free = np.array([[True, True], [True, False]])
    q = np.zeros((4, len(ACTIONS)))
    _closest_obstacles(free, 1)
    _train(free, 1, 0, 0, 0, np.zeros((2, 2)), 1.0, 1.0, 1, 0.1, 0.9, 1.0, 0.1, 1, 4, 0, _DR, _DC, q)
    _reaches(free, _policy(q), 1, 0, _DR, _DC)
    _step(free, 0, 0, 3, _DR, _DC)
    _LOADED.append(True)


def plan_route(grid: RouteMap, goal: tuple[int, int], start: tuple[int, int] | None = None,
               priorities: Priorities | None = None, config: RouteConfig | None = None) -> RouteResult:
    """Train the section-3.1 planner toward `goal` and follow its policy from `start`.

    `start` defaults to the first free cell in reading order (the thesis's top-left start).
    """
    priorities = priorities or Priorities()
    config = config or RouteConfig()
    grid.check_cell(goal, "goal")
    if start is None:
        flat = np.flatnonzero(grid.free.ravel())
        first = int(flat[0]) if int(flat[0]) != goal[0] * grid.width + goal[1] else int(flat[1])
        start = (first // grid.width, first % grid.width)
    grid.check_cell(start, "start")
    if start == goal:
        raise RouteError(f"start {start[0]},{start[1]} is the goal")
    if int(grid.free.sum()) < 2:
        raise RouteError(f"{grid.name}: the map needs at least two free cells")
    _load_kernels()
    t0 = time.perf_counter()
    free = np.ascontiguousarray(grid.free)
    dists = closest_obstacles(grid, priorities.obstacles)
    safety = safety_reward(dists, priorities) if priorities.safety > 0 else np.zeros(free.shape)
    q = np.zeros((free.size, len(ACTIONS)))
    max_steps = config.max_steps or 4 * int(free.sum())
    reached_eps = _train(free, goal[0], goal[1], start[0], start[1], safety, float(priorities.length),
                         float(priorities.energy), config.episodes, config.alpha, config.gamma,
                         config.epsilon_start, config.epsilon_end, config.explore_every, max_steps,
                         config.seed, _DR, _DC, q)
    policy = _policy(q)
    reaches = _reaches(free, policy, goal[0], goal[1], _DR, _DC)
    path = [start]
    r, c = start
    seen = {start}
    reached = False
    while True:
        nr, nc, hit = _step(free, r, c, int(policy[r * grid.width + c]), _DR, _DC)
        if hit:
            break
        nr, nc = int(nr), int(nc)
        path.append((nr, nc))
        if (nr, nc) == goal:
            reached = True
            break
        if (nr, nc) in seen:
            break
        seen.add((nr, nc))
        r, c = nr, nc
    seconds = time.perf_counter() - t0
    length, obstacle, turns = path_metrics(path, dists)
    n_free = int((reaches >= 0).sum())
    return RouteResult(
        map_name=grid.name, goal=goal, start=start, priorities=priorities, config=config, path=path,
        reached=reached, path_length=length, obstacle_distance=obstacle, turns=turns,
        coverage=float((reaches == 1).sum()) / n_free if n_free else 0.0,
        seconds=seconds, training_success=reached_eps / config.episodes, policy=policy.reshape(free.shape),
        reaches=reaches, free=free,
    )


def draw(results: list[RouteResult], path: str, title: str = "") -> None:
    """The policy-arrow picture: obstacles, the first result's greedy action per cell, every result's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = results[0]
    h, w = first.free.shape
    fig, ax = plt.subplots(figsize=(max(4.0, w * 0.32), max(4.0, h * 0.32)))
    ax.imshow(~first.free, cmap="Greys", vmin=0, vmax=1.4, origin="upper")
    rows, cols = np.nonzero(first.free)
    acts = first.policy[rows, cols]
    u = np.array([ACTIONS[a][1] for a in acts], dtype=float)
    v = np.array([ACTIONS[a][0] for a in acts], dtype=float)
    bad = first.reaches[rows, cols] == 0
    ax.quiver(cols[~bad], rows[~bad], u[~bad], v[~bad], color="#8a8a8a", scale=1.6, scale_units="xy",
              angles="xy", width=0.004)
    if bad.any():
        ax.quiver(cols[bad], rows[bad], u[bad], v[bad], color="#d62728", scale=1.6, scale_units="xy",
                  angles="xy", width=0.004)
    for i, res in enumerate(results):
        pr = [p[0] for p in res.path]
        pc = [p[1] for p in res.path]
        p = res.priorities
        ax.plot(pc, pr, color=_PATH_COLOURS[i % len(_PATH_COLOURS)], linewidth=2.5,
                label=f"K_d={p.length:g} K_s={p.safety:g} K_t={p.energy:g}: length {res.path_length:.1f}, "
                      f"{res.turns} turns, obstacles {res.obstacle_distance:.2f}")
    ax.plot(first.start[1], first.start[0], "o", color="#1f77b4", markersize=9)
    ax.plot(first.goal[1], first.goal[0], "*", color="#ff7f0e", markersize=14)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title or first.map_name)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.01), fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_cell(text: str, what: str) -> tuple[int, int]:
    """``"ROW,COL"`` → (row, col); a clear error naming `what` otherwise."""
    parts = text.split(",")
    if len(parts) != 2:
        raise RouteError(f"{what} must be ROW,COL, got {text!r}")
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise RouteError(f"{what} must be two integers ROW,COL, got {text!r}") from None
