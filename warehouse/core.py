"""The compiled core: the warehouse's rules, the Q-learning episode loop and greedy play over arrays.

Everything that decides what happens when a robot moves lives here, once,
as numba kernels (``@njit(cache=True)``, compiled on first use and cached on
disk; ``NUMBA_DISABLE_JIT=1`` runs the same code as plain Python). The
classes around it only hold and wrap arrays: `warehouse.sim.WarehouseSim`
(the PettingZoo env, rendering), `warehouse.qlearning.run_episodes` (the
trainer, the evaluator), `warehouse.vec_env.WarehouseVecEnv` (N warehouses
at once) and `warehouse.fleet` (contested bits, allowed moves, the humans'
walk).

One kernel per rule family:

* `robot_moves`: each robot's target cell; shelves, walls and humans hit;
* `robot_collisions`: two robots entering one cell or swapping cells;
* `arrivals`: moves applied, arrivals, the delivery legs, rewards (eqs. 3.20–3.22);
* `human_walk`: the humans' seeded random walk;
* `contested_bits` and `allowed_mask`: the contested neighbours, the static
  and dynamic masks and the no-reversal rule;
* `world_tick`: one tick (the above in order, then the clock), called by
  `step`, `play` and the batched simulator alike;
* `reset_episode`: starts, destinations and goals;
* `observe_all`, `local_view`, `observe_robots`, `step_observe` (the PettingZoo env's tick and
  observations in one call): state rows, masks, contested
  bits and local views (the PettingZoo env and the batched simulator);
* `break_loop`, `break_wait`, `give_way_action`, `hold_back_action`: the rules of greedy play
  (loop breaking, wait breaking, giving way, holding back; evaluation only, never in training);
* `choose_action`, `q_update`, `best_value`, `play`: ε-greedy with
  random tie-breaks, eqs. 3.23/3.24, the ε/α schedules, the episode loop;
* `child_raw`, `children_raw`: the humans' child generators' raw outputs
  (`SeedSequence` spawning and PCG64 seeding, as numpy computes them).

Entry kernels (`hot`) compile without numba's reference counting and
allocate nothing; `compiled` hands a caller that always passes the same
arrays the compiled code itself, without the dispatcher's type resolution.

The number of actions is the width of the neighbour table (``Grid.nbrs``),
not a constant: the four moves come first (the contested bits and the
humans' walk use those); waiting, when configured
(`warehouse.sim.WarehouseConfig.wait`), is a fifth column that leads to the
robot's own cell. The rules need nothing else for it: a waiting robot's
target is its own cell, so a robot moving onto it is two robots entering one
cell (both crash), a swap needs two movers, humans never step onto a robot,
and the wait's reversal is -1 (none).

Random numbers. The kernels reproduce `numpy.random.Generator` (PCG64)
draw for draw: a `Rng` holds a block of the bit generator's raw 64-bit
outputs and the Generator's buffered 32-bit half, and `uniform`,
`integers` and `choice_no_replace` turn raw outputs into exactly the
numbers `Generator.random`, `Generator.integers` and
`Generator.choice(..., replace=False)` return. `RawStream` (Python) fills
the block from a Generator and puts the Generator back where the kernels
left it, so Python and compiled code can share one generator.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

import numpy as np
from llvmlite import ir as _llvm_ir
from numba import njit, types
from numba.core.typing import templates as _nb_templates
from numba.extending import intrinsic
from numba.np import arrayobj as _nb_arrayobj

N_MOVES = 4
"""Directional moves (up, down, left, right): the first columns of the action set."""
N_BITS_STATES = 16
"""Contested-neighbour patterns: one bit per directional move."""
RUNNING, SUCCESS, CRASH_STATIC, CRASH_HUMAN, CRASH_ROBOT = 0, 1, 2, 3, 4
LEG_PICK, LEG_DELIVER, LEG_RETURN = 0, 1, 2
STAGE_LIFELONG = 5
"""`Grid.stage` of the stage-4 world in lifelong mode (`WarehouseConfig.lifelong`)."""
DRAW_BLOCK = 2048
"""Uniforms fetched at a time by the learner's action stream (as the pure-Python loop's block)."""
MASK32 = np.uint64(0xFFFFFFFF)
SHIFT32 = np.uint64(32)
SHIFT11 = np.uint64(11)
TO_UNIT = 1.0 / 9007199254740992.0

inlined = njit(cache=True, inline="always")
"""A helper kernel: inlined into its callers (numba IR). A plain call to a small kernel with
branches and loops costs here tens of nanoseconds, more than its work."""
_F = TypeVar("_F", bound=Callable[..., Any])


def hot(fn: _F) -> _F:
    """An entry kernel compiled without numba's reference counting (NRT off): every array it touches
    comes from its arguments (no allocation inside; scratch space is passed in, e.g. `State.work`),
    so nothing needs counting, and the atomic increments and decrements numba would otherwise put
    around every array handed to an inlined helper (half the time of the episode loop) are gone.
    A kernel that allocates (``np.empty``, a copy, an array-to-array slice assignment) fails to
    compile here ("NRT required but not enabled").

    The helpers of greedy play's rules (`break_loop`, `break_wait`, `near_breaker`,
    `within_two_moves`, `hold_back_action`, `wanted_cell`, `give_way_action` and the give-way
    helpers) are `hot` kernels that `play` calls rather than `inlined` ones: they run in greedy
    evaluation only, where a call's cost is small beside the tick, and inlined they made `play`'s
    first compile 36 s instead of 21 s on this machine. `reset_episode` (once per episode) is one
    too: 21 s -> 16 s."""
    return njit(cache=True, _nrt=False)(fn)  # type: ignore[call-overload,no-any-return]


class Grid(NamedTuple):
    """The static part of one warehouse configuration (never written by a kernel)."""

    nbrs: np.ndarray
    """(cells, actions) int64: the cell each action leads to, -1 off the grid."""
    blocked: np.ndarray
    """(cells,) bool: shelves (from stage 2)."""
    human_forbidden: np.ndarray
    """(cells,) bool: cells humans never enter (shelves, desks)."""
    static_mask: np.ndarray
    """(cells, actions) int8: 1 where the action neither hits a shelf nor leaves the grid."""
    dest_cells: np.ndarray
    """(destinations,) int64: desks then goals."""
    floor: np.ndarray
    """(floor cells,) int64: cells that are not blocked, ascending."""
    starts: np.ndarray
    """(robot starts,) int64: the layout's robot start cells."""
    human_starts: np.ndarray
    """(humans,) int64: where the humans start."""
    desk_of: np.ndarray
    """(robots,) int64: each robot's desk (robot i mod desks)."""
    reverse: np.ndarray
    """(actions,) int64: the action undoing each action, -1 for none."""
    stage: int
    n_desks: int
    n_goals: int
    reward_k: float
    max_steps: int
    human_walk: bool
    human_move_prob: float
    random_starts: bool
    wait_cost: float
    """Reward subtracted for a wait (0: waiting costs time only through discounting)."""


class State(NamedTuple):
    """The mutable state of one episode, plus per-step scratch space."""

    pos: np.ndarray
    """(robots,) int64 flat cell (a robot that left keeps its last cell)."""
    active: np.ndarray
    """(robots,) bool: still on the floor."""
    leg: np.ndarray
    """(robots,) int64: index into `legs` of the current destination."""
    legs: np.ndarray
    """(robots, 3) int64: destinations (stage 4: desk, goal, desk; before: one destination)."""
    deliveries: np.ndarray
    collisions: np.ndarray
    steps: np.ndarray
    outcome: np.ndarray
    occ: np.ndarray
    """(cells,) int64: robots and humans per cell."""
    robot_at: np.ndarray
    """(cells,) int64: robot on the cell or -1."""
    human_occ: np.ndarray
    """(cells,) int64: humans per cell."""
    humans: np.ndarray
    """(humans,) int64 flat cells."""
    t: np.ndarray
    """(1,) int64: ticks so far."""
    rewards: np.ndarray
    """(robots,) float64: the last step's rewards."""
    targets: np.ndarray
    crashed: np.ndarray
    seen: np.ndarray
    mover_at: np.ndarray
    work: np.ndarray
    """(3 robots + 2 cells,) int64 scratch space of `reset_episode` and `robot_collisions`."""


class Rng(NamedTuple):
    """A position in a block of raw PCG64 outputs, and the learner's block of uniforms."""

    raw: np.ndarray
    """uint64 raw outputs of the bit generator."""
    st: np.ndarray
    """int64 [next raw index, has buffered 32-bit half, the half, ran out (1), next index into `block`]."""
    block: np.ndarray
    """float64 (DRAW_BLOCK,) uniforms of the learner's action stream."""


def new_state(n_robots: int, n_humans: int, n_cells: int) -> State:
    return State(
        pos=np.full(n_robots, -1, np.int64), active=np.zeros(n_robots, np.bool_),
        leg=np.zeros(n_robots, np.int64), legs=np.zeros((n_robots, 3), np.int64),
        deliveries=np.zeros(n_robots, np.int64), collisions=np.zeros(n_robots, np.int64),
        steps=np.zeros(n_robots, np.int64), outcome=np.zeros(n_robots, np.int64),
        occ=np.zeros(n_cells, np.int64), robot_at=np.full(n_cells, -1, np.int64),
        human_occ=np.zeros(n_cells, np.int64), humans=np.zeros(n_humans, np.int64),
        t=np.zeros(1, np.int64), rewards=np.zeros(n_robots, np.float64),
        targets=np.full(n_robots, -1, np.int64), crashed=np.zeros(n_robots, np.int64),
        seen=np.full(n_cells, -1, np.int64), mover_at=np.full(n_cells, -1, np.int64),
        work=np.zeros(3 * n_robots + 2 * n_cells, np.int64),
    )


def new_rng(raw: np.ndarray | None = None, has32: int = 0, half: int = 0) -> Rng:
    st = np.array([0, has32, half, 0, DRAW_BLOCK], dtype=np.int64)
    return Rng(raw if raw is not None else np.zeros(0, np.uint64), st, np.zeros(DRAW_BLOCK, np.float64))


# --------------------------------------------------------------------------- random numbers
# The kernels pass arrays as arguments, not NamedTuples: numba reference-counts an array taken
# out of a tuple on every use, which in a hot loop costs a hundred times the work itself. Only the
# entry points (`play`, `step`, `reset`, ...) unpack the tuples, once per call.
@inlined
def next64(raw: np.ndarray, st: np.ndarray) -> Any:
    """The next raw output. Past the end of the block the index keeps counting (`RawStream.check`
    raises) and the last output is repeated: a branch here would cost more than the draw."""
    p = st[0]
    st[0] = p + 1
    return raw[min(p, raw.size - 1)]


@inlined
def next32(raw: np.ndarray, st: np.ndarray) -> Any:
    """PCG64's 32-bit draw: the low half of a fresh output, then its buffered high half."""
    if st[1]:
        st[1] = 0
        return np.uint64(st[2])
    v = next64(raw, st)
    st[1] = 1
    st[2] = np.int64(v >> SHIFT32)
    return v & MASK32


@inlined
def uniform(raw: np.ndarray, st: np.ndarray) -> float:
    """`Generator.random()`: a float64 in [0, 1) from one raw output."""
    return float(next64(raw, st) >> SHIFT11) * TO_UNIT


@inlined
def integers(raw: np.ndarray, st: np.ndarray, n: int) -> Any:
    """`Generator.integers(n)` (n < 2**32): Lemire's bounded draw on 32-bit halves, as numpy does."""
    if n <= 1:
        return 0
    excl = np.uint64(n)
    m = next32(raw, st) * excl
    left = m & MASK32
    if left < excl:
        threshold = (MASK32 - np.uint64(n - 1)) % excl
        while left < threshold:
            m = next32(raw, st) * excl
            left = m & MASK32
    return np.int64(m >> SHIFT32)


@inlined
def choice_no_replace(raw: np.ndarray, st: np.ndarray, pop: int, size: int, out: np.ndarray) -> None:
    """`Generator.choice(pop, size, replace=False)` into `out[:size]` (Floyd's algorithm or a tail shuffle)."""
    choice_into(raw, st, pop, size, out, np.empty(pop, np.int64))


@inlined
def choice_into(raw: np.ndarray, st: np.ndarray, pop: int, size: int, out: np.ndarray, idx: np.ndarray) -> None:
    """`choice_no_replace` with `idx` (at least `pop` entries) as scratch space."""
    if pop > 10000 and size > pop // 50:
        for q in range(pop):
            idx[q] = q
        for i in range(pop - 1, max(pop - size, 1) - 1, -1):
            j = integers(raw, st, i + 1)
            idx[i], idx[j] = idx[j], idx[i]
        for q in range(size):
            out[q] = idx[pop - size + q]
        return
    for j in range(pop - size, pop):
        val = integers(raw, st, j + 1)
        k = j - pop + size
        for q in range(k):
            if out[q] == val:
                val = j
                break
        out[k] = val
    for i in range(size - 1, 0, -1):
        j = integers(raw, st, i + 1)
        out[i], out[j] = out[j], out[i]


@inlined
def block_uniform(raw: np.ndarray, st: np.ndarray, block: np.ndarray) -> Any:
    """The learner's stream: uniforms fetched DRAW_BLOCK at a time from the same raw outputs."""
    i = st[4]
    if i >= block.size:
        for k in range(block.size):
            block[k] = uniform(raw, st)
        i = 0
    st[4] = i + 1
    return block[i]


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


# --------------------------------------------------------------------------- one table for the arguments
# An entry kernel unboxes every array it is handed, one by one (about 9 ns each): the PettingZoo env's
# tick passes ~45 (the `Grid`, `State` and `Rng` tuples, its own buffers), which costs as much as the
# tick's work at a few robots. The `*_at` entry kernels take them as one table instead (`pointer_table`:
# each array's address and shape, made once) and rebuild the same arrays, views of the same memory, in
# the kernel (`array_at`); then they run the same inlined bodies as the kernels they stand for.
_signature: Callable[..., Any] = _nb_templates.signature
# numba's own `carray` code: an internal of numba (0.60-0.68 have it); where a numba lacks it the env
# steps through the plain kernels (`ARGUMENT_TABLES` False), slower but the same.
_np_cfarray: Callable[..., Any] | None = getattr(_nb_arrayobj, "np_cfarray", None)
_c_pointer: Callable[..., Any] = types.CPointer
_uni_tuple: Callable[..., Any] = types.UniTuple


def _array_at(typingctx: Any, address: Any, shape: Any, dtype: Any) -> Any:
    """`array_at`'s typing and code: the C-contiguous array of `dtype` and `shape` (an int or a tuple) whose data starts at `address`
    (an int64 from `pointer_table`): a view of memory someone else owns, nothing allocated or counted."""
    if isinstance(dtype, types.DType):
        item = dtype.dtype
    elif isinstance(dtype, types.NumberClass):
        item = dtype.instance_type
    else:
        return None
    ndim = len(shape) if isinstance(shape, types.BaseTuple) else 1
    array = types.Array(item, ndim, "C")
    pointer = _c_pointer(item)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        data = builder.inttoptr(args[0], context.get_value_type(pointer))
        assert _np_cfarray is not None  # `ARGUMENT_TABLES` keeps the `*_at` kernels from compiling without it
        return _np_cfarray(context, builder, _signature(array, pointer, sig.args[1]), [data, args[1]])

    return _signature(array, address, shape, dtype), codegen


array_at: Callable[..., Any] = intrinsic(_array_at)
"""``array_at(address, shape, dtype)`` in a kernel: the array at `address` (`_array_at`)."""


GRID_ARRAYS = ("nbrs", "blocked", "human_forbidden", "static_mask", "dest_cells", "floor", "starts",
               "human_starts", "desk_of", "reverse")
"""The `Grid` fields that are arrays, in order (the rest are its scalars)."""
_TABLE_DTYPES = (
    # Grid
    np.int64, np.bool_, np.bool_, np.int8, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64,
    # State
    np.int64, np.bool_, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64,
    np.int64, np.int64, np.int64, np.float64, np.int64, np.int64, np.int64, np.int64, np.int64,
    # actions, then the humans' Rng
    np.int64, np.uint64, np.int64, np.float64,
    # which, count, moves, ints, rewards, gone
    np.int64, np.int64, np.uint8, np.int64, np.float64, np.bool_,
)
"""The dtype of every row of a step table (`step_table`), before its last arrays."""
_AT_STEP = len(_TABLE_DTYPES)
"""The first row of a step table after ``gone``: the flat form's three arrays, or the Dict form's masks."""


@inlined
def grid_at(t: np.ndarray, f: np.ndarray) -> Grid:
    """The `Grid` of table rows 0–9 (`GRID_ARRAYS`) and scalars ``f[0:9]``."""
    return Grid(array_at(t[0, 0], (t[0, 1], t[0, 2]), np.int64), array_at(t[1, 0], t[1, 1], np.bool_),
                array_at(t[2, 0], t[2, 1], np.bool_), array_at(t[3, 0], (t[3, 1], t[3, 2]), np.int8),
                array_at(t[4, 0], t[4, 1], np.int64), array_at(t[5, 0], t[5, 1], np.int64),
                array_at(t[6, 0], t[6, 1], np.int64), array_at(t[7, 0], t[7, 1], np.int64),
                array_at(t[8, 0], t[8, 1], np.int64), array_at(t[9, 0], t[9, 1], np.int64),
                int(f[0]), int(f[1]), int(f[2]), f[3], int(f[4]), f[5] != 0.0, f[6], f[7] != 0.0, f[8])


@inlined
def ints_at(t: np.ndarray, k: int) -> Any:
    """Table row k as a 1-D int64 array."""
    return array_at(t[k, 0], t[k, 1], np.int64)


@inlined
def state_at(t: np.ndarray) -> State:
    """The `State` of table rows 10–28."""
    return State(ints_at(t, 10), array_at(t[11, 0], t[11, 1], np.bool_), ints_at(t, 12),
                 array_at(t[13, 0], (t[13, 1], t[13, 2]), np.int64), ints_at(t, 14), ints_at(t, 15), ints_at(t, 16),
                 ints_at(t, 17), ints_at(t, 18), ints_at(t, 19), ints_at(t, 20), ints_at(t, 21), ints_at(t, 22),
                 array_at(t[23, 0], t[23, 1], np.float64), ints_at(t, 24), ints_at(t, 25), ints_at(t, 26),
                 ints_at(t, 27), ints_at(t, 28))


@inlined
def rng_at(t: np.ndarray) -> Rng:
    """The humans' `Rng` of table rows 30–32."""
    return Rng(array_at(t[30, 0], t[30, 1], np.uint64), ints_at(t, 31), array_at(t[32, 0], t[32, 1], np.float64))


@hot
def step_observe_flat_at(t: np.ndarray, f: np.ndarray, out: np.ndarray) -> int:
    """`step_observe_flat` with all its arguments but `out` in one table (`step_table`): the same tick."""
    return step_flat_rows(grid_at(t, f), state_at(t), ints_at(t, 29), rng_at(t), int(f[9]), f[10] != 0.0,
                          ints_at(t, 33), ints_at(t, 34), array_at(t[35, 0], t[35, 1], np.uint8),
                          array_at(t[36, 0], (t[36, 1], t[36, 2]), np.int64), array_at(t[37, 0], t[37, 1], np.float64),
                          array_at(t[38, 0], t[38, 1], np.bool_),
                          array_at(t[39, 0], (t[39, 1], t[39, 2]), np.float32),
                          array_at(t[40, 0], (t[40, 1], t[40, 2]), np.float32), ints_at(t, 41), out)


@hot
def step_observe_at(t: np.ndarray, f: np.ndarray, views: np.ndarray) -> int:
    """`step_observe` with all its arguments but `views` in one table (`step_table`): the same tick."""
    return step_rows(grid_at(t, f), state_at(t), ints_at(t, 29), rng_at(t), int(f[9]), f[10] != 0.0,
                     ints_at(t, 33), ints_at(t, 34), array_at(t[35, 0], t[35, 1], np.uint8),
                     array_at(t[36, 0], (t[36, 1], t[36, 2]), np.int64), array_at(t[37, 0], t[37, 1], np.float64),
                     array_at(t[38, 0], t[38, 1], np.bool_), array_at(t[39, 0], (t[39, 1], t[39, 2]), np.int8),
                     views)


def step_table(call: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The table and scalars `step_observe_flat_at` / `step_observe_at` take for the arguments `call` of
    `step_observe_flat` / `step_observe` but the last (the tick's fresh block): ``(t, f)``, t one row
    per array (address, first and second dimension), f the scalars as float64.

    The kernels read and write the arrays of `call` through it: the caller keeps `call` (and so every
    array) alive as long as it uses the table, and never calls with a table whose arrays were replaced.
    Raises TypeError unless every array has the dtype the kernels assume and is C-contiguous."""
    g, s, actions, hr, width, with_occ, *tail = call
    arrays = [*(getattr(g, name) for name in GRID_ARRAYS), *s, actions, *hr, *tail]
    flat = len(tail) == 9
    dtypes = (*_TABLE_DTYPES, *((np.float32, np.float32, np.int64) if flat else (np.int8,)))
    if len(arrays) != len(dtypes):
        raise TypeError(f"step_table: expected {len(dtypes)} arrays, got {len(arrays)}")
    t = np.zeros((len(arrays), 3), np.int64)
    for k, (a, dtype) in enumerate(zip(arrays, dtypes, strict=True)):
        if not isinstance(a, np.ndarray) or a.dtype != dtype or not a.flags.c_contiguous or a.ndim > 2:
            raise TypeError(f"step_table: argument row {k} is not a C-contiguous {np.dtype(dtype)} array of at most "
                            f"2 dimensions")
        t[k, 0] = a.ctypes.data
        t[k, 1:1 + a.ndim] = a.shape
    scalars = [g.stage, g.n_desks, g.n_goals, g.reward_k, g.max_steps, g.human_walk, g.human_move_prob,
               g.random_starts, g.wait_cost, width, with_occ]
    return t, np.array(scalars, np.float64)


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


# --------------------------------------------------------------------------- learning
# Rows are addressed as (tables, table, state) and masks as (masks, robot), not as views:
# a view costs a reference-count round trip.
@inlined
def choose_action(tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int, epsilon: float,
                  explore: bool, raw: np.ndarray, st: np.ndarray, block: np.ndarray) -> int:
    """ε-greedy over the allowed actions; greedy ties broken at random; no allowed action: any action."""
    n = masks.shape[1]
    action = -1
    if explore and block_uniform(raw, st, block) < epsilon:
        count = 0
        for a in range(n):
            count += masks[i, a]
        if count == 0:
            action = int(block_uniform(raw, st, block) * n)
        else:
            pick = int(block_uniform(raw, st, block) * count)
            for a in range(n):
                if masks[i, a]:
                    if pick == 0:
                        action = a
                        break
                    pick -= 1
    else:
        best, ties, first = _best(tables, tab, row, masks, i)
        if ties == 0:
            action = int(block_uniform(raw, st, block) * n)
        elif ties == 1:
            action = first
        else:
            action = _tie(tables, tab, row, masks, i, best, int(block_uniform(raw, st, block) * ties))
    return action


@inlined
def greedy_action(tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int, raw: np.ndarray,
                  st: np.ndarray) -> int:
    """Arg-max over the allowed actions, ties broken by `Generator.integers(ties)` (the served
    fleet's draw); no allowed action: any action."""
    best, ties, first = _best(tables, tab, row, masks, i)
    action = first
    if ties == 0:
        action = integers(raw, st, masks.shape[1])
    elif ties > 1:
        action = _tie(tables, tab, row, masks, i, best, integers(raw, st, ties))
    return action


@njit(cache=True)
def greedy_row(row: np.ndarray, mask: np.ndarray, raw: np.ndarray, st: np.ndarray) -> int:
    """`greedy_action` for one row and mask (entry point)."""
    return greedy_action(row.reshape(1, 1, row.size), 0, 0, mask.reshape(1, mask.size), 0, raw, st)


@inlined
def _best(tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int) -> tuple[float, int, int]:
    """(best allowed value, how many allowed actions have it, the first of them)."""
    best = -np.inf
    ties = 0
    first = -1
    for a in range(masks.shape[1]):
        if not masks[i, a]:
            continue
        v = float(tables[tab, row, a])
        if v > best:
            best = v
            ties = 1
            first = a
        elif v == best:
            ties += 1
    return best, ties, first


@inlined
def _tie(tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int, best: float, pick: int) -> int:
    """The `pick`-th (0-based) allowed action whose value is `best`."""
    found = -1
    for a in range(masks.shape[1]):
        if masks[i, a] and tables[tab, row, a] == best:
            if pick == 0:
                found = a
                break
            pick -= 1
    return found


@inlined
def best_value(tables: np.ndarray, tab: int, row: int, masks: np.ndarray, i: int) -> float:
    """max over the allowed actions of the row (all of them when none is allowed)."""
    best = -np.inf
    found = False
    n = masks.shape[1]
    for a in range(n):
        if masks[i, a] and (not found or tables[tab, row, a] > best):
            best = float(tables[tab, row, a])
            found = True
    if not found:
        best = float(tables[tab, row, 0])
        for a in range(1, n):
            if tables[tab, row, a] > best:
                best = float(tables[tab, row, a])
    return best


@njit(cache=True)
def best_value_row(row: np.ndarray, mask: np.ndarray) -> float:
    """`best_value` for one row and mask (entry point)."""
    return best_value(row.reshape(1, 1, row.size), 0, 0, mask.reshape(1, mask.size), 0)


@inlined
def q_update(tables: np.ndarray, tab: int, s: int, a: int, reward: float, target: float, terminal: bool,
             alpha: float, gamma: float) -> None:
    """Eq. 3.23 (the episode goes on: bootstrap on `target`) or eq. 3.24 (`terminal`)."""
    old = float(tables[tab, s, a])
    if terminal:
        tables[tab, s, a] = (1.0 - alpha) * old + alpha * reward
    else:
        tables[tab, s, a] = (1.0 - alpha) * old + alpha * (reward + gamma * target)


@njit(cache=True)
def q_update_table(q: np.ndarray, s: int, a: int, reward: float, target: float, terminal: bool,
                   alpha: float, gamma: float) -> None:
    """`q_update` on one (states, actions) table (entry point)."""
    q_update(q.reshape(1, q.shape[0], q.shape[1]), 0, s, a, reward, target, terminal, alpha, gamma)


class Learner(NamedTuple):
    """The learner's switches and per-robot working arrays."""

    with_occ: bool
    need_bits: bool
    use_mask: bool
    dynamic_mask: bool
    no_reversal: bool
    gamma: float
    table_of: np.ndarray
    """(robots,) int64: the table each robot reads and updates."""
    states: np.ndarray
    masks: np.ndarray
    """(robots, actions) int8."""
    last: np.ndarray
    actions: np.ndarray
    legs_before: np.ndarray
    was_live: np.ndarray
    loop_break: int
    """Greedy play only: a robot about to enter a cell it has entered this many times this leg takes
    the allowed move to its least-visited neighbour instead (`break_loop`); 0: off."""
    visits: np.ndarray
    """(robots, cells) int64: cells entered since the robot's leg began ((robots, 1) when off)."""
    loops_broken: np.ndarray
    """(1,) int64: moves replaced by `break_loop` in the current episode."""
    dest_dist: np.ndarray
    """(destinations, cells) int64: shortest-path steps to each destination (-1: unreachable;
    (1, 1) when loop and wait breaking are off)."""
    wait_break: int
    """Greedy play only: a robot whose greedy choice is the wait after this many waits in a row takes
    its best allowed move instead, when it has one (`break_wait`); 0: off."""
    waited: np.ndarray
    """(robots,) int64: the waits each robot made in a row, up to its last tick."""
    waits_broken: np.ndarray
    """(1,) int64: waits replaced by `break_wait` in the current episode."""
    broke: np.ndarray
    """(robots,) bool: the robot's wait was replaced on the current tick."""
    give_way: int
    """Greedy play only: two robots facing each other (each one's next cell on its shortest route is
    the other's cell) after this many waits in a row: one of them gives way (`give_way_action`); 0: off."""
    yield_to: np.ndarray
    """(robots,) int64: the robot this one is giving way to, -1 none."""
    yielders: np.ndarray
    """(robots,) int64: how many robots are giving way to this one."""
    gw_ticks: np.ndarray
    """(robots,) int64: ticks since the robot began giving way."""
    gw_cap: np.ndarray
    """(robots,) int64: the most ticks its giving way may last."""
    gw_from: np.ndarray
    """(robots,) int64: the robot that asked it to give way in turn (-1: it met the other robot itself)."""
    gave_way: np.ndarray
    """(1,) int64: robots that began giving way in the current episode."""
    gw_cells: np.ndarray
    """(5, cells) int64 scratch of `give_way_action`: path marks, search marks, queue, parents, depths
    ((5, 1) when off)."""
    gw_stamp: np.ndarray
    """(2,) int64: the last stamps written into the path and search marks."""
    hold_back: int
    """Greedy play only: a robot whose greedy move brings it no nearer its destination, while the wait is
    open (a neighbour contested), waits instead unless it has waited this many ticks in a row
    (`hold_back_action`); 0: off."""
    held_back: np.ndarray
    """(1,) int64: moves replaced by a wait by `hold_back_action` in the current episode."""


def new_learner(n_robots: int, n_actions: int, table_of: np.ndarray, *, with_occ: bool, need_bits: bool,
                use_mask: bool, dynamic_mask: bool, no_reversal: bool, gamma: float, loop_break: int = 0,
                n_cells: int = 1, dest_dist: np.ndarray | None = None, wait_break: int = 0,
                give_way: int = 0, hold_back: int = 0) -> Learner:
    need_dist = loop_break > 0 or wait_break > 0 or give_way > 0 or hold_back > 0
    if need_dist and (dest_dist is None or dest_dist.shape[1] != n_cells):
        raise ValueError("loop_break, wait_break, give_way, hold_back: need dest_dist, (destinations, n_cells) "
                         "shortest-path steps")
    return Learner(
        with_occ, need_bits, use_mask, dynamic_mask, no_reversal, gamma,
        np.asarray(table_of, np.int64), np.zeros(n_robots, np.int64), np.zeros((n_robots, n_actions), np.int8),
        np.full(n_robots, -1, np.int64), np.zeros(n_robots, np.int64), np.zeros(n_robots, np.int64),
        np.zeros(n_robots, np.bool_), int(loop_break),
        np.zeros((n_robots, n_cells if loop_break > 0 else 1), np.int64), np.zeros(1, np.int64),
        np.asarray(dest_dist, np.int64) if need_dist and dest_dist is not None else np.zeros((1, 1), np.int64),
        int(wait_break), np.zeros(n_robots, np.int64), np.zeros(1, np.int64), np.zeros(n_robots, np.bool_),
        int(give_way), np.full(n_robots, -1, np.int64), np.zeros(n_robots, np.int64), np.zeros(n_robots, np.int64),
        np.zeros(n_robots, np.int64), np.full(n_robots, -1, np.int64), np.zeros(1, np.int64),
        np.full((5, n_cells if give_way > 0 else 1), -1, np.int64), np.zeros(2, np.int64),
        int(hold_back), np.zeros(1, np.int64),
    )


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
                tab = table_of[i]
                if active[i]:
                    nxt = observe(nbrs, static_mask, reverse, n_dest, pos, leg, legs, occ, robot_at, i, last[i],
                                  with_occ, need_bits, use_mask, dyn, no_rev, masks)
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


# --------------------------------------------------------------------------- child generators
# The humans of each episode walk on a child generator (`Generator.spawn`, one per reset): a
# `SeedSequence` child of the trainer's generator seeding a PCG64. The kernels below compute a
# child's raw outputs as numpy does (`SeedSequence.generate_state`, `pcg64_set_seed`, the XSL-RR
# output of the 128-bit LCG), so the trainer only advances the parent's spawn count.
_INIT_A, _MULT_A = np.uint64(0x43B0D7E5), np.uint64(0x931E8875)
_INIT_B, _MULT_B = np.uint64(0x8B51F9DD), np.uint64(0x58F38DED)
_MIX_L, _MIX_R = np.uint64(0xCA01F9DD), np.uint64(0x4973F715)
_XSHIFT = np.uint64(16)
_PCG_MUL_HI, _PCG_MUL_LO = np.uint64(2549297995355413924), np.uint64(4865540595714422341)
_ONE = np.uint64(1)
_SHIFT63, _SHIFT58, _SHIFT64_MASK = np.uint64(63), np.uint64(58), np.uint64(63)


@inlined
def _hashmix(value: Any, hc: np.ndarray) -> Any:
    value = (value ^ hc[0]) & MASK32
    hc[0] = (hc[0] * _MULT_A) & MASK32
    value = (value * hc[0]) & MASK32
    return value ^ (value >> _XSHIFT)


@inlined
def _mix(x: Any, y: Any) -> Any:
    result = ((_MIX_L * x) - (_MIX_R * y)) & MASK32
    return result ^ (result >> _XSHIFT)


_PCG_MUL = (int(_PCG_MUL_HI) << 64) | int(_PCG_MUL_LO)
_MASK64 = (1 << 64) - 1


def _pcg_next_typing(typingctx: Any, hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> Any:
    """`_pcg_next`'s typing and code: one 128-bit multiply and add (LLVM's i128: a few instructions,
    where 64-bit halves took a dozen multiplies)."""
    if not all(a == types.uint64 for a in (hi, lo, inc_hi, inc_lo)):
        return None
    pair = _uni_tuple(types.uint64, 2)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        i64, i128 = _llvm_ir.IntType(64), _llvm_ir.IntType(128)
        sixty_four = _llvm_ir.Constant(i128, 64)

        def join(high: Any, low: Any) -> Any:
            return builder.or_(builder.shl(builder.zext(high, i128), sixty_four), builder.zext(low, i128))

        state = builder.add(builder.mul(join(args[0], args[1]), _llvm_ir.Constant(i128, _PCG_MUL)),
                            join(args[2], args[3]))
        return context.make_tuple(builder, pair, [builder.trunc(builder.lshr(state, sixty_four), i64),
                                                  builder.trunc(state, i64)])

    return _signature(pair, hi, lo, inc_hi, inc_lo), codegen


def _pcg_next_python(hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> tuple[Any, Any]:
    """`_pcg_next` as Python (``NUMBA_DISABLE_JIT=1``), on Python ints."""
    state = (((int(hi) << 64) | int(lo)) * _PCG_MUL + ((int(inc_hi) << 64) | int(inc_lo))) & ((1 << 128) - 1)
    return np.uint64(state >> 64), np.uint64(state & _MASK64)


_pcg_next: Callable[..., tuple[Any, Any]] = (
    _pcg_next_python if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0") else intrinsic(_pcg_next_typing))
"""``_pcg_next(hi, lo, inc_hi, inc_lo)``: PCG64's next state (hi, lo) = state · multiplier + increment
(mod 2**128), all uint64."""


@inlined
def _pcg_step(s: np.ndarray) -> None:
    """state = state · multiplier + increment (mod 2**128); `s` = [state hi, state lo, inc hi, inc lo]."""
    s[0], s[1] = _pcg_next(s[0], s[1], s[2], s[3])


@inlined
def child_raw(prefix: np.ndarray, child: int, pool: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """The first ``out.size`` raw outputs of ``PCG64(SeedSequence(entropy, spawn_key=key + (child,)))``.

    `prefix`: the child's assembled entropy without the last word (uint64 holding uint32 words: the
    parent's entropy padded to the pool size, then its spawn key); `child` < 2**32 the last word.
    `pool` (pool size,) and `s` (4,) uint64 scratch.
    """
    n_pool = pool.size
    n_ent = prefix.size + 1
    hc = s[0:1]
    hc[0] = _INIT_A
    for i in range(n_pool):
        w = np.uint64(0)
        if i < n_ent:
            w = prefix[i] if i < prefix.size else np.uint64(child)
        pool[i] = _hashmix(w, hc)
    for i_src in range(n_pool):
        for i_dst in range(n_pool):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hc))
    for i_src in range(n_pool, n_ent):
        w = prefix[i_src] if i_src < prefix.size else np.uint64(child)
        for i_dst in range(n_pool):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(w, hc))
    # generate_state(4, uint64): 8 uint32 words cycling over the pool, paired little-endian.
    h = _INIT_B
    words = np.uint64(0)
    seed_hi = seed_lo = inc_hi = inc_lo = np.uint64(0)
    for k in range(8):
        v = (pool[k % n_pool] ^ h) & MASK32
        h = (h * _MULT_B) & MASK32
        v = (v * h) & MASK32
        v = v ^ (v >> _XSHIFT)
        if k % 2 == 0:
            words = v
        else:
            words = words | (v << SHIFT32)
            if k == 1:
                seed_hi = words
            elif k == 3:
                seed_lo = words
            elif k == 5:
                inc_hi = words
            else:
                inc_lo = words
    # pcg64_set_seed: inc = (initseq << 1) | 1; state = 0; step; state += initstate; step.
    s[2] = (inc_hi << _ONE) | (inc_lo >> _SHIFT63)
    s[3] = (inc_lo << _ONE) | _ONE
    s[0] = np.uint64(0)
    s[1] = np.uint64(0)
    _pcg_step(s)
    lo = s[1] + seed_lo
    s[0] = s[0] + seed_hi + (_ONE if lo < s[1] else np.uint64(0))
    s[1] = lo
    _pcg_step(s)
    hi, lo, inc_hi, inc_lo = s[0], s[1], s[2], s[3]  # the state in locals: out and s may alias as far as LLVM knows
    for k in range(out.size):
        hi, lo = _pcg_next(hi, lo, inc_hi, inc_lo)
        x = hi ^ lo
        rot = hi >> _SHIFT58
        out[k] = (x >> rot) | (x << ((np.uint64(64) - rot) & _SHIFT64_MASK))
    s[0], s[1] = hi, lo


@hot
def children_raw(prefix: np.ndarray, first: int, pool: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """Row e of `out`: the raw outputs of child ``first + e`` (`child_raw`, entry point)."""
    for e in range(out.shape[0]):
        child_raw(prefix, first + e, pool, s, out[e])


# --------------------------------------------------------------------------- Python side
def compiled(kernel: Any, args: tuple[Any, ...]) -> Callable[..., Any]:
    """`kernel`'s compiled code for exactly the types of `args` (compiled or loaded from the cache now).

    Calling it skips the dispatcher's type resolution of every argument (microseconds for a few dozen
    arrays): for a caller that passes the same arrays on every call, written in place. It checks no
    types: call it only with arguments of the types of `args`. Under ``NUMBA_DISABLE_JIT=1``: `kernel`.
    """
    if not hasattr(kernel, "compile"):
        return kernel  # type: ignore[no-any-return]
    return kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))  # type: ignore[no-any-return]


def kernels_cached() -> bool:
    """Whether the episode kernel's compiled code is on disk and current (else the first call compiles it)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return True
    try:
        return bool(play._cache._cache_file._load_index())  # type: ignore[attr-defined]
    except Exception:  # numba internals moved: say nothing rather than fail
        return True


def warm_up(notify: Callable[[str], None] | None = None, dtype: str = "float64") -> float:
    """Compile (or load from the disk cache) the episode kernel for `dtype` Q-tables; returns seconds.

    `notify` hears "compiling kernels (first run only)…" when they are not cached yet.
    """
    from warehouse.qlearning import QLearningConfig, run_episodes  # noqa: PLC0415 - qlearning imports this module
    from warehouse.sim import WarehouseConfig  # noqa: PLC0415

    cold = not kernels_cached()
    if cold and notify is not None:
        notify("compiling kernels (first run only)…")
    start = time.perf_counter()
    from warehouse.layout import parse_layout  # noqa: PLC0415

    env = WarehouseConfig(layout=parse_layout("RD.G\n.#H.\n"), stage=4, max_steps=5)
    from warehouse.encoding import StateEncoding  # noqa: PLC0415

    hp = QLearningConfig(q_dtype=dtype)  # type: ignore[arg-type]
    n_states = StateEncoding.for_layout(hp.encoding, env.layout).n_states
    run_episodes(np.zeros((1, n_states, env.n_actions), dtype=dtype), [0], env, hp, 1, np.random.default_rng(0))
    seconds = time.perf_counter() - start
    if cold and notify is not None:
        notify(f"compiled in {seconds:.1f} s (cached for later runs)")
    return seconds


def pcg64(gen: np.random.Generator) -> np.random.PCG64:
    """`gen`'s bit generator, which must be PCG64 (the streams the kernels reproduce)."""
    bg = gen.bit_generator
    if not isinstance(bg, np.random.PCG64):
        raise TypeError(f"rng: the compiled core reproduces PCG64 streams only, got {type(bg).__name__}")
    return bg


def check_read(st: np.ndarray, size: int) -> None:
    """Raise if the kernels read past the `size` raw outputs lent to them (position `st[0]`)."""
    if st[0] > size:
        raise RuntimeError("rng: the compiled core ran out of reserved random numbers (a bug: please report)")


def put_back(bg: np.random.PCG64, st: np.ndarray, size: int) -> None:
    """After the kernels read `st[0]` of `size` raw outputs drawn from `bg`: rewind `bg` to just after
    the last one read and restore the 32-bit half they left buffered (`st[1]`, `st[2]`), so its
    Generator continues exactly as if it had been drawn from directly."""
    check_read(st, size)
    ahead = size - int(st[0])
    if ahead:
        bg.advance(-ahead)
    state = bg.state
    state["has_uint32"] = int(st[1])
    state["uinteger"] = int(st[2])
    bg.state = state


class RawStream:
    """Lends a PCG64 `Generator`'s raw outputs to the kernels and puts the Generator back in step.

    `reserve(k)` makes sure `rng` holds at least k unread raw outputs (drawing
    more from the bit generator); `sync()` rewinds the bit generator to just
    after the last output the kernels read and restores the 32-bit half they
    left buffered, so the Generator continues exactly as if it had been
    drawn from directly.
    """

    def __init__(self, gen: np.random.Generator, refill: int = 1 << 16) -> None:
        self.refill = refill
        """Raw outputs drawn at a time (at least): large for long runs, small for a few draws."""
        bg = pcg64(gen)
        self.gen = gen
        self._bg = bg
        state = bg.state
        self.rng = new_rng(None, int(state["has_uint32"]), int(state["uinteger"]))

    def reserve(self, k: int) -> Rng:
        r = self.rng
        at = int(r.st[0])
        left = r.raw.size - at
        if left < k:
            fresh = self._bg.random_raw(max(k - left, self.refill))
            r.st[0] = 0
            self.rng = Rng(np.concatenate([r.raw[at:], fresh]), r.st, r.block)
        return self.rng

    def check(self) -> None:
        check_read(self.rng.st, self.rng.raw.size)

    def sync(self) -> None:
        r = self.rng
        put_back(self._bg, r.st, r.raw.size)
        r.st[0] = 0
        self.rng = Rng(np.zeros(0, np.uint64), r.st, r.block)


def reset_reserve(n_robots: int) -> int:
    """Raw outputs a reset may read: two per integer draw, with room for many rejections."""
    return 64 * n_robots + 256


def episode_reserve(n_robots: int, max_steps: int) -> int:
    """Raw outputs one learning episode may read: its reset, and whole blocks of the action stream."""
    return reset_reserve(n_robots) + DRAW_BLOCK * (-(-2 * n_robots * max_steps // DRAW_BLOCK) + 1)


def human_raw_count(n_humans: int, max_steps: int, lifelong_robots: int = 0) -> int:
    """Raw outputs the humans' walk can read in one episode: two per human and tick at most; in
    lifelong mode also one per robot and tick for the next tasks' goals (a task takes 2 ticks at least)."""
    return 2 * n_humans * max_steps + lifelong_robots * max_steps + 1


def human_streams(gen: np.random.Generator, episodes: int, n_humans: int, max_steps: int,
                  lifelong_robots: int = 0, out: np.ndarray | None = None) -> np.ndarray:
    """(episodes, k) raw outputs of the next `episodes` child generators of `gen` (one spawned per reset).

    The children's streams are computed by `children_raw`; the parent's `SeedSequence` spawns them
    only to advance its count, as `Generator.spawn` would. `lifelong_robots` > 0: room for the goals
    that many lifelong robots draw (`human_raw_count`). `out`, if given (C-contiguous uint64 of
    that shape), is filled and returned.
    """
    drawn = n_humans or lifelong_robots
    width = human_raw_count(n_humans, max_steps, lifelong_robots) if drawn else 1
    seed_seq = gen.bit_generator.seed_seq  # Generator.spawn spawns from it: same children, no Generators
    if out is None:
        out = np.empty((episodes, width), np.uint64)
    if not drawn:
        seed_seq.spawn(episodes)  # type: ignore[attr-defined]  # one child per reset, as before
        out[:] = 0
        return out
    first = int(seed_seq.n_children_spawned)  # type: ignore[attr-defined]
    children = seed_seq.spawn(episodes)  # type: ignore[attr-defined]
    if not child_streams(seed_seq, first, out):  # not a plain SeedSequence: numpy's own way
        for e, child in enumerate(children):
            out[e] = np.random.PCG64(child).random_raw(width)
    return out


def child_streams(seed_seq: Any, first: int, out: np.ndarray) -> bool:
    """Row e of `out` (C-contiguous uint64): the first raw outputs of the PCG64 seeded by child
    ``first + e`` of `seed_seq`, as ``PCG64(seed_seq.spawn(...)[e]).random_raw(width)`` gives them,
    without spawning anything (`children_raw`). False, and `out` untouched, when `seed_seq` is not a
    plain `numpy.random.SeedSequence` or the child indices pass 2**32 (numpy's own way is needed)."""
    prefix = _child_prefix(seed_seq)
    if prefix is None or first + out.shape[0] >= 1 << 32:
        return False
    args = (prefix, first, np.empty(int(seed_seq.pool_size), np.uint64), np.empty(4, np.uint64), out)
    if _NO_JIT:  # as Python, numpy's uint64 scalars warn where the compiled code wraps around silently
        with np.errstate(over="ignore"):
            children_raw(*args)
    else:
        global _children_raw  # noqa: PLW0603 - looked up once: the argument types never change
        if _children_raw is None:
            _children_raw = compiled(children_raw, args)
        _children_raw(*args)
    return True


_children_raw: Callable[..., None] | None = None


_NO_JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
ARGUMENT_TABLES = not _NO_JIT and _np_cfarray is not None
"""Whether the `*_at` entry kernels run (`step_table`; not as Python: their arrays come from addresses)."""
_PREFIXES: dict[int, tuple[Any, np.ndarray]] = {}


def _child_prefix(seed_seq: Any) -> np.ndarray | None:
    """A child's assembled entropy but its last word (`child_raw`), for a `numpy.random.SeedSequence`."""
    hit = _PREFIXES.get(id(seed_seq))
    if hit is not None and hit[0] is seed_seq:
        return hit[1]
    if type(seed_seq) is not np.random.SeedSequence:
        return None
    try:
        from numpy.random.bit_generator import _coerce_to_uint32_array  # type: ignore[attr-defined]  # noqa: PLC0415
    except ImportError:
        return None
    run = _coerce_to_uint32_array(seed_seq.entropy)
    if len(run) < seed_seq.pool_size:
        run = np.concatenate([run, np.zeros(seed_seq.pool_size - len(run), np.uint32)])
    key = _coerce_to_uint32_array(seed_seq.spawn_key) if seed_seq.spawn_key else np.zeros(0, np.uint32)
    prefix = np.concatenate([run, key]).astype(np.uint64)
    if len(_PREFIXES) > 256:
        _PREFIXES.clear()
    _PREFIXES[id(seed_seq)] = (seed_seq, prefix)
    return prefix
