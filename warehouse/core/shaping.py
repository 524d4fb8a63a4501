"""Priority shaping of the warehouse's rewards (thesis 3.1, eqs. 3.1–3.3, on four-connected moves).

With priorities set (`warehouse.route.Priorities`), every robot that acted on a tick and did not crash
earns, on top of eqs. 3.20–3.22 and the wait's cost:

* **path length** (eq. 3.1): ``-K_d`` for a move (every move is one cell long); a wait moves nothing
  and costs nothing here;
* **energy** (eq. 3.3): ``-(K_t / pi) * angle``, the turn between the robot's previous move and this
  one: 90 degrees (``-K_t / 2``) or 180 degrees (``-K_t``); a wait keeps the heading, and the first
  move of an episode turns by 0;
* **safety** (eq. 3.2): ``-K_s * sum_i w_i (MinDist - d_i)`` over the N obstacles closest to the cell
  the robot is in after the tick (moves and waits alike) that are nearer than MinDist (Euclidean
  distance between cell centres). Static obstacles (weight 1) are the stage's shelves and, from
  stage 2, the walls around the map (the ring of cells just outside it: leaving the map is a crash);
  their distances are precomputed per cell (`Shaping.static_near`). Humans are dynamic obstacles of
  weight `Shaping.human_weight`.

A crash earns its −K only (eq. 3.4). Priorities off (`Shaping.on` False) leaves the rewards exactly
as the world's rules made them: `priority_costs` returns before reading anything.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from warehouse.core.arrays import N_MOVES
from warehouse.core.jit import inlined


class Shaping(NamedTuple):
    """The shaping's weights and its precomputed static distances (read only in the kernels)."""

    on: bool
    length: float
    """K_d per move."""
    energy: float
    """K_t: cost of a half turn."""
    safety: float
    """K_s."""
    min_dist: float
    human_weight: float
    static_near: np.ndarray
    """(cells, N) float64: per cell the distances of its N closest static obstacles nearer than
    MinDist, ascending, inf after the last ((1, 1) when off)."""
    rows: np.ndarray
    """(cells,) int64: each cell's row ((1,) when off)."""
    cols: np.ndarray
    """(cells,) int64: each cell's column ((1,) when off)."""


def no_shaping() -> Shaping:
    """Priorities off: today's rewards."""
    return Shaping(False, 0.0, 0.0, 0.0, 1.0, 1.0, np.full((1, 1), np.inf), np.zeros(1, np.int64),
                   np.zeros(1, np.int64))


def static_distances(blocked: np.ndarray, walls: bool, n: int, min_dist: float) -> np.ndarray:
    """(H*W, n) distances from every cell to its n closest static obstacles nearer than `min_dist`.

    `blocked` (H, W) bool marks the shelves; `walls` adds the ring of cells just outside the map.
    Only obstacles within `min_dist` count, so only a square of that half-width around a cell is
    searched. Ascending per row, inf after the last obstacle found.
    """
    h, w = blocked.shape
    reach = int(math.ceil(min_dist))
    pad = np.zeros((h + 2 * reach, w + 2 * reach), np.bool_)
    pad[reach:reach + h, reach:reach + w] = blocked
    if walls:
        pad[reach - 1, reach - 1:reach + w + 1] = True
        pad[reach + h, reach - 1:reach + w + 1] = True
        pad[reach - 1:reach + h + 1, reach - 1] = True
        pad[reach - 1:reach + h + 1, reach + w] = True
    offsets = [(dr, dc, math.hypot(dr, dc)) for dr in range(-reach, reach + 1) for dc in range(-reach, reach + 1)]
    offsets = sorted((o for o in offsets if 0 < o[2] < min_dist), key=lambda o: o[2])
    out = np.full((h * w, n), np.inf)
    for dr, dc, d in offsets:
        hit = pad[reach + dr:reach + dr + h, reach + dc:reach + dc + w].reshape(-1)
        cells = np.flatnonzero(hit)
        if cells.size == 0:
            continue
        filled = np.isfinite(out[cells]).sum(axis=1)
        room = filled < n
        out[cells[room], filled[room]] = d
    return out


def new_shaping(height: int, width: int, blocked: np.ndarray, walls: bool, *, length: float, energy: float,
                safety: float, min_dist: float, obstacles: int, human_weight: float) -> Shaping:
    """The `Shaping` of one stage: `blocked` (cells,) its shelves, `walls` whether the map's edge is one."""
    near = (static_distances(np.asarray(blocked, np.bool_).reshape(height, width), walls, obstacles, min_dist)
            if safety > 0 else np.full((height * width, 1), np.inf))
    rows, cols = np.divmod(np.arange(height * width, dtype=np.int64), width)
    return Shaping(True, float(length), float(energy), float(safety), float(min_dist), float(human_weight),
                   np.ascontiguousarray(near), rows.astype(np.int64), cols.astype(np.int64))


@inlined
def _turn_cost(energy: float, heading: int, a: int) -> float:
    """eq. 3.3 for four-connected moves 0-3 (up, down, left, right): 0, 90 or 180 degrees."""
    if heading < 0 or heading == a:
        return 0.0
    if heading // 2 == a // 2:  # up/down or left/right: a half turn
        return energy
    return energy * 0.5


@inlined
def safety_cost(sh: Shaping, cell: int, humans: np.ndarray) -> float:
    """eq. 3.2 at `cell`: K_s times the weighted gaps of its N closest obstacles nearer than MinDist.

    The N closest are the merge of the cell's static list (ascending) and the humans nearer than
    MinDist, taken in order of distance (a human before a static obstacle at the same distance;
    humans at the same distance in index order), without scratch space.
    """
    near = sh.static_near
    n = near.shape[1]
    md = sh.min_dist
    r0 = sh.rows[cell]
    c0 = sh.cols[cell]
    total = 0.0
    si = 0
    last_d = -1.0
    last_h = -1
    for _ in range(n):
        # the next human in (distance, index) order after (last_d, last_h)
        best_d = np.inf
        best_h = -1
        for h in range(humans.size):
            hc = humans[h]
            d = math.sqrt(float((sh.rows[hc] - r0) ** 2 + (sh.cols[hc] - c0) ** 2))
            if d >= md:
                continue
            if d < last_d or (d == last_d and h <= last_h):
                continue
            if d < best_d:
                best_d = d
                best_h = h
        ds = near[cell, si] if si < n else np.inf
        if best_h >= 0 and best_d <= ds:
            total += sh.human_weight * (md - best_d)
            last_d = best_d
            last_h = best_h
        elif ds < md:
            total += md - ds
            si += 1
        else:
            break
    return sh.safety * total


@inlined
def priority_costs(sh: Shaping, was_live: np.ndarray, actions: np.ndarray, crashed: np.ndarray,
                   prev_pos: np.ndarray, pos: np.ndarray, humans: np.ndarray, heading: np.ndarray,
                   rewards: np.ndarray) -> None:
    """After the tick's rewards: subtract each acting, uncrashed robot's length, energy and safety costs
    (module docstring), and update its heading. `prev_pos[i]`: robot i's cell before the tick (a move
    that left the robot in place, stage 1's bump into the map's edge, is no move)."""
    if not sh.on:
        return
    for i in range(actions.size):
        if not was_live[i] or crashed[i]:
            continue
        a = actions[i]
        cost = 0.0
        if a < N_MOVES and pos[i] != prev_pos[i]:
            cost += sh.length
            if sh.energy > 0.0:
                cost += _turn_cost(sh.energy, heading[i], a)
            heading[i] = a
        if sh.safety > 0.0:
            cost += safety_cost(sh, pos[i], humans)
        rewards[i] -= cost


@njit(cache=True)
def safety_map(sh: Shaping, free: np.ndarray, humans: np.ndarray, out: np.ndarray) -> None:
    """`safety_cost` of every free cell with the humans on `humans` (entry point; `out` (cells,) float64,
    0 on the cells that are not `free`): the served planners' safety costs per cell (`warehouse.planners`)."""
    for c in range(out.size):
        out[c] = safety_cost(sh, c, humans) if free[c] else 0.0
