"""Windowed PIBT with LNS repair compiled: the numba kernels of the ``wppl`` planner (`warehouse.planners.wppl`).

After the League of Robot Runners 2023 winner (WPPL: windowed parallel PIBT
with LNS), on the guidance maps and PIBT search of `warehouse.gpibt_kernels`:

* **Windowed solution**: every robot gets a path of ``W + 1`` cells (its cell
  now, then one per tick), ``paths[i, t]``; the solution has no vertex and no
  swap conflict at any of its ticks. A reservation table ``res[t, cell]``
  holds the robot on each cell at each tick (-1: none).
* **Rollout** (`rollout`): the initial solution is W steps of gpibt's PIBT
  (with the swap rule when asked), each step from the cells the previous one
  reached; a robot that has reached its goal plans after the others.
* **Plan reuse** (`reuse_plan`): the previous tick's solution shifted by one
  tick and extended by one PIBT step; the robots whose goal changed are replanned
  by space-time A* against the others (keeping the shifted path when no path
  is found). The cheaper of it and the rollout starts the search.
* **Cost** (`path_cost`): per robot the first tick at which its path stands
  on its goal, or, when it does not reach it inside the window, ``W`` plus
  its guidance cost-to-go from the path's last cell. A robot past its goal
  costs nothing more (in a lifelong run its next goal is unknown) but still
  occupies its cells.
* **LNS** (`lns`): an iteration takes a neighbourhood of up to ``size``
  robots, removes their paths, replans them one by one in random order with
  space-time A* (`st_astar`) against everybody else's paths, and keeps the
  result when every robot found a path and the neighbourhood's cost did not
  rise (else the old paths come back). Neighbourhoods, as in MAPF-LNS2 and
  WPPL, are chosen by adaptive weights among three kinds: a random walk from
  the most delayed robot that collects the robots blocking a cheaper path for
  it, the robots using a random junction (a cell of three or more
  neighbours) and the junctions next to it, and robots drawn at random.

Randomness inside the kernels comes from numba's generator, seeded by the
caller at each call (`np.random.seed` in a kernel seeds numba's own stream),
so a run depends only on the caller's seeds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from warehouse.gpibt_kernels import _pop, _push, plan_step, plan_step_swap

WALK = 0
"""Neighbourhood kind: random walk from the most delayed robot."""
JUNCTION = 1
"""Neighbourhood kind: robots around a random junction."""
RANDOM = 2
"""Neighbourhood kind: robots drawn at random."""
KINDS = 3
REACTION = 0.01
"""Adaptive weights (MAPF-LNS2's rule): an improving kind's weight moves this share towards its gain per robot."""
DECAY = 0.01
"""Adaptive weights: a kind that did not improve loses this share of its weight."""
FAR = 1e6
"""What a cell's cost-to-go counts for at most (a goal out of reach), so sums of costs keep their precision."""
WALK_RETRIES = 10
"""Extra random walks (from random ticks of the robot's path) while the neighbourhood is not full (as in WPPL)."""


@njit(cache=True)
def path_cost(path: np.ndarray, goal: int, row: np.ndarray, window: int) -> float:  # pragma: no cover
    """The first tick `path` stands on `goal`, else ``window + row[path[window]]`` (module docstring; at most
    `FAR` for the cost-to-go)."""
    for t in range(window + 1):
        if path[t] == goal:
            return float(t)
    return window + min(row[path[window]], FAR)


@njit(cache=True)
def lower_bound(start: int, goal_dist: np.ndarray, row: np.ndarray, window: int) -> float:  # pragma: no cover
    """A robot's cost with nobody in its way, roughly: its shortest distance when that fits the window, else its
    guidance cost-to-go (what `path_cost` charges along a free path)."""
    d = goal_dist[start]
    return d if d <= window else min(row[start], FAR)


@njit(cache=True)
def reserve(res: np.ndarray, path: np.ndarray, robot: int) -> None:  # pragma: no cover
    """Mark `path`'s cells as `robot`'s in the reservation table."""
    for t in range(path.shape[0]):
        res[t, path[t]] = robot


@njit(cache=True)
def release(res: np.ndarray, path: np.ndarray, robot: int) -> None:  # pragma: no cover
    """Clear `path`'s cells from the reservation table where they are still `robot`'s."""
    for t in range(path.shape[0]):
        if res[t, path[t]] == robot:
            res[t, path[t]] = -1


@njit(cache=True)
def rollout(nbrs: np.ndarray, pos: np.ndarray, goals: np.ndarray, table: np.ndarray, dist: np.ndarray,
            noise: np.ndarray, human: np.ndarray, ranking: np.ndarray, occupied_last: bool,
            stay_last: np.ndarray, swap: bool, window: int, paths: np.ndarray) -> None:  # pragma: no cover
    """Fill ``paths`` (robots x window + 1) with `window` steps of gpibt's PIBT from `pos`.

    Step 0 is exactly gpibt's step with the same inputs (``noise[0]``, `human`, `ranking`, `stay_last`); later
    steps use ``noise[t]``, no humans (they are known for this tick only), no stall rule, and plan the robots that
    have reached their goal after the others (in `ranking` order within each group)."""
    n = pos.shape[0]
    cur = pos.copy()
    paths[:, 0] = cur
    reached = cur == goals
    no_human = np.zeros_like(human)
    no_stall = np.zeros(n, np.bool_)
    for t in range(window):
        order = ranking if t == 0 else _goal_last(ranking, reached)
        h = human if t == 0 else no_human
        sl = stay_last if t == 0 else no_stall
        nxt = _pibt(nbrs, cur, table, noise[t], h, order, occupied_last, sl, swap, goals, dist)
        paths[:, t + 1] = nxt
        cur = nxt
        for i in range(n):
            if cur[i] == goals[i]:
                reached[i] = True


@njit(cache=True)
def _goal_last(ranking: np.ndarray, reached: np.ndarray) -> np.ndarray:  # pragma: no cover
    """`ranking` with the robots that have reached their goal moved after the others (order kept in each group)."""
    order = np.empty_like(ranking)
    m = 0
    for r in range(ranking.shape[0]):
        if not reached[ranking[r]]:
            order[m] = ranking[r]
            m += 1
    for r in range(ranking.shape[0]):
        if reached[ranking[r]]:
            order[m] = ranking[r]
            m += 1
    return order


@njit(cache=True)
def _pibt(nbrs: np.ndarray, cur: np.ndarray, table: np.ndarray, noise: np.ndarray, human: np.ndarray,
          order: np.ndarray, occupied_last: bool, stay_last: np.ndarray, swap: bool, goals: np.ndarray,
          dist: np.ndarray) -> np.ndarray:  # pragma: no cover
    """One PIBT step of gpibt from `cur` (`plan_step_swap` with the swap rule, else `plan_step`)."""
    if swap:
        return plan_step_swap(nbrs, cur, table, noise, human, order, occupied_last, stay_last, goals, dist)
    return plan_step(nbrs, cur, table, noise, human, order, occupied_last, stay_last)


@njit(cache=True)
def st_astar(nbrs: np.ndarray, res: np.ndarray, robot: int, start: int, goal: int, row: np.ndarray,
             human: np.ndarray, window: int, out: np.ndarray, pushed: np.ndarray, parent: np.ndarray,
             stamp: int, heap_key: np.ndarray, heap_node: np.ndarray) -> bool:  # pragma: no cover
    """Space-time A* for `robot` from `start` at tick 0 over (cell, tick <= window) against `res` (everybody
    else's paths: no vertex and no swap conflict, no `human` cell at tick 1); the path goes to `out`.

    Best first on ``t + row[cell]`` (ties: the later tick first), which is the path's cost (`path_cost`) at
    both kinds of end: standing on the goal with no one due there for the rest of the window (the robot waits
    there), or any cell at the window's last tick. Each (cell, tick) has one cost so it is pushed once
    (`pushed` holds `stamp` for those; `parent` the node it came from). False when no path exists (the robot
    is boxed in); `out` is then unchanged."""
    nc = nbrs.shape[0]
    size = _push(heap_key, heap_node, 0, min(row[start], FAR), start)
    pushed[start] = stamp
    while size > 0:
        node = heap_node[0]
        size = _pop(heap_key, heap_node, size)
        t, c = node // nc, node % nc
        end = t == window
        if c == goal and not end:
            end = True
            for s in range(t + 1, window + 1):
                o = res[s, goal]
                if o >= 0 and o != robot:
                    end = False
                    break
        if end:
            m = node
            for s in range(t, -1, -1):
                out[s] = m % nc
                m = parent[m]
            for s in range(t + 1, window + 1):
                out[s] = goal
            return True
        for d in range(5):
            v = c if d == 4 else nbrs[c, d]
            if v < 0:
                continue
            if t == 0 and v != c and human[v]:
                continue
            o = res[t + 1, v]
            if o >= 0 and o != robot:
                continue
            if v != c:
                j = res[t, v]
                if j >= 0 and j != robot and res[t + 1, c] == j:
                    continue  # j comes from v into c while we go from c into v
            nxt = (t + 1) * nc + v
            if pushed[nxt] == stamp:
                continue
            pushed[nxt] = stamp
            parent[nxt] = node
            h = 0.0 if v == goal else min(row[v], FAR)
            size = _push(heap_key, heap_node, size, (t + 1) + h - 1e-6 * (t + 1), nxt)
    return False


@njit(cache=True)
def _search_space(nc: int, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    """`st_astar`'s scratch arrays over (cell, tick <= window): pushed stamps, parents, the heap's keys and nodes,
    and the path it writes."""
    size = (window + 1) * nc
    return (np.zeros(size, np.int64), np.empty(size, np.int64), np.empty(size + 1), np.empty(size + 1, np.int64),
            np.empty(window + 1, np.int64))


@njit(cache=True)
def reuse_plan(nbrs: np.ndarray, prev: np.ndarray, pos: np.ndarray, goals: np.ndarray, replan: np.ndarray,
               ranking: np.ndarray, table: np.ndarray, dist: np.ndarray, noise: np.ndarray, human: np.ndarray,
               occupied_last: bool, swap: bool, window: int, paths: np.ndarray,
               res: np.ndarray) -> bool:  # pragma: no cover
    """The previous solution `prev` shifted by one tick into `paths`, its new last tick one PIBT step (gpibt's,
    with ``noise``; robots on their goal planned last) from its old last tick, then the robots with `replan` set
    replanned by `st_astar` in `ranking` order; `res` holds the result.

    False (and `paths` unusable) when some robot does not stand where `prev` put it (``prev[i, 1] != pos[i]``)
    or a robot that must be replanned finds no path while its shifted path enters a human cell. A robot whose
    replanning finds no path keeps its shifted path, which is conflict-free with the rest since `prev` was and
    PIBT's step from a conflict-free configuration has no vertex or swap conflict."""
    n = pos.shape[0]
    nc = nbrs.shape[0]
    res[:] = -1
    for i in range(n):
        if prev[i, 1] != pos[i]:
            return False
        for t in range(window):
            paths[i, t] = prev[i, t + 1]
    last = prev[:, window].copy()
    reached = np.zeros(n, np.bool_)
    for i in range(n):
        for t in range(window):
            if paths[i, t] == goals[i]:
                reached[i] = True
    tail = _pibt(nbrs, last, table, noise, human if window == 1 else np.zeros_like(human),
                 _goal_last(ranking, reached), occupied_last, np.zeros(n, np.bool_), swap, goals, dist)
    for i in range(n):
        paths[i, window] = tail[i]
        reserve(res, paths[i], i)
    pushed, parent, heap_key, heap_node, out = _search_space(nc, window)
    stamp = 0
    for r in range(n):
        i = ranking[r]
        if not replan[i]:
            continue
        release(res, paths[i], i)
        stamp += 1
        if st_astar(nbrs, res, i, pos[i], goals[i], table[i], human, window, out, pushed, parent, stamp,
                    heap_key, heap_node):
            paths[i] = out
        elif window >= 1 and human[paths[i, 1]]:
            return False
        reserve(res, paths[i], i)
    return True


@njit(cache=True)
def _add(member: np.ndarray, nb: np.ndarray, m: int, robot: int) -> int:  # pragma: no cover
    if robot >= 0 and not member[robot] and m < nb.shape[0]:
        member[robot] = True
        nb[m] = robot
        m += 1
    return m


@njit(cache=True)
def _most_delayed(cost: np.ndarray, lb: np.ndarray, tabu: np.ndarray) -> int:  # pragma: no cover
    """The robot with the largest delay (cost above its lower bound) not in `tabu`; -1 (and `tabu` cleared)
    when none is delayed. The pick joins `tabu`, which is cleared once everyone has been picked."""
    a, worst = -1, 1e-9
    for i in range(cost.shape[0]):
        if tabu[i]:
            continue
        delay = cost[i] - lb[i]
        if delay > worst:
            a, worst = i, delay
    if a < 0:
        tabu[:] = False
        return -1
    tabu[a] = True
    if tabu.all():
        tabu[:] = False
    return a


@njit(cache=True)
def _walk(nbrs: np.ndarray, res: np.ndarray, paths: np.ndarray, goals: np.ndarray, table: np.ndarray,
          dist: np.ndarray, cost: np.ndarray, a: int, t0: int, window: int, member: np.ndarray, nb: np.ndarray,
          m: int) -> int:  # pragma: no cover
    """WPPL's random walk: from robot a's cell at tick `t0`, random steps that could still beat its cost, adding
    the robots met on the way (on the cell entered, or coming the other way) to the neighbourhood."""
    loc = paths[a, t0]
    cand = np.empty(5, np.int64)
    for t in range(t0, window):
        k = 0
        for d in range(5):
            v = loc if d == 4 else nbrs[loc, d]
            if v >= 0:
                cand[k] = v
                k += 1
        moved = False
        while k > 0:
            pick = np.random.randint(k)
            v = cand[pick]
            cand[pick] = cand[k - 1]
            k -= 1
            left = dist[a, v]
            est = t + 1 + (left if t + 1 + left <= window else min(table[a, v], FAR))
            if v == goals[a]:
                est = t + 1
            if est < cost[a] - 1e-9:
                j = res[t + 1, v]
                if j != a:
                    m = _add(member, nb, m, j)
                if v != loc:
                    j = res[t, v]
                    if j >= 0 and j != a and res[t + 1, loc] == j:
                        m = _add(member, nb, m, j)
                loc = v
                moved = True
                break
        if not moved or m >= nb.shape[0]:
            break
    return m


@njit(cache=True)
def _neighbourhood(kind: int, nbrs: np.ndarray, degree: np.ndarray, junctions: np.ndarray, res: np.ndarray,
                   paths: np.ndarray, goals: np.ndarray, table: np.ndarray, dist: np.ndarray, cost: np.ndarray,
                   lb: np.ndarray, tabu: np.ndarray, window: int, member: np.ndarray, nb: np.ndarray,
                   seen: np.ndarray, queue: np.ndarray) -> int:  # pragma: no cover
    """Fill `nb` with up to ``nb.shape[0]`` robots of neighbourhood `kind`; their count."""
    n = paths.shape[0]
    size = nb.shape[0]
    m = 0
    if size >= n:
        for i in range(n):
            m = _add(member, nb, m, i)
        return m
    if kind == WALK:
        a = _most_delayed(cost, lb, tabu)
        if a < 0:
            return 0
        m = _add(member, nb, m, a)
        m = _walk(nbrs, res, paths, goals, table, dist, cost, a, 0, window, member, nb, m)
        tries = 0
        while m < size and tries < WALK_RETRIES and window > 0:
            tries += 1
            b = nb[np.random.randint(m)]
            m = _walk(nbrs, res, paths, goals, table, dist, cost, b, np.random.randint(window), window, member,
                      nb, m)
    elif kind == JUNCTION:
        if junctions.shape[0] == 0:
            return 0
        c = junctions[np.random.randint(junctions.shape[0])]
        seen[:] = False
        seen[c] = True
        queue[0] = c
        head, tail = 0, 1
        while head < tail and m < size:
            u = queue[head]
            head += 1
            if degree[u] >= 3:
                for t in range(window + 1):
                    m = _add(member, nb, m, res[t, u])
            for d in range(4):
                v = nbrs[u, d]
                if v >= 0 and not seen[v]:
                    seen[v] = True
                    queue[tail] = v
                    tail += 1
    else:
        tries = 0
        while m < size and tries < 4 * size:
            tries += 1
            m = _add(member, nb, m, np.random.randint(n))
    return m


@njit(cache=True)
def lns(nbrs: np.ndarray, degree: np.ndarray, junctions: np.ndarray, goals: np.ndarray, table: np.ndarray,
        dist: np.ndarray, human: np.ndarray, window: int, size: int, iters: int, seed: int, paths: np.ndarray,
        res: np.ndarray, weights: np.ndarray, tabu: np.ndarray, stats: np.ndarray) -> None:  # pragma: no cover
    """`iters` LNS iterations on the solution ``paths`` / `res` (module docstring), neighbourhoods of up to
    `size` robots chosen by the adaptive `weights` (one per kind, kept by the caller between calls).

    ``stats`` adds up: iterations, accepted ones, failed repairs (a robot found no path), cost removed."""
    np.random.seed(seed)
    n = paths.shape[0]
    nc = nbrs.shape[0]
    cost = np.empty(n)
    lb = np.empty(n)
    for i in range(n):
        cost[i] = path_cost(paths[i], goals[i], table[i], window)
        lb[i] = lower_bound(paths[i, 0], dist[i], table[i], window)
    member = np.zeros(n, np.bool_)
    nb = np.empty(min(size, n), np.int64)
    seen = np.zeros(nc, np.bool_)
    queue = np.empty(nc, np.int64)
    saved = np.empty((nb.shape[0], window + 1), np.int64)
    saved_cost = np.empty(nb.shape[0])
    pushed, parent, heap_key, heap_node, out = _search_space(nc, window)
    stamp = 0
    for _ in range(iters):
        stats[0] += 1
        total = weights.sum()
        r = np.random.random() * total
        kind = 0
        acc = weights[0]
        while acc < r and kind < KINDS - 1:
            kind += 1
            acc += weights[kind]
        m = _neighbourhood(kind, nbrs, degree, junctions, res, paths, goals, table, dist, cost, lb, tabu, window,
                           member, nb, seen, queue)
        for a in range(m):
            member[nb[a]] = False
        if m < 2:
            continue
        old = 0.0
        for a in range(m):
            i = nb[a]
            saved[a] = paths[i]
            saved_cost[a] = cost[i]
            old += cost[i]
            release(res, paths[i], i)
        order = np.random.permutation(m)
        new = 0.0
        ok = True
        done = 0
        for a in order:
            i = nb[a]
            stamp += 1
            if not st_astar(nbrs, res, i, paths[i, 0], goals[i], table[i], human, window, out, pushed, parent,
                            stamp, heap_key, heap_node):
                ok = False
                break
            paths[i] = out
            reserve(res, out, i)
            cost[i] = path_cost(out, goals[i], table[i], window)
            new += cost[i]
            done += 1
        if ok and new <= old + 1e-9:
            stats[1] += 1
            stats[3] += old - new
            if new < old - 1e-9:
                weights[kind] = REACTION * (old - new) / m + (1 - REACTION) * weights[kind]
            else:
                weights[kind] = (1 - DECAY) * weights[kind]
            continue
        if not ok:
            stats[2] += 1
        weights[kind] = (1 - DECAY) * weights[kind]
        for b in range(done):
            i = nb[order[b]]
            release(res, paths[i], i)
        for a in range(m):
            i = nb[a]
            paths[i] = saved[a]
            cost[i] = saved_cost[a]
            reserve(res, paths[i], i)


@njit(cache=True)
def solution_cost(paths: np.ndarray, goals: np.ndarray, table: np.ndarray, window: int) -> float:  # pragma: no cover
    """Sum of `path_cost` over the robots."""
    total = 0.0
    for i in range(paths.shape[0]):
        total += path_cost(paths[i], goals[i], table[i], window)
    return total


@njit(cache=True)
def fill_reservations(paths: np.ndarray, res: np.ndarray) -> None:  # pragma: no cover
    """`res` := the reservation table of `paths`."""
    res[:] = -1
    for i in range(paths.shape[0]):
        reserve(res, paths[i], i)


@njit(cache=True)
def conflicts(nbrs: np.ndarray, paths: np.ndarray) -> int:  # pragma: no cover
    """Number of faults in a windowed solution: vertex conflicts, swap conflicts, and steps that are neither a
    wait nor a move to a 4-neighbour (0 for every solution the kernels build)."""
    n, steps = paths.shape[0], paths.shape[1]
    bad = 0
    at = np.full(nbrs.shape[0], -1, np.int64)
    for t in range(steps):
        for i in range(n):
            c = paths[i, t]
            if at[c] >= 0:
                bad += 1
            at[c] = i
        if t > 0:
            for i in range(n):
                p, q = paths[i, t - 1], paths[i, t]
                if p != q:
                    adjacent = False
                    for d in range(4):
                        if nbrs[p, d] == q:
                            adjacent = True
                    if not adjacent:
                        bad += 1
                    for j in range(n):
                        if j != i and paths[j, t - 1] == q and paths[j, t] == p:
                            bad += 1
        for i in range(n):
            at[paths[i, t]] = -1
    return bad
