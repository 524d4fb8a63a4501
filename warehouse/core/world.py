"""Movement rules: what happens when the robots move (one kernel per rule family).

`robot_moves` (targets; shelves, walls and humans hit), `robot_collisions` (two robots entering one
cell or swapping), `settle_moves` (the lifelong world's refused moves), `arrivals` (moves applied,
delivery legs, rewards, eqs. 3.20–3.22), `human_walk`, `world_tick` (one tick of the above in order),
`wait_costs`, `reset_episode` (starts, destinations, goals), and the entry kernels `step`, `reset`
and `move_fleet` (the served fleet's tick).
"""

from __future__ import annotations

import numpy as np

from warehouse.core.arrays import (
    CRASH_HUMAN,
    CRASH_ROBOT,
    CRASH_STATIC,
    LEG_DELIVER,
    LEG_PICK,
    LEG_RETURN,
    N_MOVES,
    RUNNING,
    STAGE_LIFELONG,
    SUCCESS,
    Grid,
    Rng,
    State,
)
from warehouse.core.jit import hot, inlined
from warehouse.core.streams import choice_into, integers, uniform


# --------------------------------------------------------------------------- the rules
@hot
def reset_episode(stage: int, dest_cells: np.ndarray, floor: np.ndarray, start_cells: np.ndarray,
                  human_starts: np.ndarray, desk_of: np.ndarray, n_desks: int, n_goals: int,
                  pos: np.ndarray, active: np.ndarray, leg: np.ndarray, legs: np.ndarray, deliveries: np.ndarray,
                  collisions: np.ndarray, steps: np.ndarray, outcome: np.ndarray, occ: np.ndarray,
                  robot_at: np.ndarray, human_occ: np.ndarray, humans: np.ndarray, t: np.ndarray,
                  raw: np.ndarray, st: np.ndarray, random_starts: bool, work: np.ndarray) -> None:
    """Humans on their starts, then each robot's start and destination(s) (thesis 3.4.1–3.4.4).

    Stages 1–3: per robot a random destination, then a random free floor cell other than it.
    Stage 4: the start cells (or random free floor cells), a random goal each; legs desk, goal, desk.
    """
    n = pos.size
    t[0] = 0
    deliveries[:] = 0
    collisions[:] = 0
    steps[:] = 0
    outcome[:] = RUNNING
    active[:] = True
    occ[:] = 0
    human_occ[:] = 0
    robot_at[:] = -1
    pos[:] = -1
    leg[:] = 0
    legs[:] = 0
    for h in range(humans.size):
        c = human_starts[h]
        humans[h] = c
        occ[c] += 1
        human_occ[c] += 1
    if stage < 4:
        n_dest = dest_cells.size
        n_floor = floor.size
        for i in range(n):
            dest = integers(raw, st, n_dest)
            legs[i, 0] = dest
            avoid = dest_cells[dest]
            cell = floor[integers(raw, st, n_floor)]
            while (cell == avoid or occ[cell] != 0) and st[0] <= raw.size:
                cell = floor[integers(raw, st, n_floor)]
            pos[i] = cell
            occ[cell] += 1
            robot_at[cell] = i
    else:
        starts = work[0:n]
        if random_starts:
            free = work[3 * n:3 * n + floor.size]
            n_free = 0
            for c in floor:
                if occ[c] == 0:
                    free[n_free] = c
                    n_free += 1
            picks = work[2 * n:3 * n]
            choice_into(raw, st, n_free, n, picks, work[3 * n + floor.size:])
            for i in range(n):
                starts[i] = free[picks[i]]
        else:
            for q in range(n):
                starts[q] = start_cells[q]
        goals = work[n:2 * n]
        for i in range(n):
            goals[i] = integers(raw, st, n_goals)
        for i in range(n):
            desk = desk_of[i]
            cell = starts[i]
            pos[i] = cell
            occ[cell] += 1
            robot_at[cell] = i
            legs[i, 0] = desk
            legs[i, 1] = n_desks + goals[i]
            legs[i, 2] = desk
            if cell == dest_cells[desk]:
                leg[i] = LEG_DELIVER


@inlined
def robot_moves(nbrs: np.ndarray, blocked: np.ndarray, stage1: bool, pos: np.ndarray, active: np.ndarray,
                human_occ: np.ndarray, actions: np.ndarray, targets: np.ndarray, crashed: np.ndarray) -> None:
    """Each robot's target; a move off the grid or into a shelf (from stage 2) or a human crashes.

    In stage 1 a move off the grid leaves the robot where it is, without penalty. A negative action
    (the served fleet's "stay", `move_fleet`) keeps the robot in its cell.
    """
    for i in range(pos.size):
        crashed[i] = 0
        targets[i] = -1
        if not active[i]:
            continue
        if actions[i] < 0:
            targets[i] = pos[i]
            continue
        target = nbrs[pos[i], actions[i]]
        if target < 0:
            if stage1:
                target = pos[i]
            else:
                crashed[i] = CRASH_STATIC
        elif blocked[target]:
            crashed[i] = CRASH_STATIC
        elif human_occ[target]:
            crashed[i] = CRASH_HUMAN
        targets[i] = target


@inlined
def robot_collisions(pos: np.ndarray, active: np.ndarray, targets: np.ndarray, crashed: np.ndarray,
                     seen: np.ndarray, mover_at: np.ndarray, first_crash: np.ndarray) -> None:
    """Robots (not already crashed) entering the same cell, or swapping cells, crash.

    `seen` and `mover_at` are per-cell scratch arrays holding -1, left so; `first_crash` (robots,)
    scratch: who moves (decided before any robot crash is marked).
    """
    n = pos.size
    movers = 0
    for i in range(n):
        if active[i] and not crashed[i]:
            movers += 1
    if movers >= 2:
        for i in range(n):
            first_crash[i] = active[i] and not crashed[i]
        for i in range(n):
            if first_crash[i]:
                j = seen[targets[i]]
                if j >= 0:
                    crashed[i] = CRASH_ROBOT
                    crashed[j] = CRASH_ROBOT
                else:
                    seen[targets[i]] = i
                mover_at[pos[i]] = i
        for i in range(n):
            if first_crash[i]:
                j = mover_at[targets[i]]
                if j >= 0 and j != i and targets[j] == pos[i]:
                    crashed[i] = CRASH_ROBOT
                    crashed[j] = CRASH_ROBOT
        for i in range(n):
            if first_crash[i]:
                seen[targets[i]] = -1
                mover_at[pos[i]] = -1


@inlined
def arrivals(dest_cells: np.ndarray, stage4: bool, lifelong: bool, n_desks: int, k: float, pos: np.ndarray,
             active: np.ndarray, targets: np.ndarray, crashed: np.ndarray, leg: np.ndarray, legs: np.ndarray,
             occ: np.ndarray, robot_at: np.ndarray, steps: np.ndarray, collisions: np.ndarray,
             deliveries: np.ndarray, outcome: np.ndarray, rewards: np.ndarray, raw: np.ndarray,
             st: np.ndarray) -> None:
    """Apply the moves: −K and out for a crash; else the move, and +K on the arrivals that pay (eqs. 3.20–3.22).

    Stages 1–3: arriving at the destination ends the robot's episode (+K). Stage 4: the desk
    (no reward), the goal (+K, a delivery), the desk again (+K, the end).
    `lifelong` (stage 4 only): a crash costs −K but the robot stays in its cell and in play
    (`settle_moves` kept every other robot out of that cell), and a robot back at its desk
    (+K) takes its next task at once: a goal drawn from `raw`/`st`, leg "deliver".
    """
    for i in range(pos.size):
        rewards[i] = 0.0
        if not active[i]:
            continue
        steps[i] += 1
        here = pos[i]
        occ[here] -= 1
        if robot_at[here] == i:
            robot_at[here] = -1
        if crashed[i]:
            rewards[i] = -k
            collisions[i] += 1
            if lifelong:
                occ[here] += 1
                robot_at[here] = i
                continue
            outcome[i] = crashed[i]
            active[i] = False
            continue
        cell = targets[i]
        pos[i] = cell
        occ[cell] += 1
        robot_at[cell] = i
        now = leg[i]
        if cell != dest_cells[legs[i, now]]:
            continue
        if lifelong and now == LEG_RETURN:
            rewards[i] = k
            legs[i, 1] = n_desks + integers(raw, st, dest_cells.size - n_desks)
            leg[i] = LEG_DELIVER
        elif not stage4 or now == LEG_RETURN:
            outcome[i] = SUCCESS
            active[i] = False
            occ[cell] -= 1
            robot_at[cell] = -1
            rewards[i] = k
        elif now == LEG_PICK:
            leg[i] = LEG_DELIVER
        else:
            deliveries[i] += 1
            leg[i] = LEG_RETURN
            rewards[i] = k


@inlined
def settle_moves(pos: np.ndarray, active: np.ndarray, targets: np.ndarray, crashed: np.ndarray, robot_at: np.ndarray,
                 seen: np.ndarray, mover_at: np.ndarray) -> None:
    """The lifelong world's rule (training's lifelong stage and the served fleet): a refused move leaves
    the robot in its cell, and nothing collides.

    After `robot_moves` (a move off the grid, into a shelf or into a human is refused), a move is
    refused (`CRASH_ROBOT`) when a robot of lower index claimed the same cell, when two robots would
    swap cells (both), and then, repeated until none is left, when it enters the cell of a robot that
    stays (refused, or not moving). `seen` and `mover_at` are per-cell scratch arrays holding -1, left so.
    """
    n = pos.size
    for i in range(n):
        if active[i] and not crashed[i] and targets[i] != pos[i]:
            if seen[targets[i]] >= 0:
                crashed[i] = CRASH_ROBOT
            else:
                seen[targets[i]] = i
            mover_at[pos[i]] = i
    for i in range(n):
        if active[i] and not crashed[i] and targets[i] != pos[i]:
            j = mover_at[targets[i]]
            if j >= 0 and j != i and targets[j] == pos[i]:
                crashed[i] = CRASH_ROBOT
                crashed[j] = CRASH_ROBOT
    for i in range(n):
        if active[i] and targets[i] >= 0:
            seen[targets[i]] = -1
            mover_at[pos[i]] = -1
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if active[i] and not crashed[i] and targets[i] != pos[i]:
                j = robot_at[targets[i]]
                if j >= 0 and j != i and (crashed[j] or targets[j] == pos[j]):
                    crashed[i] = CRASH_ROBOT
                    changed = True


@inlined
def human_walk(nbrs: np.ndarray, forbidden: np.ndarray, occ: np.ndarray, human_occ: np.ndarray,
               humans: np.ndarray, raw: np.ndarray, st: np.ndarray, move_prob: float) -> None:
    """One tick of the humans' walk: each tries, with chance `move_prob`, a step in a random direction,
    taken only onto a free cell on the grid that is not `forbidden`."""
    for h in range(humans.size):
        if uniform(raw, st) >= move_prob:
            continue
        cur = humans[h]
        target = nbrs[cur, int(uniform(raw, st) * N_MOVES)]
        if target < 0 or forbidden[target] or occ[target]:
            continue
        occ[cur] -= 1
        occ[target] += 1
        human_occ[cur] -= 1
        human_occ[target] += 1
        humans[h] = target


@inlined
def world_tick(nbrs: np.ndarray, blocked: np.ndarray, forbidden: np.ndarray, dest_cells: np.ndarray, stage: int,
               k: float, n_desks: int, move_prob: float, pos: np.ndarray, active: np.ndarray, targets: np.ndarray,
               crashed: np.ndarray, leg: np.ndarray, legs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray,
               human_occ: np.ndarray, humans: np.ndarray, seen: np.ndarray, mover_at: np.ndarray, work: np.ndarray,
               steps: np.ndarray, collisions: np.ndarray, deliveries: np.ndarray, outcome: np.ndarray,
               rewards: np.ndarray, t: np.ndarray, hraw: np.ndarray, hst: np.ndarray, actions: np.ndarray) -> None:
    """One tick: the robots move (`robot_moves`, `robot_collisions`, `arrivals`; rewards in `rewards`),
    then the humans walk (`human_walk`, from `hraw`/`hst`; `move_prob` < 0: they stand still), then the
    clock `t` advances. (30 arguments at most: a call with more compiles to ``f(*args)``, which numba
    cannot inline; the wait's cost is therefore `wait_costs`, called right after.)

    `stage` `STAGE_LIFELONG`: the stage-4 world in lifelong mode (`settle_moves`, `arrivals`); the next
    tasks' goals are drawn from the humans' stream `hraw`/`hst`, before the humans walk.
    """
    lifelong = stage == STAGE_LIFELONG
    robot_moves(nbrs, blocked, stage == 1, pos, active, human_occ, actions, targets, crashed)
    if lifelong:
        settle_moves(pos, active, targets, crashed, robot_at, seen, mover_at)
    else:
        robot_collisions(pos, active, targets, crashed, seen, mover_at, work)
    arrivals(dest_cells, stage >= 4, lifelong, n_desks, k, pos, active, targets, crashed, leg, legs, occ,
             robot_at, steps, collisions, deliveries, outcome, rewards, hraw, hst)
    if humans.size and move_prob >= 0.0:
        human_walk(nbrs, forbidden, occ, human_occ, humans, hraw, hst, move_prob)
    t[0] += 1


@inlined
def wait_costs(n_actions: int, wait_cost: float, actions: np.ndarray, targets: np.ndarray, crashed: np.ndarray,
               rewards: np.ndarray) -> None:
    """After `world_tick`: a robot that waited (action `N_MOVES` of a 5-action set) and did not crash
    gets ``-wait_cost`` (robots off the floor have no target)."""
    if wait_cost != 0.0 and n_actions > N_MOVES:
        for i in range(actions.size):
            if actions[i] == N_MOVES and targets[i] >= 0 and not crashed[i]:
                rewards[i] -= wait_cost


@hot
def move_fleet(nbrs: np.ndarray, blocked: np.ndarray, forbidden: np.ndarray, pos: np.ndarray, active: np.ndarray,
               actions: np.ndarray, targets: np.ndarray, crashed: np.ndarray, occ: np.ndarray, robot_at: np.ndarray,
               human_occ: np.ndarray, humans: np.ndarray, seen: np.ndarray, mover_at: np.ndarray, hraw: np.ndarray,
               hst: np.ndarray, move_prob: float) -> None:
    """One tick of the served fleet's world (entry point): the lifelong world's moves, then the humans walk.

    `actions[i]` < 0: robot i stays. The moves follow `robot_moves` and `settle_moves`, the rule of
    training's lifelong stage: a refused move (`crashed[i]` says why) leaves the robot in its cell, so
    no two robots ever share or swap cells and no robot enters a shelf or a human. Then `human_walk`
    from `hraw`/`hst` (`move_prob` < 0: the humans stand still). Task bookkeeping (arrivals, rewards)
    is the caller's (`warehouse.fleet`). `occ`, `robot_at` and `human_occ` are filled here from `pos`
    and `humans` (per-cell scratch the caller keeps; any contents).
    """
    occ[:] = 0
    human_occ[:] = 0
    robot_at[:] = -1
    for h in range(humans.size):
        occ[humans[h]] += 1
        human_occ[humans[h]] += 1
    for i in range(pos.size):
        occ[pos[i]] += 1
        robot_at[pos[i]] = i
    robot_moves(nbrs, blocked, False, pos, active, human_occ, actions, targets, crashed)
    settle_moves(pos, active, targets, crashed, robot_at, seen, mover_at)
    for i in range(pos.size):
        if not active[i] or crashed[i] or targets[i] == pos[i]:
            continue
        here = pos[i]
        occ[here] -= 1
        if robot_at[here] == i:
            robot_at[here] = -1
        cell = targets[i]
        pos[i] = cell
        occ[cell] += 1
        robot_at[cell] = i
    if humans.size and move_prob >= 0.0:
        human_walk(nbrs, forbidden, occ, human_occ, humans, hraw, hst, move_prob)


@inlined
def episode_tick(g: Grid, s: State, actions: np.ndarray, hr: Rng) -> None:
    """`world_tick` on one episode's state, then `wait_costs`."""
    world_tick(g.nbrs, g.blocked, g.human_forbidden, g.dest_cells, g.stage, g.reward_k, g.n_desks,
               g.human_move_prob if g.human_walk else -1.0, s.pos, s.active, s.targets, s.crashed, s.leg, s.legs,
               s.occ, s.robot_at, s.human_occ, s.humans, s.seen, s.mover_at, s.work, s.steps, s.collisions,
               s.deliveries, s.outcome, s.rewards, s.t, hr.raw, hr.st, actions)
    wait_costs(g.nbrs.shape[1], g.wait_cost, actions, s.targets, s.crashed, s.rewards)


@hot
def step(g: Grid, s: State, actions: np.ndarray, hr: Rng) -> None:
    """One tick (entry point): `episode_tick`."""
    episode_tick(g, s, actions, hr)


@hot
def reset(g: Grid, s: State, r: Rng, random_starts: bool) -> None:
    """A new episode (entry point): see `reset_episode`."""
    reset_episode(g.stage, g.dest_cells, g.floor, g.starts, g.human_starts, g.desk_of, g.n_desks, g.n_goals,
                  s.pos, s.active, s.leg, s.legs, s.deliveries, s.collisions, s.steps, s.outcome, s.occ,
                  s.robot_at, s.human_occ, s.humans, s.t, r.raw, r.st, random_starts, s.work)
