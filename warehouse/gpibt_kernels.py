"""Guided PIBT compiled: the numba kernels of the ``gpibt`` planner (`warehouse.planners.gpibt`).

The planner is PIBT (Okumura et al. 2022) whose move preferences follow a
per-robot cost-to-go map that spreads traffic, after the guidance of the
League of Robot Runners winners (traffic-flow costs, Chen et al. 2024) and
the congestion-aware costs of POGEMA's Follower:

* **Traffic** (`decay_flow`): every directed edge keeps an exponentially
  decayed count of the robots that crossed it; every cell keeps one of the
  robots that waited on it.
* **Guidance costs** (`edge_weights`): moving from u to its neighbour v in
  direction d costs ``1 + contra * flow[v, opposite d] + wait * waits[v]``:
  an edge is expensive when robots recently went the other way along it
  (head-on traffic) or when robots stand still at its end (a queue).
* **Cost-to-go maps** (`cost_rows`): per robot, a reverse Dijkstra from its
  goal over those weights; a robot's map is computed when its goal changes
  and refreshed, oldest first, as many per tick as the planner allows. Every
  map is a potential with a strictly cheaper neighbour at every reachable
  cell but the goal, so PIBT's reachability argument still holds per map.
* **Preferences and search** (`plan_step`): each robot ranks its cell and
  its free neighbours by its map (ties by noise drawn by the caller, a cell
  another robot stands on after a free one at the same cost when
  ``occupied_last``; a robot stalled too long ranks staying last), then PIBT's priority-inheritance search runs in
  priority order, written as a loop over an explicit stack (numba compiles
  no recursion cheaply).

Directions are the layout's action order (0 up, 1 down, 2 left, 3 right), so
the opposite of ``d`` is ``d ^ 1``. `NUMBA_DISABLE_JIT=1` runs the same
kernels as plain Python.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from warehouse.pibt_kernels import _pibt_core as pibt_search  # the one PIBT search: plain PIBT's

UNREACHABLE = 1e18
"""Cost-to-go of a cell from which the goal cannot be reached."""
STAY_LAST = 1e15
"""Added to a stalled robot's own cell: after every reachable neighbour, before unreachable ones."""


@njit(cache=True)
def neighbour_table(free: np.ndarray, height: int, width: int) -> np.ndarray:  # pragma: no cover
    """Per flat cell, the free cell one step in each direction (0 up, 1 down, 2 left, 3 right) or -1."""
    n = height * width
    nbrs = np.full((n, 4), -1, np.int64)
    for c in range(n):
        if not free[c]:
            continue
        r, k = c // width, c % width
        if r > 0 and free[c - width]:
            nbrs[c, 0] = c - width
        if r < height - 1 and free[c + width]:
            nbrs[c, 1] = c + width
        if k > 0 and free[c - 1]:
            nbrs[c, 2] = c - 1
        if k < width - 1 and free[c + 1]:
            nbrs[c, 3] = c + 1
    return nbrs


@njit(cache=True)
def edge_weights(nbrs: np.ndarray, flow: np.ndarray, waits: np.ndarray, contra: float,
                 wait: float) -> np.ndarray:  # pragma: no cover
    """Guidance cost of each directed edge (u, d): 1 + contra * flow[v, d ^ 1] + wait * waits[v], v = nbrs[u, d]."""
    n = nbrs.shape[0]
    w = np.full((n, 4), UNREACHABLE)
    for u in range(n):
        for d in range(4):
            v = nbrs[u, d]
            if v >= 0:
                w[u, d] = 1.0 + contra * flow[v, d ^ 1] + wait * waits[v]
    return w


@njit(cache=True)
def _push(heap_key: np.ndarray, heap_cell: np.ndarray, size: int, key: float, cell: int) -> int:  # pragma: no cover
    i = size
    heap_key[i], heap_cell[i] = key, cell
    while i > 0:
        p = (i - 1) // 2
        if heap_key[p] <= heap_key[i]:
            break
        heap_key[p], heap_key[i] = heap_key[i], heap_key[p]
        heap_cell[p], heap_cell[i] = heap_cell[i], heap_cell[p]
        i = p
    return size + 1


@njit(cache=True)
def _pop(heap_key: np.ndarray, heap_cell: np.ndarray, size: int) -> int:  # pragma: no cover
    size -= 1
    heap_key[0], heap_cell[0] = heap_key[size], heap_cell[size]
    i = 0
    while True:
        a, b, m = 2 * i + 1, 2 * i + 2, i
        if a < size and heap_key[a] < heap_key[m]:
            m = a
        if b < size and heap_key[b] < heap_key[m]:
            m = b
        if m == i:
            break
        heap_key[m], heap_key[i] = heap_key[i], heap_key[m]
        heap_cell[m], heap_cell[i] = heap_cell[i], heap_cell[m]
        i = m
    return size


@njit(cache=True)
def cost_rows(nbrs: np.ndarray, weights: np.ndarray, goals: np.ndarray, rows: np.ndarray,
              table: np.ndarray) -> None:  # pragma: no cover
    """For each k, ``table[rows[k]]`` := cost-to-go to ``goals[k]`` over `weights` (reverse Dijkstra)."""
    n = nbrs.shape[0]
    cap = 4 * n + 1
    heap_key = np.empty(cap)
    heap_cell = np.empty(cap, np.int64)
    done = np.zeros(n, np.bool_)
    for k in range(goals.shape[0]):
        out = table[rows[k]]
        out[:] = UNREACHABLE
        done[:] = False
        g = goals[k]
        out[g] = 0.0
        size = _push(heap_key, heap_cell, 0, 0.0, g)
        while size > 0:
            key, v = heap_key[0], heap_cell[0]
            size = _pop(heap_key, heap_cell, size)
            if done[v]:
                continue
            done[v] = True
            for d in range(4):
                u = nbrs[v, d]  # u steps to v in direction d ^ 1
                if u < 0 or done[u]:
                    continue
                cand = key + weights[u, d ^ 1]
                if cand < out[u]:
                    out[u] = cand
                    size = _push(heap_key, heap_cell, size, cand, u)


@njit(cache=True)
def decay_flow(nbrs: np.ndarray, flow: np.ndarray, waits: np.ndarray, positions: np.ndarray, nxt: np.ndarray,
               goals: np.ndarray, decay: float) -> None:  # pragma: no cover
    """Age the traffic counts by `decay` and add this tick's moves (edges) and busy robots' waits (cells)."""
    flow *= decay
    waits *= decay
    for i in range(positions.shape[0]):
        p, q = positions[i], nxt[i]
        if p == q:
            if goals[i] != p:
                waits[p] += 1.0
            continue
        for d in range(4):
            if nbrs[p, d] == q:
                flow[p, d] += 1.0
                break


@njit(cache=True)
def _preferences(nbrs: np.ndarray, positions: np.ndarray, table: np.ndarray, noise: np.ndarray,
                 human: np.ndarray, at: np.ndarray, occupied_last: bool, stay_last: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Per robot its candidates (own cell and free, human-free neighbours) from cheapest to dearest; a robot
    with `stay_last` set ranks its own cell after every move (a stalled robot steps aside rather than wait)."""
    n = positions.shape[0]
    order = np.full((n, 5), -1, np.int64)
    count = np.zeros(n, np.int64)
    keys = np.empty(5)
    for i in range(n):
        c = positions[i]
        row = table[i]
        m = 0
        for d in range(5):
            v = c if d == 4 else nbrs[c, d]
            if v < 0 or (v != c and human[v]):
                continue
            key = row[v] + noise[i, d]
            if v == c and stay_last[i]:
                key += STAY_LAST
            if occupied_last and v != c and at[v] >= 0:
                key += 0.5
            j = m
            while j > 0 and keys[j - 1] > key:
                keys[j] = keys[j - 1]
                order[i, j] = order[i, j - 1]
                j -= 1
            keys[j] = key
            order[i, j] = v
            m += 1
        count[i] = m
    return order, count


@njit(cache=True)
def plan_step(nbrs: np.ndarray, positions: np.ndarray, table: np.ndarray, noise: np.ndarray, human: np.ndarray,
              ranking: np.ndarray, occupied_last: bool, stay_last: np.ndarray) -> np.ndarray:  # pragma: no cover
    """One tick: preferences by each robot's cost-to-go row (``table[i]``), then PIBT in `ranking` order."""
    at = np.full(nbrs.shape[0], -1, np.int64)
    for i in range(positions.shape[0]):
        at[positions[i]] = i
    order, count = _preferences(nbrs, positions, table, noise, human, at, occupied_last, stay_last)
    return pibt_search(positions, at, order, count, ranking)


# --------------------------------------------------------------------------- PIBT with swap (LaCAM3)
#
# Plain PIBT cannot pass two robots that face each other in a corridor: the higher one pushes the
# lower one back, step after step, until a side cell appears, and in a dead end it never does. The
# swap rule of LaCAM3 (Okumura 2023, `PIBT::is_swap_required_and_possible`) detects that case with
# the robots' shortest distances and, when a swap is both needed and possible (a cell of degree 3 or
# more lies ahead on the puller's side), reverses the robot's preference order and pulls the other
# robot into its cell after it: the two rotate through the junction instead of pushing each other
# back. Distances here are unit shortest distances (``dist[i]``: robot i's to its goal), not the
# guidance costs, since the rule reasons about who must give way in a corridor.


@njit(cache=True)
def _blocked_for_pull(nbrs: np.ndarray, at: np.ndarray, goals: np.ndarray, u: int,
                      came_from: int) -> bool:  # pragma: no cover
    """Whether cell `u` is no place to pull into: the cell just left, or a dead end (one neighbour) whose
    robot stands on its goal (it need not move, so it cannot make room)."""
    if u == came_from:
        return True
    degree = 0
    for d in range(4):
        if nbrs[u, d] >= 0:
            degree += 1
    r = at[u]
    return degree == 1 and r >= 0 and goals[r] == u


@njit(cache=True)
def _walk_open(nbrs: np.ndarray, at: np.ndarray, goals: np.ndarray, v_pusher: int, v_puller: int
               ) -> tuple[int, int]:  # pragma: no cover
    """One step of the corridor walk: (cells other than `v_pusher` that the puller at `v_puller` could go to,
    the last of them or -1)."""
    n, last = 0, -1
    for d in range(4):
        u = nbrs[v_puller, d]
        if u < 0 or _blocked_for_pull(nbrs, at, goals, u, v_pusher):
            continue
        n += 1
        last = u
    return n, last


@njit(cache=True)
def _swap_required(nbrs: np.ndarray, at: np.ndarray, goals: np.ndarray, dist: np.ndarray, pusher: int,
                   puller: int, v_pusher: int, v_puller: int) -> bool:  # pragma: no cover
    """LaCAM3's ``is_swap_required``: walking on through the corridor the pusher wants to enter, is there
    no side cell to let the puller by, while both robots want to pass each other?"""
    dp = dist[pusher]
    steps = 0
    while dp[v_puller] < dp[v_pusher] and steps < nbrs.shape[0]:
        steps += 1
        n, last = _walk_open(nbrs, at, goals, v_pusher, v_puller)
        if n >= 2:
            return False  # a side cell: the puller can step aside, no swap needed
        if n <= 0:
            break
        v_pusher, v_puller = v_puller, last
    dq = dist[puller]
    return bool(dq[v_pusher] < dq[v_puller] and (dp[v_pusher] == 0 or dp[v_puller] < dp[v_pusher]))


@njit(cache=True)
def _swap_possible(nbrs: np.ndarray, at: np.ndarray, goals: np.ndarray, v_pusher: int,
                   v_puller: int) -> bool:  # pragma: no cover
    """LaCAM3's ``is_swap_possible``: pulling back from `v_puller`, away from `v_pusher`, is there a cell
    with two ways on (room to rotate) before a dead end?"""
    origin = v_pusher
    steps = 0
    while v_puller != origin and steps < nbrs.shape[0]:
        steps += 1
        n, last = _walk_open(nbrs, at, goals, v_pusher, v_puller)
        if n >= 2:
            return True
        if n <= 0:
            return False
        v_pusher, v_puller = v_puller, last
    return False


@njit(cache=True)
def _swap_partner(nbrs: np.ndarray, positions: np.ndarray, at: np.ndarray, goals: np.ndarray, dist: np.ndarray,
                  nxt: np.ndarray, i: int, best: int) -> int:  # pragma: no cover
    """LaCAM3's ``is_swap_required_and_possible`` for robot `i` whose first choice is `best`: the robot to
    swap with (the one on `best`, or for a clearing move one next to `i`), or -1."""
    here = positions[i]
    j = at[best]
    if (j >= 0 and j != i and nxt[j] < 0 and _swap_required(nbrs, at, goals, dist, i, j, here, best)
            and _swap_possible(nbrs, at, goals, best, here)):
        return int(j)
    if best != here:
        for d in range(4):
            u = nbrs[here, d]
            if u < 0:
                continue
            k = at[u]
            if (k >= 0 and best != positions[k] and _swap_required(nbrs, at, goals, dist, k, i, here, best)
                    and _swap_possible(nbrs, at, goals, best, here)):
                return int(k)
    return -1


@njit(cache=True)
def pibt_swap_search(positions: np.ndarray, at: np.ndarray, order: np.ndarray, count: np.ndarray,
                     ranking: np.ndarray, nbrs: np.ndarray, goals: np.ndarray,
                     dist: np.ndarray) -> np.ndarray:  # pragma: no cover
    """PIBT's priority-inheritance search (`warehouse.pibt_kernels._pibt_core`) with LaCAM3's swap rule.

    When robot i starts deciding, `_swap_partner` looks for a robot it must swap with; if there is one,
    i's candidate order is reversed, and when i then takes its first (reversed) candidate and its own
    cell is still free, the partner (if undecided) is pulled into i's cell. A robot never enters the cell
    of a robot that is leaving for its own cell (no swap conflict), nor a reserved cell (no vertex
    conflict); every move is to a neighbour or the own cell, as the candidate lists are."""
    n = positions.shape[0]
    nxt = np.full(n, -1, np.int64)
    reserved = np.full(at.shape[0], -1, np.int64)
    robot = np.empty(n, np.int64)
    cursor = np.empty(n, np.int64)
    partner = np.full(n, -1, np.int64)
    cand = order.copy()
    for r in range(n):
        root = ranking[r]
        if nxt[root] >= 0:
            continue
        robot[0], cursor[0] = root, -1
        depth = 1
        returning, ok = False, False
        while depth > 0:
            top = depth - 1
            i = robot[top]
            if cursor[top] < 0:  # first visit: the swap rule decides the order
                cursor[top] = 0
                m = count[i]
                if m > 0:
                    j = _swap_partner(nbrs, positions, at, goals, dist, nxt, i, cand[i, 0])
                    partner[i] = j
                    if j >= 0:
                        for a in range(m // 2):
                            cand[i, a], cand[i, m - 1 - a] = cand[i, m - 1 - a], cand[i, a]
            if returning:
                returning = False
                if ok:
                    _pull(positions, reserved, nxt, partner, i, cursor[top])
                    depth -= 1
                    returning = True
                    continue
            pushed, found = False, False
            while cursor[top] < count[i]:
                v = cand[i, cursor[top]]
                cursor[top] += 1
                if reserved[v] >= 0:
                    continue
                k = at[v]
                if k >= 0 and k != i and nxt[k] == positions[i]:
                    continue  # k is coming to i's cell: no swap conflict
                nxt[i] = v
                reserved[v] = i
                if k >= 0 and k != i and nxt[k] < 0:
                    robot[depth], cursor[depth] = k, -1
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
            if found:
                _pull(positions, reserved, nxt, partner, i, cursor[top])
            else:
                nxt[i] = positions[i]
                reserved[positions[i]] = i
    return nxt


@njit(cache=True)
def _pull(positions: np.ndarray, reserved: np.ndarray, nxt: np.ndarray, partner: np.ndarray, i: int,
          taken: int) -> None:  # pragma: no cover
    """The swap operation: robot i took its first candidate (`taken` == 1) with a partner set; if the
    partner has not decided and i's cell is free, the partner moves into it."""
    j = partner[i]
    if taken != 1 or j < 0 or nxt[j] >= 0 or reserved[positions[i]] >= 0:
        return
    nxt[j] = positions[i]
    reserved[positions[i]] = j


@njit(cache=True)
def plan_step_swap(nbrs: np.ndarray, positions: np.ndarray, table: np.ndarray, noise: np.ndarray,
                   human: np.ndarray, ranking: np.ndarray, occupied_last: bool, stay_last: np.ndarray,
                   goals: np.ndarray, dist: np.ndarray) -> np.ndarray:  # pragma: no cover
    """`plan_step` with the swap rule (`pibt_swap_search`); ``dist[i]``: robot i's unit distances to its goal."""
    at = np.full(nbrs.shape[0], -1, np.int64)
    for i in range(positions.shape[0]):
        at[positions[i]] = i
    order, count = _preferences(nbrs, positions, table, noise, human, at, occupied_last, stay_last)
    return pibt_swap_search(positions, at, order, count, ranking, nbrs, goals, dist)
