"""Greedy-play rules (evaluation only, never in training): `break_loop`, `break_wait`,
`hold_back_action`, `give_way_action` and their helpers (`near_breaker`, `wanted_cell`,
`mark_route`, `escape_route`, ...). `warehouse.rules.GreedyRules` holds their thresholds.
"""

from __future__ import annotations

import numpy as np

from warehouse.core.arrays import N_MOVES
from warehouse.core.jit import hot


@hot
def near_breaker(nbrs: np.ndarray, pos: np.ndarray, active: np.ndarray, broke: np.ndarray, i: int) -> bool:
    """Whether a robot of higher priority (lower index) than i, within two steps of robot i, has had
    its wait replaced on this tick: then robot i keeps its wait (`break_wait` is not applied), so that
    of two robots waiting on each other one gives way and the other does not copy it."""
    cell = pos[i]
    for j in range(i):  # noqa: SIM110 - a loop, not any() over a generator: compiled without NRT
        if broke[j] and active[j] and within_two_moves(nbrs, cell, pos[j]):
            return True
    return False


@hot
def within_two_moves(nbrs: np.ndarray, cell: int, other: int) -> bool:
    """Whether `other` is a neighbour of `cell` or a neighbour of one of its neighbours."""
    for a in range(N_MOVES):
        c = nbrs[cell, a]
        if c < 0:
            continue
        if c == other:
            return True
        for b in range(N_MOVES):
            if nbrs[c, b] == other:
                return True
    return False


@hot
def break_wait(nbrs: np.ndarray, tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int, cell: int,
               action: int, waited: int, w: int, dist: np.ndarray, dest: int) -> int:
    """The wait-breaking rule of greedy play: if `action` is the wait (the column leading to `cell`
    itself) and robot i has already waited `w` or more ticks in a row, its allowed move (mask 1) with
    the highest Q-value; among equal values the one nearest (shortest path) its destination `dest`,
    then the lower action index. No allowed move (every neighbour contested, a shelf or off the
    grid): the wait. Else `action`. The allowed moves enter no contested cell (the dynamic mask), so
    the rule adds no collision the greedy policy could not make."""
    found = action
    if waited >= w and action < nbrs.shape[1] and nbrs[cell, action] == cell:
        best_q = -np.inf
        best_dist = 0
        far = dist.shape[1] + 1
        for a in range(masks.shape[1]):
            c = nbrs[cell, a]
            if not masks[i, a] or c < 0 or c == cell:
                continue
            d = dist[dest, c] if dist[dest, c] >= 0 else far
            q = float(tables[tab, row, a])
            if found == action or q > best_q or (q == best_q and d < best_dist):
                best_q = q
                best_dist = d
                found = a
    return found


@hot
def hold_back_action(nbrs: np.ndarray, masks: np.ndarray, i: int, cell: int, action: int, waited: int, h: int,
                     dist: np.ndarray, dest: int) -> int:
    """The hold-back rule of greedy play: if `action` is a move of robot i into a cell no nearer (shortest
    path) its destination `dest` than `cell`, the wait is open to it (mask 1: with the dynamic mask,
    some neighbour is contested) and it has waited fewer than `h` ticks in a row: the wait. Else
    `action`. When greedy play's best move is contested (masked), its next-best Q-value often leads
    away, round a block or into a dead end the no-reversal rule then carries it to the end of; waiting
    lets the contested cell clear. A wait enters no cell, so the rule adds no collision."""
    found = action
    if masks.shape[1] > N_MOVES and action < N_MOVES and waited < h and masks[i, N_MOVES]:
        nxt = nbrs[cell, action]
        here = dist[dest, cell]
        if nxt >= 0 and here >= 0 and (dist[dest, nxt] < 0 or dist[dest, nxt] >= here):
            found = N_MOVES
    return found


GIVE_WAY_RADIUS = 24
"""`give_way_action`: the farthest (in moves) a robot looks for a cell off the other robot's route."""


@hot
def wanted_cell(nbrs: np.ndarray, blocked: np.ndarray, dist: np.ndarray, dest: int, cell: int) -> int:
    """The neighbour of `cell` (on the grid, not a shelf) nearest `dest` by shortest path, the lower
    action index on ties; -1 when no neighbour reaches `dest`."""
    best = -1
    best_d = 0
    for a in range(N_MOVES):
        c = nbrs[cell, a]
        if c < 0 or blocked[c]:
            continue
        d = dist[dest, c]
        if d >= 0 and (best < 0 or d < best_d):
            best = c
            best_d = d
    return best


@hot
def mark_route(nbrs: np.ndarray, blocked: np.ndarray, dist: np.ndarray, dest: int, cell: int, mark: np.ndarray,
               stamp: int) -> None:
    """Write `stamp` into `mark` on `cell` and on every cell of its shortest route to `dest` (each step the
    `wanted_cell`)."""
    c = cell
    mark[c] = stamp
    for _ in range(mark.size):
        if dist[dest, c] <= 0:
            break
        c = wanted_cell(nbrs, blocked, dist, dest, c)
        if c < 0:
            break
        mark[c] = stamp


@hot
def escape_route(nbrs: np.ndarray, blocked: np.ndarray, occ: np.ndarray, pos: np.ndarray, y: int, p: int,
                 pusher: int, cells: np.ndarray, stamp: np.ndarray, radius: int) -> tuple[int, int]:
    """(first cell, moves) of the shortest way for robot y to a free cell off robot p's route (the cells
    `cells[0]` marks with `stamp[0]`), at most `radius` moves away, not through p's cell nor through
    the cell of robot `pusher` (the one that asked y to give way; -1: none); through other robots'
    cells it may go (they are asked to give way in turn). (-1, 0) when there is none. Breadth-first,
    neighbours in action order."""
    mark, seen, queue, parent, depth = cells[0], cells[1], cells[2], cells[3], cells[4]
    stamp[1] += 1
    s = stamp[1]
    start = pos[y]
    seen[start] = s
    seen[pos[p]] = s
    if pusher >= 0:
        seen[pos[pusher]] = s
    head = 0
    tail = 1
    queue[0] = start
    depth[start] = 0
    parent[start] = -1
    found = -1
    while head < tail and found < 0:
        c = queue[head]
        head += 1
        if depth[c] >= radius:
            continue
        for a in range(N_MOVES):
            nxt = nbrs[c, a]
            if nxt < 0 or blocked[nxt] or seen[nxt] == s:
                continue
            seen[nxt] = s
            parent[nxt] = c
            depth[nxt] = depth[c] + 1
            if mark[nxt] != stamp[0] and occ[nxt] == 0:
                found = nxt
                break
            queue[tail] = nxt
            tail += 1
    if found < 0:
        return -1, 0
    moves = depth[found]
    c = found
    while parent[c] != start:
        c = parent[c]
    return c, moves


@hot
def stop_giving_way(y: int, yield_to: np.ndarray, yielders: np.ndarray, waited: np.ndarray) -> None:
    p = yield_to[y]
    if p >= 0:
        yielders[p] -= 1
    yield_to[y] = -1
    waited[y] = 0


@hot
def start_giving_way(y: int, p: int, pusher: int, moves: int, g: int, yield_to: np.ndarray, yielders: np.ndarray,
                     gw_ticks: np.ndarray, gw_cap: np.ndarray, gw_from: np.ndarray, gave_way: np.ndarray) -> None:
    yield_to[y] = p
    gw_from[y] = pusher
    yielders[p] += 1
    gw_ticks[y] = 0
    gw_cap[y] = 4 * max(moves, 1) + 2 * g
    gave_way[0] += 1


@hot
def free_now(nbrs: np.ndarray, occ: np.ndarray, pos: np.ndarray, active: np.ndarray, actions: np.ndarray, cell: int,
             i: int) -> bool:
    """Whether robot i may enter `cell` on this tick without a collision: nobody stands on it and no
    robot of higher priority (lower index: those have chosen this tick's action already) moves into it.
    Robots of lower priority will not (the cell is next to robot i, so contested for them)."""
    if occ[cell]:
        return False
    for j in range(i):  # noqa: SIM110 - a loop, not any() over a generator: compiled without NRT
        if active[j] and actions[j] >= 0 and nbrs[pos[j], actions[j]] == cell:
            return False
    return True


@hot
def yielder_action(nbrs: np.ndarray, blocked: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, pos: np.ndarray,
                   active: np.ndarray, leg: np.ndarray, legs: np.ndarray, waited: np.ndarray, dist: np.ndarray,
                   actions: np.ndarray, yield_to: np.ndarray, yielders: np.ndarray, gw_ticks: np.ndarray,
                   gw_cap: np.ndarray, gw_from: np.ndarray, gave_way: np.ndarray, cells: np.ndarray, stamp: np.ndarray,
                   i: int) -> int:
    """`give_way_action` for robot i while it gives way to robot ``yield_to[i]``."""
    p = yield_to[i]
    gw_ticks[i] += 1
    if not active[p] or gw_ticks[i] > gw_cap[i]:
        stop_giving_way(i, yield_to, yielders, waited)
        return -1
    stamp[0] += 1
    mark_route(nbrs, blocked, dist, legs[p, leg[p]], pos[p], cells[0], stamp[0])
    cell = pos[i]
    if cells[0, cell] != stamp[0]:
        w = wanted_cell(nbrs, blocked, dist, legs[i, leg[i]], cell)
        if w >= 0 and cells[0, w] == stamp[0]:
            return N_MOVES
        stop_giving_way(i, yield_to, yielders, waited)
        return -1
    step, _ = escape_route(nbrs, blocked, occ, pos, i, p, gw_from[i], cells, stamp, GIVE_WAY_RADIUS)
    if step < 0:
        stop_giving_way(i, yield_to, yielders, waited)
        return -1
    if occ[step]:
        k = robot_at[step]
        if k >= 0 and k != p and active[k] and yield_to[k] < 0 and yielders[k] == 0:
            start_giving_way(k, p, i, 0, 0, yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way)
            gw_cap[k] = gw_cap[i]
        return N_MOVES
    if not free_now(nbrs, occ, pos, active, actions, step, i):
        return N_MOVES
    for a in range(N_MOVES):
        if nbrs[cell, a] == step:
            return a
    return N_MOVES


@hot
def give_way_action(nbrs: np.ndarray, blocked: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, pos: np.ndarray,
                    active: np.ndarray, leg: np.ndarray, legs: np.ndarray, waited: np.ndarray, dist: np.ndarray,
                    actions: np.ndarray, yield_to: np.ndarray, yielders: np.ndarray, gw_ticks: np.ndarray,
                    gw_cap: np.ndarray, gw_from: np.ndarray, gave_way: np.ndarray, cells: np.ndarray,
                    stamp: np.ndarray, i: int, g: int) -> int:
    """The give-way rule of greedy play for robot i: the action it must take, or -1 (greedy play as usual).

    * **Meeting.** Robot i has waited `g` ticks in a row (checked again every `g` ticks), the next
      cell of its shortest route (`wanted_cell`) holds robot j, and j's next cell is i's: they face
      each other. Each may give way if it has a free cell off the other's shortest route within
      `GIVE_WAY_RADIUS` moves (`escape_route`); if both may, the lower priority (higher index) does.
      Neither: -1 (wait breaking, as before).
    * **Giving way.** The robot giving way (the yielder) walks, one move a tick, towards the nearest
      such cell (reversals allowed), waiting when the next cell is held or contested (a robot of
      higher priority next to it: the dynamic mask's rule, so nobody collides); a robot on that next
      cell gives way to the same robot in turn (inheritance). Once off the other's route it waits
      while its own next cell is on that route, then plays greedily again. It stops giving way, too,
      when the other robot leaves the floor or after ``4 x moves + 2g`` ticks (moves: the way aside
      when it began).
    * **Passing.** A robot some other robot gives way to takes the move to its `wanted_cell` when no
      robot stands there or moves there first (`free_now`: its mask is not asked, since the robots
      giving way to it make the cells beside them look contested); it waits while a robot giving way
      to it (or a human) is still on that cell; a robot that is not giving way there is met as above.
    """
    if yield_to[i] >= 0:
        return yielder_action(nbrs, blocked, occ, robot_at, pos, active, leg, legs, waited, dist, actions,
                              yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way, cells, stamp, i)
    w = wanted_cell(nbrs, blocked, dist, legs[i, leg[i]], pos[i])
    if w < 0:
        return -1
    j = robot_at[w]
    if yielders[i] > 0:
        if free_now(nbrs, occ, pos, active, actions, w, i):
            for a in range(N_MOVES):
                if nbrs[pos[i], a] == w:
                    return a
        if occ[w] and (j < 0 or yield_to[j] == i):
            return N_MOVES  # a robot giving way to i (or a human) is still there
    if waited[i] < g or waited[i] % g != 0:
        return -1
    if j < 0 or j == i or not active[j] or yield_to[j] >= 0:
        return -1
    if wanted_cell(nbrs, blocked, dist, legs[j, leg[j]], pos[j]) != pos[i]:
        return -1
    stamp[0] += 1
    mark_route(nbrs, blocked, dist, legs[j, leg[j]], pos[j], cells[0], stamp[0])
    step_i, moves_i = escape_route(nbrs, blocked, occ, pos, i, j, -1, cells, stamp, GIVE_WAY_RADIUS)
    stamp[0] += 1
    mark_route(nbrs, blocked, dist, legs[i, leg[i]], pos[i], cells[0], stamp[0])
    step_j, moves_j = escape_route(nbrs, blocked, occ, pos, j, i, -1, cells, stamp, GIVE_WAY_RADIUS)
    if step_i < 0 and step_j < 0:
        return -1
    if step_j >= 0 and (step_i < 0 or j > i):
        start_giving_way(j, i, -1, moves_j, g, yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way)
        return N_MOVES
    start_giving_way(i, j, -1, moves_i, g, yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way)
    return yielder_action(nbrs, blocked, occ, robot_at, pos, active, leg, legs, waited, dist, actions, yield_to,
                          yielders, gw_ticks, gw_cap, gw_from, gave_way, cells, stamp, i)


@hot
def break_loop(nbrs: np.ndarray, blocked: np.ndarray, tables: np.ndarray, tab: int, row: int, masks: np.ndarray,
               i: int, cell: int, action: int, visits: np.ndarray, k: int, dist: np.ndarray, dest: int) -> int:
    """The loop-breaking rule of greedy play: if `action` leads robot i into a cell it has already
    entered `k` or more times this leg, the allowed move (mask 1, on the grid, not a shelf) into
    its least-visited neighbour; among those, the one nearest (shortest path) its destination
    `dest`, then the higher Q-value, then the lower action index. Else `action`. A wait (the
    column leading to `cell` itself) enters no cell: it is never replaced nor chosen here."""
    nxt = nbrs[cell, action]
    found = action
    if nxt >= 0 and nxt != cell and visits[i, nxt] >= k:
        best_visits = -1
        best_dist = 0
        best_q = -np.inf
        far = dist.shape[1] + 1
        for a in range(masks.shape[1]):
            c = nbrs[cell, a]
            if not masks[i, a] or c < 0 or c == cell or blocked[c]:
                continue
            v = visits[i, c]
            d = dist[dest, c] if dist[dest, c] >= 0 else far
            q = float(tables[tab, row, a])
            if (best_visits < 0 or v < best_visits or (v == best_visits and d < best_dist)
                    or (v == best_visits and d == best_dist and q > best_q)):
                best_visits = v
                best_dist = d
                best_q = q
                found = a
    return found
