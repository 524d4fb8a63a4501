"""The episode loop: `play` (reset, ticks until done, each episode's statistics; training and
greedy play), `episode_over`, and `kernels_cached` (whether `play`'s compiled code is on disk).
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit

from warehouse.core.arrays import N_MOVES, SUCCESS, Grid, Rng, State
from warehouse.core.greedy import (
    break_loop,
    break_wait,
    give_way_action,
    hold_back_action,
    near_breaker,
    stop_giving_way,
)
from warehouse.core.jit import hot, inlined
from warehouse.core.learning import Learner, best_value, choose_action, prefetch, q_update
from warehouse.core.observe import observe
from warehouse.core.shaping import priority_costs
from warehouse.core.world import reset_episode, wait_costs, world_tick


@njit(cache=True)
def episode_over(g: Grid, s: State) -> bool:
    return _over(s.t, g.max_steps, s.active)


@inlined
def _over(t: np.ndarray, max_steps: int, active: np.ndarray) -> bool:
    over = True
    if t[0] < max_steps:
        for i in range(active.size):
            if active[i]:
                over = False
                break
    return over


@hot
def play(g: Grid, s: State, tables: np.ndarray, lr: Learner, epsilons: np.ndarray, alphas: np.ndarray,
         first: int, learn: bool, explore_every: int, r: Rng, human_raw: np.ndarray, hst: np.ndarray,
         out_success: np.ndarray, out_deliveries: np.ndarray, out_collisions: np.ndarray,
         out_ticks: np.ndarray, out_agent_steps: np.ndarray, out_truncated: np.ndarray, out_loops: np.ndarray,
         out_waits: np.ndarray, out_gave: np.ndarray, out_held: np.ndarray, tick_budget: int, resume: bool,
         min_raw: int) -> int:
    """Play episodes ``first .. first + len(epsilons) - 1``: reset, ticks until done, each episode's stats.

    A tick: each robot on the floor chooses (ε-greedy when `learn`, else greedily), the world steps
    (`robot_moves`, `robot_collisions`, `arrivals`, `human_walk`), each robot observes its next state
    and, when `learn`, updates its table (eq. 3.23, or 3.24 when its episode ended).

    `explore_every` > 0: every that-many-th episode (1-based) starts the robots on random floor cells.
    `human_raw[e]`: the raw outputs of episode e's human generator (its 32-bit state in `hst`).
    The per-tick path for callbacks: `tick_budget` > 0 returns after the reset (unless `resume`)
    or after that many ticks; `resume` continues the episode in progress. `out_loops[e]`: moves the
    loop-breaking rule replaced in episode e (`lr.loop_break`, greedy play only), `out_waits[e]` the
    waits the wait-breaking rule replaced (`lr.wait_break`, greedy play only: `break_wait`, not for a
    robot `near_breaker`; applied before the loop-breaking rule, which may then replace the move it chose),
    `out_gave[e]` the robots that began giving way (`lr.give_way`, greedy play only: `give_way_action`,
    applied after holding back; a robot giving way or being given way to is left alone by the other two
    rules), `out_held[e]` the moves the hold-back rule replaced by a wait (`lr.hold_back`, greedy play only:
    `hold_back_action`, applied first, right after the greedy choice). Before
    each reset, fewer than `min_raw` unread raw outputs in `r` end the call. Returns the number of episodes
    finished.
    """
    nbrs, blocked, forbidden, static_mask, reverse, dest_cells = (
        g.nbrs, g.blocked, g.human_forbidden, g.static_mask, g.reverse, g.dest_cells)
    floor, start_cells, human_starts, desk_of = g.floor, g.starts, g.human_starts, g.desk_of
    stage, k, walk, move_prob, max_steps, n_desks, n_goals = (
        g.stage, g.reward_k, g.human_walk, g.human_move_prob, g.max_steps, g.n_desks, g.n_goals)
    pos, active, leg, legs, occ, robot_at, human_occ, humans = (
        s.pos, s.active, s.leg, s.legs, s.occ, s.robot_at, s.human_occ, s.humans)
    steps, collisions, deliveries, outcome, rewards, targets, crashed, seen, mover_at, t = (
        s.steps, s.collisions, s.deliveries, s.outcome, s.rewards, s.targets, s.crashed, s.seen, s.mover_at, s.t)
    work = s.work
    with_occ, need_bits, use_mask, dyn, no_rev, gamma = (
        lr.with_occ, lr.need_bits, lr.use_mask, lr.dynamic_mask, lr.no_reversal, lr.gamma)
    table_of, states, masks, last, actions, legs_before, was_live = (
        lr.table_of, lr.states, lr.masks, lr.last, lr.actions, lr.legs_before, lr.was_live)
    visits, loops_broken, dest_dist = lr.visits, lr.loops_broken, lr.dest_dist
    loop_k = lr.loop_break if not learn else 0
    waited, waits_broken, broke = lr.waited, lr.waits_broken, lr.broke
    wait_w = lr.wait_break if not learn else 0
    yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way, gw_cells, gw_stamp = (
        lr.yield_to, lr.yielders, lr.gw_ticks, lr.gw_cap, lr.gw_from, lr.gave_way, lr.gw_cells, lr.gw_stamp)
    give_g = lr.give_way if not learn else 0
    held_back = lr.held_back
    shaping, heading, prev_pos, next_states = lr.shaping, lr.heading, lr.prev_pos, lr.next_states
    hold_h = lr.hold_back if not learn else 0
    raw, st, block = r.raw, r.st, r.block
    n = active.size
    n_dest = dest_cells.size
    random_starts = g.random_starts
    wait_cost = g.wait_cost
    ticks = 0
    for e in range(epsilons.size):
        ep = first + e
        hraw = human_raw[e]
        if not resume:
            if raw.size - st[0] < min_raw:
                return e
            rs = random_starts or (explore_every > 0 and ep % explore_every == explore_every - 1)
            hst[0] = 0
            hst[1] = 0
            reset_episode(stage, dest_cells, floor, start_cells, human_starts, desk_of, n_desks, n_goals, pos,
                          active, leg, legs, deliveries, collisions, steps, outcome, occ, robot_at, human_occ,
                          humans, t, raw, st, rs, work)
            loops_broken[0] = 0
            waits_broken[0] = 0
            gave_way[0] = 0
            held_back[0] = 0
            for i in range(n):
                waited[i] = 0
                yield_to[i] = -1
                yielders[i] = 0
                if loop_k > 0:
                    visits[i, :] = 0
                    visits[i, pos[i]] = 1
                last[i] = -1
                heading[i] = -1
                states[i] = observe(nbrs, static_mask, reverse, n_dest, pos, leg, legs, occ, robot_at, i, -1,
                                    with_occ, need_bits, use_mask, dyn, no_rev, masks)
            if tick_budget > 0:
                return e
        resume = False
        epsilon = epsilons[e]
        alpha = alphas[e]
        while not _over(t, max_steps, active):
            if tick_budget > 0 and ticks >= tick_budget:
                return e
            ticks += 1
            for i in range(n):
                was_live[i] = active[i]
                actions[i] = 0
                prev_pos[i] = pos[i]
                if give_g > 0 and not active[i] and yield_to[i] >= 0:
                    stop_giving_way(i, yield_to, yielders, waited)
                if active[i]:
                    actions[i] = choose_action(tables, table_of[i], states[i], masks, i, epsilon, learn, raw, st,
                                               block)
                    if hold_h > 0:
                        a0 = actions[i]
                        actions[i] = hold_back_action(nbrs, masks, i, pos[i], a0, waited[i], hold_h, dest_dist,
                                                      legs[i, leg[i]])
                        if actions[i] != a0:
                            held_back[0] += 1
                    gw = -1
                    if give_g > 0:
                        gw = give_way_action(nbrs, blocked, occ, robot_at, pos, active, leg, legs, waited, dest_dist,
                                             actions, yield_to, yielders, gw_ticks, gw_cap, gw_from, gave_way,
                                             gw_cells, gw_stamp, i, give_g)
                        if gw >= 0:
                            actions[i] = gw
                            broke[i] = False
                    if wait_w > 0 and gw < 0:
                        a0 = actions[i]
                        broke[i] = False
                        if a0 >= N_MOVES and waited[i] >= wait_w and not near_breaker(nbrs, pos, active, broke, i):
                            actions[i] = break_wait(nbrs, tables, table_of[i], states[i], masks, i, pos[i], a0,
                                                    waited[i], wait_w, dest_dist, legs[i, leg[i]])
                        if actions[i] != a0:
                            broke[i] = True
                            waits_broken[0] += 1
                    if loop_k > 0 and gw < 0:
                        a0 = actions[i]
                        actions[i] = break_loop(nbrs, blocked, tables, table_of[i], states[i], masks, i, pos[i], a0,
                                                visits, loop_k, dest_dist, legs[i, leg[i]])
                        if actions[i] != a0:
                            loops_broken[0] += 1
                    legs_before[i] = leg[i]
            world_tick(nbrs, blocked, forbidden, dest_cells, stage, k, n_desks, move_prob if walk else -1.0, pos,
                       active, targets, crashed, leg, legs, occ, robot_at, human_occ, humans, seen, mover_at, work,
                       steps, collisions, deliveries, outcome, rewards, t, hraw, hst, actions)
            wait_costs(nbrs.shape[1], wait_cost, actions, targets, crashed, rewards)
            priority_costs(shaping, was_live, actions, crashed, prev_pos, pos, humans, heading, rewards)
            # Every robot observes first, then the updates run in robot order: observing reads no table and
            # updating changes nothing observed, so this is the interleaved loop's arithmetic, and the
            # rows of the next states (a cache miss each in a large table) are fetched while the
            # other robots observe (`prefetch`).
            for i in range(n):
                if not was_live[i]:
                    continue
                a = actions[i]
                last[i] = a if leg[i] == legs_before[i] else -1
                waited[i] = waited[i] + 1 if a >= N_MOVES else 0
                if loop_k > 0 and active[i]:
                    if leg[i] != legs_before[i]:
                        visits[i, :] = 0
                    if a < N_MOVES:  # a wait enters no cell
                        visits[i, pos[i]] += 1
                if active[i]:
                    nxt = observe(nbrs, static_mask, reverse, n_dest, pos, leg, legs, occ, robot_at, i, last[i],
                                  with_occ, need_bits, use_mask, dyn, no_rev, masks)
                    next_states[i] = nxt
                    if learn:
                        prefetch(tables, table_of[i], nxt)
            for i in range(n):
                if not was_live[i]:
                    continue
                a = actions[i]
                tab = table_of[i]
                if active[i]:
                    nxt = next_states[i]
                    if learn:
                        q_update(tables, tab, states[i], a, rewards[i], best_value(tables, tab, nxt, masks, i),
                                 False, alpha, gamma)
                    states[i] = nxt
                elif learn:
                    q_update(tables, tab, states[i], a, rewards[i], 0.0, True, alpha, gamma)
        agent_steps = 0
        any_active = False
        for i in range(n):
            out_success[e, i] = outcome[i] == SUCCESS
            out_deliveries[e, i] = deliveries[i]
            out_collisions[e, i] = collisions[i]
            agent_steps += steps[i]
            any_active = any_active or active[i]
        out_ticks[e] = t[0]
        out_agent_steps[e] = agent_steps
        out_truncated[e] = t[0] >= max_steps and any_active
        out_loops[e] = loops_broken[0]
        out_waits[e] = waits_broken[0]
        out_gave[e] = gave_way[0]
        out_held[e] = held_back[0]
    return epsilons.size


def kernels_cached() -> bool:
    """Whether the episode kernel's compiled code is on disk and current (else the first call compiles it)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return True
    try:
        return bool(play._cache._cache_file._load_index())  # type: ignore[attr-defined]
    except Exception:  # numba internals moved: say nothing rather than fail
        return True
