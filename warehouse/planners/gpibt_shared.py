"""The ``gpibt`` planner's shared-maps mode: guidance for fleets too large for one cost-to-go map per robot.

A per-robot map holds one float per cell (two with the long-stall rule's unit
distances), so n robots on a map of c cells need ``16 n c`` bytes: 11 GiB for
10,000 robots on the League of Robot Runners' 500 x 140 warehouse. In this mode
the planner keeps no map of its own. Each robot's distances to its goal are a
row of the layout's shared distance cache (`warehouse.distances.DistanceCache`,
bounded, one row per goal, shared by robots heading for the same goal and by the
world), and the traffic guidance is local: a move from ``c`` into neighbour
``v`` ranks by ``distance(v) + contra * flow[v, opposite] + wait * waits[v]``
(the traffic part of the edge weight of `warehouse.gpibt_kernels.edge_weights`
on the first step), staying by one more than the cheapest move (0 at the goal), as a cost-to-go map
ranks a cell after its cheapest neighbour: traffic changes which move is best, never makes waiting
better than the best move (a penalty on cells where robots wait that made waiting better would
feed itself into a standstill). Everything else is the
per-robot mode's: ties by the caller's noise, an occupied cell 0.5 dearer with
``occupied_last``, staying last for a stalled robot, and PIBT's
priority-inheritance search (`warehouse.pibt_kernels._pibt_core`) decides, so
a step has no vertex or swap conflict.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from warehouse.gpibt_kernels import STAY_LAST, UNREACHABLE
from warehouse.pibt_kernels import _pibt_core as pibt_search


@njit(cache=True)
def shared_step(nbrs: np.ndarray, positions: np.ndarray, table: np.ndarray, rows: np.ndarray, col: np.ndarray,
                unreach: int, flow: np.ndarray, waits: np.ndarray, contra: float, wait: float, noise: np.ndarray,
                human: np.ndarray, ranking: np.ndarray, occupied_last: bool,
                stay_last: np.ndarray) -> np.ndarray:  # pragma: no cover
    """One tick: robot i ranks its cell and its free, human-free neighbours by the distance row ``table[rows[i]]``
    (``col``: a cell's entry; `unreach`: no way to the goal) plus the traffic on the step (module docstring),
    then PIBT in `ranking` order."""
    n = positions.shape[0]
    at = np.full(nbrs.shape[0], -1, np.int64)
    for i in range(n):
        at[positions[i]] = i
    order = np.full((n, 5), -1, np.int64)
    count = np.zeros(n, np.int64)
    keys = np.empty(5)
    base = np.empty(5)
    cells = np.empty(5, np.int64)
    for i in range(n):
        c = positions[i]
        row = table[rows[i]]
        m = 0
        best = UNREACHABLE
        for d in range(4):  # the moves: distance from the cell entered plus the traffic on the step
            v = nbrs[c, d]
            if v < 0 or human[v]:
                continue
            raw = row[col[v]]
            b = UNREACHABLE if raw == unreach else float(raw) + contra * flow[v, d ^ 1] + wait * waits[v]
            base[m] = b
            cells[m] = d
            best = min(best, b)
            m += 1
        raw = row[col[c]]
        # Staying: 0 at the goal, else one more than the best move, as a cost-to-go map ranks a cell after
        # its cheapest neighbour (traffic changes which move is best, never makes waiting better than it).
        stay = 0.0 if raw == 0 else (best + 1.0 if best < UNREACHABLE else UNREACHABLE)
        base[m] = stay
        cells[m] = 4
        m += 1
        for j0 in range(m):
            d = cells[j0]
            v = c if d == 4 else nbrs[c, d]
            key = base[j0] + noise[i, d]
            if v == c and stay_last[i]:
                key += STAY_LAST
            if occupied_last and v != c and at[v] >= 0:
                key += 0.5
            j = j0
            while j > 0 and keys[j - 1] > key:
                keys[j] = keys[j - 1]
                order[i, j] = order[i, j - 1]
                j -= 1
            keys[j] = key
            order[i, j] = v
        count[i] = m
    return pibt_search(positions, at, order, count, ranking)
