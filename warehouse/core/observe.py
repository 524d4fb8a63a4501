"""Observation: what each robot sees, and the PettingZoo env's tick and reset in one call.

`contested_bits` and `allowed_mask` (the contested neighbours, static and dynamic masks, the
no-reversal rule), `observe` (a robot's Q-table row), `local_view`, `observe_all`, `observe_robots`,
`step_observe` / `reset_observe` (tick or reset, then the observations), and the flat rows
(`flat_row`, `observe_flat_rows`, `step_observe_flat`, `reset_observe_flat`, `flat_arrays`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from warehouse.core.arrays import N_BITS_STATES, N_MOVES, Grid, Rng, State
from warehouse.core.jit import hot, inlined
from warehouse.core.world import episode_tick, reset


@njit(cache=True)
def contested_bits_entry(nbrs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, cell: int, robot: int) -> int:
    """`contested_bits` (entry point)."""
    return contested_bits(nbrs, occ, robot_at, cell, robot)


@inlined
def contested_bits(nbrs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, cell: int, robot: int) -> int:
    """Bit k set when the cell in direction k of `robot` (on `cell`) is contested: someone stands on it,
    or a robot of higher priority (lower index) stands next to it and so could enter it on this tick.
    Yielding only to higher priorities makes the bits asymmetric, which breaks the livelock of two
    robots that each back away from the other forever."""
    bits = 0
    for k in range(N_MOVES):
        j = nbrs[cell, k]
        if j < 0:
            continue
        if occ[j]:
            bits |= 1 << k
            continue
        if robot == 0:
            continue
        for q in range(N_MOVES):
            jj = nbrs[j, q]
            if jj >= 0 and 0 <= robot_at[jj] < robot:
                bits |= 1 << k
                break
    return bits


@inlined
def allowed_mask(static_mask: np.ndarray, cell: int, bits: int, last_action: int, dynamic_mask: bool,
                 no_reversal: bool, reverse: np.ndarray, masks: np.ndarray, i: int) -> None:
    """The moves robot i on `cell` may choose from, into `masks[i]`: the static mask; then, while
    another action stays open, no contested cell (`bits`); and, while another directional move stays
    open, no undoing of `last_action` (-1: none). With a fifth action (waiting, always open) the
    dynamic mask therefore always applies, and a wait is no alternative to a needed reversal: a
    robot in a dead end backs out at once, as with four actions. `reverse` of a wait is -1, so
    after a wait no move is forbidden."""
    n = static_mask.shape[1]
    for a in range(n):
        masks[i, a] = static_mask[cell, a]
    if dynamic_mask and n > N_MOVES and not bits:
        masks[i, N_MOVES] = 0  # nothing contested: nothing to wait for
    if dynamic_mask and bits:
        open_moves = 0
        for a in range(n):
            if static_mask[cell, a] and not (bits >> a) & 1:
                open_moves += 1
        if open_moves:
            for a in range(n):
                if (bits >> a) & 1:
                    masks[i, a] = 0
    if no_reversal and last_action >= 0:
        back = reverse[last_action]
        if back >= 0 and masks[i, back]:
            total = 0
            for a in range(min(n, N_MOVES)):
                total += masks[i, a]
            if total > 1:
                masks[i, back] = 0


@njit(cache=True)
def allowed_mask_entry(static: np.ndarray, bits: int, last_action: int, dynamic_mask: bool, no_reversal: bool,
                       reverse: np.ndarray, out: np.ndarray) -> None:
    """`allowed_mask` for one static mask row into `out` (entry point)."""
    allowed_mask(static.reshape(1, static.size), 0, bits, last_action, dynamic_mask, no_reversal, reverse,
                 out.reshape(1, out.size), 0)


@inlined
def observe(nbrs: np.ndarray, static_mask: np.ndarray, reverse: np.ndarray, n_dest: int, pos: np.ndarray,
            leg: np.ndarray, legs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, i: int, last_action: int,
            with_occ: bool, need_bits: bool, use_mask: bool, dynamic_mask: bool, no_reversal: bool,
            masks: np.ndarray) -> Any:
    """Robot i's Q-table row (`warehouse.encoding`) and, in `masks[i]`, the moves it may choose from."""
    cell = pos[i]
    state = cell * n_dest + legs[i, leg[i]]
    bits = contested_bits(nbrs, occ, robot_at, cell, i) if need_bits else 0
    if with_occ:
        state = state * N_BITS_STATES + bits
    if use_mask:
        allowed_mask(static_mask, cell, bits, last_action, dynamic_mask, no_reversal, reverse, masks, i)
    else:
        for a in range(masks.shape[1]):
            masks[i, a] = 1
    return state


@inlined
def local_view(blocked: np.ndarray, robot_at: np.ndarray, human_occ: np.ndarray, width: int, height: int,
               cell: int, i: int, goal: int, views: np.ndarray, row_out: int) -> None:
    """Robot i's local view (on `cell`, heading to cell `goal`) into ``views[row_out]`` ((4, k, k)):
    channel 0 off the grid or a shelf, 1 another robot on the floor, 2 a human, 3 the destination."""
    radius = (views.shape[2] - 1) // 2
    row, col = cell // width, cell % width
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            rr, cc = row + dr, col + dc
            vr, vc = dr + radius, dc + radius
            if rr < 0 or rr >= height or cc < 0 or cc >= width:
                views[row_out, 0, vr, vc] = 1
                views[row_out, 1, vr, vc] = 0
                views[row_out, 2, vr, vc] = 0
                views[row_out, 3, vr, vc] = 0
                continue
            c = rr * width + cc
            views[row_out, 0, vr, vc] = 1 if blocked[c] else 0
            other = robot_at[c]
            views[row_out, 1, vr, vc] = 1 if (other >= 0 and other != i) else 0
            views[row_out, 2, vr, vc] = 1 if human_occ[c] > 0 else 0
            views[row_out, 3, vr, vc] = 1 if c == goal else 0


@inlined
def robot_row(nbrs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray, pos: np.ndarray, leg: np.ndarray,
              legs: np.ndarray, n_dest: int, with_occ: bool, i: int) -> tuple[int, int, int]:
    """Robot i's Q-table row (`warehouse.encoding`), its contested bits and its destination index."""
    cell = pos[i]
    dest = legs[i, leg[i]]
    b = contested_bits(nbrs, occ, robot_at, cell, i)
    state = cell * n_dest + dest
    if with_occ:
        state = state * N_BITS_STATES + b
    return state, b, dest


@inlined
def observe_all(nbrs: np.ndarray, static_mask: np.ndarray, dest_cells: np.ndarray, blocked: np.ndarray,
                pos: np.ndarray, leg: np.ndarray, legs: np.ndarray, occ: np.ndarray, robot_at: np.ndarray,
                human_occ: np.ndarray, width: int, with_occ: bool, states: np.ndarray, masks: np.ndarray,
                bits: np.ndarray, dests: np.ndarray, views: np.ndarray) -> None:
    """Every robot's observation (those off the floor too: of the cell they left from): its state row
    (`warehouse.encoding`), static mask, contested bits, destination index and, when ``views`` has
    a row per robot, its local view (`local_view`)."""
    n_dest = dest_cells.size
    height = nbrs.shape[0] // width
    for i in range(pos.size):
        cell = pos[i]
        state, b, dest = robot_row(nbrs, occ, robot_at, pos, leg, legs, n_dest, with_occ, i)
        states[i] = state
        bits[i] = b
        dests[i] = dest
        for a in range(masks.shape[1]):
            masks[i, a] = static_mask[cell, a]
        if views.shape[0]:
            local_view(blocked, robot_at, human_occ, width, height, cell, i, dest_cells[dest], views, i)


OBS_STATE, OBS_BITS, OBS_DEST, OBS_DELIVERIES, OBS_COLLISIONS, OBS_STEPS, OBS_OUTCOME, OBS_LEG, OBS_ROW, \
    OBS_COL, OBS_ACTIVE, OBS_CELL = range(12)
"""Columns of `observe_robots`' integer rows (`OBS_ROW`, `OBS_COL`: the robot's cell; `OBS_CELL`: the
same cell as a flat index)."""
N_OBS_INTS = 12
STEPPED, OUT_OF_TIME, SOMEONE_LEFT, HUMANS_RAN_OUT = 0, 1, 2, 4
"""`step_observe`'s result bits (a negative result: the move of row ``-result - 1`` is no action)."""


@inlined
def obs_ints_row(s: State, ints: np.ndarray, k: int, i: int, cell: int, width: int, state: int, b: int,
                 dest: int) -> None:
    """Row k of `observe_robots`' integers for robot i on `cell` (its state, bits and destination given)."""
    ints[k, OBS_STATE] = state
    ints[k, OBS_BITS] = b
    ints[k, OBS_DEST] = dest
    ints[k, OBS_DELIVERIES] = s.deliveries[i]
    ints[k, OBS_COLLISIONS] = s.collisions[i]
    ints[k, OBS_STEPS] = s.steps[i]
    ints[k, OBS_OUTCOME] = s.outcome[i]
    ints[k, OBS_LEG] = s.leg[i]
    ints[k, OBS_ROW] = cell // width
    ints[k, OBS_COL] = cell % width
    ints[k, OBS_ACTIVE] = 1 if s.active[i] else 0
    ints[k, OBS_CELL] = cell


@inlined
def observe_rows(g: Grid, s: State, width: int, with_occ: bool, which: np.ndarray, n: int,
                 ints: np.ndarray, masks: np.ndarray, views: np.ndarray) -> None:
    """Rows 0 … n-1 of `observe_robots`."""
    nbrs, static_mask, dest_cells, blocked = g.nbrs, g.static_mask, g.dest_cells, g.blocked
    pos, leg, legs, occ, robot_at, human_occ = s.pos, s.leg, s.legs, s.occ, s.robot_at, s.human_occ
    n_dest = dest_cells.size
    height = nbrs.shape[0] // width
    for k in range(n):
        i = which[k]
        cell = pos[i]
        state, b, dest = robot_row(nbrs, occ, robot_at, pos, leg, legs, n_dest, with_occ, i)
        obs_ints_row(s, ints, k, i, cell, width, state, b, dest)
        for a in range(masks.shape[1]):
            masks[k, a] = static_mask[cell, a]
        local_view(blocked, robot_at, human_occ, width, height, cell, i, dest_cells[dest], views, k)


@hot
def observe_robots(g: Grid, s: State, width: int, with_occ: bool, which: np.ndarray, count: np.ndarray,
                   ints: np.ndarray, masks: np.ndarray, views: np.ndarray) -> None:
    """Row k, for robot ``which[k]`` (k < ``count[0]``): its observation (`observe_all`: ``views[k]``,
    ``masks[k]``) and, in ``ints[k]``, the `OBS_STATE` ... `OBS_CELL` columns (entry point)."""
    observe_rows(g, s, width, with_occ, which, count[0], ints, masks, views)


@hot
def step_observe(g: Grid, s: State, actions: np.ndarray, hr: Rng, width: int, with_occ: bool, which: np.ndarray,
                 count: np.ndarray, moves: np.ndarray, ints: np.ndarray, rewards: np.ndarray, gone: np.ndarray,
                 masks: np.ndarray, views: np.ndarray) -> int:
    """One tick of the PettingZoo env (entry point): robot ``which[k]`` takes action ``moves[k]``
    (k < ``count[0]``; the others keep ``actions``, ignored off the floor), `step`, then
    `observe_robots`' rows of the same robots, their rewards in ``rewards[k]`` and, in ``gone[k]``,
    whether they left the floor. Then ``which`` and ``count`` keep only the robots still on it.

    Returns the `STEPPED` … `HUMANS_RAN_OUT` bits, or ``-k - 1`` (and changes nothing) when
    ``moves[k]`` is not an action."""
    return step_rows(g, s, actions, hr, width, with_occ, which, count, moves, ints, rewards, gone, masks, views)


@hot
def step_observe_flat(g: Grid, s: State, actions: np.ndarray, hr: Rng, width: int, with_occ: bool,
                      which: np.ndarray, count: np.ndarray, moves: np.ndarray, ints: np.ndarray, rewards: np.ndarray,
                      gone: np.ndarray, cell_positions: np.ndarray, dest_positions: np.ndarray, at: np.ndarray,
                      out: np.ndarray) -> int:
    """`step_observe` with the same robots' flat observations in ``out[k]`` instead of views and masks
    (`observe_flat_rows`; the time field is the ticks after the step over the step limit): the
    PettingZoo env's tick with ``observation="flat"`` in one call (entry point)."""
    return step_flat_rows(g, s, actions, hr, width, with_occ, which, count, moves, ints, rewards, gone,
                          cell_positions, dest_positions, at, out)


@inlined
def step_flat_rows(g: Grid, s: State, actions: np.ndarray, hr: Rng, width: int, with_occ: bool,
                   which: np.ndarray, count: np.ndarray, moves: np.ndarray, ints: np.ndarray, rewards: np.ndarray,
                   gone: np.ndarray, cell_positions: np.ndarray, dest_positions: np.ndarray, at: np.ndarray,
                   out: np.ndarray) -> int:
    """The body of `step_observe_flat`."""
    n = count[0]
    if not step_start(g, s, actions, hr, which, n, moves):
        return step_refused(g, n, moves)
    observe_flat_rows(g, s, width, with_occ, which, n, ints, s.t[0] / g.max_steps, cell_positions,
                      dest_positions, at, out)
    return step_end(g, s, hr, which, count, rewards, gone)


@inlined
def step_rows(g: Grid, s: State, actions: np.ndarray, hr: Rng, width: int, with_occ: bool, which: np.ndarray,
              count: np.ndarray, moves: np.ndarray, ints: np.ndarray, rewards: np.ndarray, gone: np.ndarray,
              masks: np.ndarray, views: np.ndarray) -> int:
    """The body of `step_observe`."""
    n = count[0]
    if not step_start(g, s, actions, hr, which, n, moves):
        return step_refused(g, n, moves)
    observe_rows(g, s, width, with_occ, which, n, ints, masks, views)
    return step_end(g, s, hr, which, count, rewards, gone)


@inlined
def step_start(g: Grid, s: State, actions: np.ndarray, hr: Rng, which: np.ndarray, n: int,
               moves: np.ndarray) -> bool:
    """The tick of `step_observe` (robot ``which[k]`` takes ``moves[k]``), if every move is an action."""
    n_actions = g.nbrs.shape[1]
    for k in range(n):
        if moves[k] >= n_actions:
            return False
    for k in range(n):
        actions[which[k]] = moves[k]
    episode_tick(g, s, actions, hr)
    return True


@inlined
def step_refused(g: Grid, n: int, moves: np.ndarray) -> int:
    """``-k - 1`` for the first ``moves[k]`` that is not an action."""
    n_actions = g.nbrs.shape[1]
    for k in range(n):
        if moves[k] >= n_actions:
            return -k - 1
    return -1


@inlined
def step_end(g: Grid, s: State, hr: Rng, which: np.ndarray, count: np.ndarray, rewards: np.ndarray,
             gone: np.ndarray) -> int:
    """After the tick and the observations: rewards, leaving flags, ``which``/``count`` cut to the robots
    still on the floor, and the `STEPPED` … `HUMANS_RAN_OUT` bits."""
    n = count[0]
    result = STEPPED
    if s.t[0] >= g.max_steps:
        result |= OUT_OF_TIME
    if hr.st[0] > hr.raw.size:
        result |= HUMANS_RAN_OUT
    left = 0
    for k in range(n):
        i = which[k]
        rewards[k] = s.rewards[i]
        gone[k] = not s.active[i]
        if s.active[i]:
            which[k - left] = i
        else:
            left += 1
    if left:
        result |= SOMEONE_LEFT
        count[0] = n - left
    return result


@inlined
def reset_which(g: Grid, s: State, r: Rng, random_starts: bool, which: np.ndarray, count: np.ndarray) -> int:
    """`reset`, then ``which`` and ``count`` set to the robots on the floor; returns how many there are."""
    reset(g, s, r, random_starts)
    n = 0
    for i in range(s.active.size):
        if s.active[i]:
            which[n] = i
            n += 1
    count[0] = n
    return n


@hot
def reset_observe(g: Grid, s: State, r: Rng, random_starts: bool, width: int, with_occ: bool, which: np.ndarray,
                  count: np.ndarray, ints: np.ndarray, masks: np.ndarray, views: np.ndarray) -> int:
    """The PettingZoo env's reset in one call (entry point): `reset`, then ``which[:count[0]]`` the
    robots on the floor and their `observe_robots` rows; returns ``count[0]``."""
    n = reset_which(g, s, r, random_starts, which, count)
    observe_rows(g, s, width, with_occ, which, n, ints, masks, views)
    return n


@hot
def reset_observe_flat(g: Grid, s: State, r: Rng, random_starts: bool, width: int, with_occ: bool,
                       which: np.ndarray, count: np.ndarray, ints: np.ndarray, cell_positions: np.ndarray,
                       dest_positions: np.ndarray, at: np.ndarray, out: np.ndarray) -> int:
    """`reset_observe` with the robots' flat observations in ``out[k]`` (`observe_flat_rows`, time 0)
    instead of views and masks: the env's reset with ``observation="flat"`` in one call (entry point)."""
    n = reset_which(g, s, r, random_starts, which, count)
    observe_flat_rows(g, s, width, with_occ, which, n, ints, 0.0, cell_positions, dest_positions, at, out)
    return n


FLAT_MASK, FLAT_CONTESTED, FLAT_POSITION, FLAT_OFFSET, FLAT_DESTINATION, FLAT_LEG, FLAT_TIME, FLAT_RADIUS = range(8)
"""Entries of the `flat_arrays` / `observe_flat_rows` ``at`` array: the first element of each field after
the local view (`warehouse.observation.FlatLayout.start`), then the view radius."""


@inlined
def flat_row(out: np.ndarray, k: int, views: np.ndarray, masks: np.ndarray, bits: int, cell: int, dest: int,
             leg: int, time: float, cell_positions: np.ndarray, dest_positions: np.ndarray,
             at: np.ndarray) -> None:
    """Row k of a flat observation block (`warehouse.observation`'s layout) from robot k's view,
    mask, contested bits, flat cell, destination index, leg and time."""
    v = 0
    for c in range(views.shape[1]):
        for r in range(views.shape[2]):
            for q in range(views.shape[3]):
                out[k, v] = views[k, c, r, q]
                v += 1
    m = at[FLAT_MASK]
    for a in range(masks.shape[1]):
        out[k, m + a] = masks[k, a]
    flat_rest(out, k, bits, cell, dest, leg, time, cell_positions, dest_positions, at)


@inlined
def flat_rest(out: np.ndarray, k: int, bits: int, cell: int, dest: int, leg: int, time: float,
              cell_positions: np.ndarray, dest_positions: np.ndarray, at: np.ndarray) -> None:
    """The fields of row k after the local view and the action mask (`FLAT_CONTESTED` on)."""
    b = at[FLAT_CONTESTED]
    for j in range(b, out.shape[1]):
        out[k, j] = 0.0
    for d in range(4):
        out[k, b + d] = (bits >> d) & 1
    p, o = at[FLAT_POSITION], at[FLAT_OFFSET]
    row, col = cell_positions[cell, 0], cell_positions[cell, 1]
    out[k, p] = row
    out[k, p + 1] = col
    out[k, o] = dest_positions[dest, 0] - row  # float32 minus float32, as numpy computes it
    out[k, o + 1] = dest_positions[dest, 1] - col
    out[k, at[FLAT_DESTINATION] + dest] = 1.0
    out[k, at[FLAT_LEG] + leg] = 1.0
    out[k, at[FLAT_TIME]] = time


@inlined
def local_view_flat(blocked: np.ndarray, robot_at: np.ndarray, human_occ: np.ndarray, width: int, height: int,
                    cell: int, i: int, goal: int, radius: int, out: np.ndarray, row_out: int) -> None:
    """`local_view` written straight into a flat row, ``out[row_out, :4·k·k]`` (channel, view row,
    view column in C order; k = 2·radius + 1)."""
    k = 2 * radius + 1
    view_cells = k * k
    row, col = cell // width, cell % width
    v = 0
    for dr in range(-radius, radius + 1):
        rr = row + dr
        for dc in range(-radius, radius + 1):
            cc = col + dc
            if rr < 0 or rr >= height or cc < 0 or cc >= width:
                out[row_out, v] = 1.0
                out[row_out, view_cells + v] = 0.0
                out[row_out, 2 * view_cells + v] = 0.0
                out[row_out, 3 * view_cells + v] = 0.0
            else:
                c = rr * width + cc
                other = robot_at[c]
                out[row_out, v] = 1.0 if blocked[c] else 0.0
                out[row_out, view_cells + v] = 1.0 if (other >= 0 and other != i) else 0.0
                out[row_out, 2 * view_cells + v] = 1.0 if human_occ[c] > 0 else 0.0
                out[row_out, 3 * view_cells + v] = 1.0 if c == goal else 0.0
            v += 1


@inlined
def observe_flat_rows(g: Grid, s: State, width: int, with_occ: bool, which: np.ndarray, n: int, ints: np.ndarray,
                      time: float, cell_positions: np.ndarray, dest_positions: np.ndarray, at: np.ndarray,
                      out: np.ndarray) -> None:
    """`observe_rows`' integer rows, and the flat rows `flat_row` would make of its views and masks,
    written straight from the world (no view or mask block in between)."""
    nbrs, static_mask, dest_cells, blocked = g.nbrs, g.static_mask, g.dest_cells, g.blocked
    pos, leg, legs, occ, robot_at, human_occ = s.pos, s.leg, s.legs, s.occ, s.robot_at, s.human_occ
    n_dest = dest_cells.size
    height = nbrs.shape[0] // width
    m = at[FLAT_MASK]
    radius = at[FLAT_RADIUS]
    n_actions = at[FLAT_CONTESTED] - m
    for k in range(n):
        i = which[k]
        cell = pos[i]
        state, b, dest = robot_row(nbrs, occ, robot_at, pos, leg, legs, n_dest, with_occ, i)
        obs_ints_row(s, ints, k, i, cell, width, state, b, dest)
        local_view_flat(blocked, robot_at, human_occ, width, height, cell, i, dest_cells[dest], radius, out, k)
        for a in range(n_actions):
            out[k, m + a] = static_mask[cell, a]
        flat_rest(out, k, b, cell, dest, leg[i], time, cell_positions, dest_positions, at)


@hot
def flat_arrays(views: np.ndarray, masks: np.ndarray, bits: np.ndarray, cells: np.ndarray, dests: np.ndarray,
                legs: np.ndarray, times: np.ndarray, cell_positions: np.ndarray, dest_positions: np.ndarray,
                at: np.ndarray, out: np.ndarray) -> None:
    """Flat observation rows (`flat_row`) from one array per field (`warehouse.observation.flatten`, entry
    point)."""
    for k in range(out.shape[0]):
        flat_row(out, k, views, masks, bits[k], cells[k], dests[k], legs[k], times[k], cell_positions,
                 dest_positions, at)
