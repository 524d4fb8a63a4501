"""Learning: ε-greedy and greedy action choice with random tie-breaks, the Q-update
(eqs. 3.23/3.24), and the `Learner` (the learner's switches and per-robot working arrays).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from llvmlite import ir as _llvm_ir
from numba import njit, types
from numba.core import cgutils as _cgutils
from numba.extending import intrinsic

from warehouse.core.jit import _NO_JIT, inlined
from warehouse.core.shaping import Shaping, no_shaping
from warehouse.core.streams import block_uniform, integers
from warehouse.rules import GreedyRules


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


_cg: Any = _cgutils  # numba's code-generation helpers (untyped)


def _prefetch_typing(typingctx: Any, tables: Any, tab: Any, row: Any) -> Any:
    """`prefetch`'s typing and code: LLVM's prefetch hint (read, keep in every cache level) on the first
    value of ``tables[tab, row]``; it loads nothing into a register and changes nothing."""
    if not isinstance(tables, types.Array) or tables.ndim != 3:
        return None

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        aryty = sig.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        inds = [context.cast(builder, args[1], sig.args[1], types.intp),
                context.cast(builder, args[2], sig.args[2], types.intp), context.get_constant(types.intp, 0)]
        ptr = _cg.get_item_pointer2(context, builder, data=ary.data, shape=_cg.unpack_tuple(builder, ary.shape),
                                        strides=_cg.unpack_tuple(builder, ary.strides), layout=aryty.layout,
                                        inds=inds, wraparound=False, boundscheck=False)
        i8p, i32 = _llvm_ir.IntType(8).as_pointer(), _llvm_ir.IntType(32)
        fnty = _llvm_ir.FunctionType(_llvm_ir.VoidType(), [i8p, i32, i32, i32])
        fn = _cg.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0i8")
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(tables, tab, row), codegen


def _prefetch_python(tables: np.ndarray, tab: int, row: int) -> None:
    """`prefetch` as Python (``NUMBA_DISABLE_JIT=1``): nothing to do."""


prefetch: Any = _prefetch_python if _NO_JIT else intrinsic(_prefetch_typing)
"""``prefetch(tables, tab, row)``: ask the CPU to fetch row `row` of table `tab` into its caches ahead of
its use (a hint: no value changes, nothing is read into the program)."""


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
    shaping: Shaping
    """Training's priority shaping (`warehouse.core.shaping`; off: today's rewards)."""
    heading: np.ndarray
    """(robots,) int64: each robot's last move in the episode (-1: none yet), for the energy term."""
    prev_pos: np.ndarray
    """(robots,) int64: each robot's cell before the current tick."""
    next_states: np.ndarray
    """(robots,) int64: each robot's row after the current tick (`play` observes every robot, then updates)."""


def new_learner(n_robots: int, n_actions: int, table_of: np.ndarray, *, with_occ: bool, need_bits: bool,
                use_mask: bool, dynamic_mask: bool, no_reversal: bool, gamma: float,
                rules: GreedyRules | None = None, n_cells: int = 1,
                dest_dist: np.ndarray | None = None, shaping: Shaping | None = None) -> Learner:
    """The `Learner` for `n_robots` robots; `rules` (None: all off) are greedy play's thresholds, unpacked
    here into the ints the episode kernel reads. Any rule on needs `dest_dist`, (destinations,
    `n_cells`) shortest-path steps. `shaping` (None: off) shapes the rewards by priorities
    (`warehouse.core.shaping.new_shaping`)."""
    rules = GreedyRules.off() if rules is None else rules
    if not isinstance(rules, GreedyRules):
        raise TypeError(f"rules: expected a warehouse.rules.GreedyRules, got {type(rules).__name__}")
    loop_break, wait_break, give_way, hold_back = rules.loop_break, rules.wait_break, rules.give_way, rules.hold_back
    need_dist = rules.any_on
    if need_dist and (dest_dist is None or dest_dist.shape[1] != n_cells):
        raise ValueError("rules: a greedy-play rule is on, which needs dest_dist, (destinations, n_cells) "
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
        no_shaping() if shaping is None else shaping, np.full(n_robots, -1, np.int64), np.zeros(n_robots, np.int64),
        np.zeros(n_robots, np.int64),
    )
