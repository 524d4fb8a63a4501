"""Tabular Q-learning: hyperparameters, Q-table initialisation, the update rules and the episode loop.

Updates follow thesis eqs. 3.23 (the episode goes on) and 3.24 (it ended).
A time-limit truncation is not an end: it bootstraps with eq. 3.23. The same
compiled loop (`warehouse.core.play`) runs training (ε-greedy,
learning) and greedy evaluation, so both see exactly the transitions of the
simulation's kernels.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from warehouse import core
from warehouse.encoding import EncodingName, StateEncoding, stage_has_dynamic_obstacles
from warehouse.layout import MOVES, Layout, parse_layout
from warehouse.route import Priorities
from warehouse.rules import GreedyRules
from warehouse.sim import (
    N_ACTIONS,
    REVERSE,
    WarehouseConfig,
    WarehouseSim,
    make_grid,
    neighbour_array,
    reverse_array,
)

__all__ = ["REVERSE"]
_REVERSE = (reverse_array(False), reverse_array(True))
InitName = Literal["zeros", "heuristic", "dijkstra", "shortest-path"]
QDtype = Literal["float64", "float32"]


@dataclass(frozen=True)
class QLearningConfig:
    """Hyperparameters of the learner (thesis 3.4.5 and appendix A)."""

    alpha: float = 0.2
    """Learning rate α at the start of each stage."""
    alpha_end: float | None = None
    """If set, α decays linearly to this value over each stage (appendix A.1)."""
    gamma: float = 0.95
    """Discount factor γ."""
    epsilon_start: float = 1.0
    """ε at the start of each stage."""
    epsilon_end: float = 0.1
    """ε at the end of each stage (linear decay)."""
    init: InitName = "zeros"
    """Q-table initialisation of the first stage (appendix A.4)."""
    init_value: float = 100.0
    """heuristic/dijkstra: the Q-value of the one initialised action per state (5 or 50 in A.4);
    shortest-path: the value of standing next to the destination (scaled by γ per further step)."""
    encoding: EncodingName = "cell-dest-occ4"
    """State encoding (see `warehouse.encoding`)."""
    action_mask: bool = True
    """Never choose a move into a known shelf or wall (the static map is known)."""
    dynamic_mask: bool = True
    """Also never choose a move into a contested cell (see `WarehouseSim.occupancy_bits`) while another move is open."""
    no_reversal: bool = True
    """Never choose to undo the previous move (while another move is open) until the robot reaches a destination."""
    shared_table: bool = False
    """All robots read and update one Q-table instead of one each."""
    exploring_starts: int = 0
    """Stage 4: every k-th episode starts the robots on random floor cells (0: never)."""
    threshold: float = 0.6
    """Transfer: carry only Q-values above this fraction of the state's best value."""
    attenuation: float = 0.6
    """Transfer: carried Q-values are multiplied by this."""
    lifelong_episodes: int | None = None
    """Episodes of the lifelong stage run after a strategy's stage 4 (see `curricula.manager`): 0 none;
    None (the tuned default) the default rule, `warehouse.limits.default_lifelong_episodes` (300)."""
    lifelong_alpha: float | None = 0.02
    """Learning rate α of the lifelong stage, constant over it (`stage_hyperparameters`); None: the other
    stages' (`alpha`, `alpha_end`). The tuned 0.02 was chosen on the tuning layouts (docs/design-notes.md,
    the lifelong stage); tuned4 and faithful keep None."""
    q_dtype: QDtype = "float64"
    """Q-table values: float64, or float32 (half the memory; updates still computed in float64, stored rounded)."""
    wait: bool = True
    """A fifth action, waiting in place (`warehouse.sim.WAIT`), in every stage with dynamic obstacles
    (humans or other robots: `stage_action_count`); stages without them keep the four moves, since
    there is nothing to wait for. A wait earns ``-wait_cost`` (a move earns 0, eqs. 3.20–3.22), and
    with the dynamic mask it is allowed only while a neighbouring cell is contested
    (`warehouse.core.allowed_mask`). A 4-action stage enters a 5-action one by
    `curricula.transfer.transfer_q`'s widening rule."""
    wait_cost: float = 1.0
    """Reward subtracted for each wait in training (`WarehouseConfig.wait_cost`): 1 % of K. With 0
    (discounting only) a wait's value sustains itself (each update moves it only by a factor γ
    towards the state's value) and greedy robots learned to wait for ever in free cells; 1 was
    chosen from 0, 1 and 5 on the default layout and pockets_21 (docs/design-notes.md)."""

    def __post_init__(self) -> None:
        for name in ("alpha", "gamma", "epsilon_start", "epsilon_end", "threshold", "attenuation"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: must be in [0, 1], got {v}")
        if self.alpha_end is not None and not 0.0 <= self.alpha_end <= 1.0:
            raise ValueError(f"alpha_end: must be in [0, 1], got {self.alpha_end}")
        if self.init not in ("zeros", "heuristic", "dijkstra", "shortest-path"):
            raise ValueError(f"init: must be zeros, heuristic, dijkstra or shortest-path, got {self.init!r}")
        if self.q_dtype not in ("float64", "float32"):
            raise ValueError(f"q_dtype: must be float64 or float32, got {self.q_dtype!r}")
        if self.lifelong_alpha is not None and not 0.0 <= self.lifelong_alpha <= 1.0:
            raise ValueError(f"lifelong_alpha: must be in [0, 1], got {self.lifelong_alpha}")
        if self.lifelong_episodes is not None and self.lifelong_episodes < 0:
            raise ValueError(f"lifelong_episodes: must be >= 0, got {self.lifelong_episodes}")
        if self.exploring_starts < 0:
            raise ValueError(f"exploring_starts: must be >= 0, got {self.exploring_starts}")


FAITHFUL = QLearningConfig(
    encoding="cell-dest", init="zeros", action_mask=False, dynamic_mask=False, no_reversal=False, exploring_starts=0,
    wait=False, lifelong_episodes=0, lifelong_alpha=None,
)
"""The literal reading of the thesis: cell × destination, zero tables, no masks, no exploring starts,
the four moves only, no lifelong stage."""

TUNED = QLearningConfig()
"""The default: contested-neighbour encoding, zero tables (as the thesis), static and dynamic
action masks, no immediate reversals (see README, "What it takes to reach the thesis's figure"),
a wait action in the stages with dynamic obstacles (README, "Wait action") and, after stage 4 of
every fleet, the lifelong stage at its own learning rate 0.02 (README, "The lifelong stage in tuned")."""

TUNED4 = QLearningConfig(wait=False, lifelong_episodes=0, lifelong_alpha=None)
"""The tuned configuration before the wait action: the four moves in every stage, no lifelong stage."""


def stage_hyperparameters(hp: QLearningConfig, lifelong: bool) -> QLearningConfig:
    """The hyperparameters a stage trains with: `hp`, and in the lifelong stage (`lifelong`) with
    ``lifelong_alpha`` as its constant learning rate when it is set."""
    if not lifelong or hp.lifelong_alpha is None:
        return hp
    return replace(hp, alpha=hp.lifelong_alpha, alpha_end=None)


def stage_action_count(hp: QLearningConfig, stage: int, robots: int = 1) -> int:
    """Actions of a stage under `hp`: 5 (the moves and a wait) when `hp.wait` and the stage has dynamic
    obstacles (`warehouse.encoding.stage_has_dynamic_obstacles`), else the 4 moves."""
    return N_ACTIONS + 1 if hp.wait and stage_has_dynamic_obstacles(stage, robots) else N_ACTIONS


def linear(start: float, end: float, i: int, n: int) -> float:
    """Linear schedule from `start` (i = 0) to `end` (i = n - 1)."""
    if n <= 1:
        return end
    return start + (end - start) * i / (n - 1)


def initial_q_table(
    encoding: StateEncoding, layout: Layout, init: InitName, value: float, gamma: float = 0.95,
    n_actions: int = N_ACTIONS,
) -> np.ndarray:
    """A fresh (n_states, n_actions) table (4 moves, or 5 with the wait: `n_actions`).

    ``dijkstra`` raises to `value` the first move of a shortest path around
    the shelves to the state's destination; ``heuristic`` the move that most
    reduces the distance to it, shelves ignored (appendix A.4: one action per
    state). ``shortest-path`` goes further and gives every move the value it
    would have in a warehouse without humans or other robots,
    ``value * gamma ** d`` with ``d`` the steps left after the move, so the
    table starts Bellman-consistent: no state looks better than it is, and
    greedy play cannot circle between optimistic states. The wait column is a move to the
    robot's own cell: ``shortest-path`` gives it ``value * gamma ** d`` with d its own cell's
    distance; ``dijkstra`` and ``heuristic`` never pick it (a neighbour is always nearer).
    """
    if n_actions not in (N_ACTIONS, N_ACTIONS + 1):
        raise ValueError(f"n_actions: expected 4 or 5, got {n_actions}")
    q = np.zeros((encoding.n_states, n_actions), dtype=np.float64)
    if init == "zeros":
        return q
    nbrs = np.array(neighbour_array(layout, n_actions > N_ACTIONS), dtype=np.int64)  # (cells, n_actions)
    occ = encoding.occupancy_states
    n_dest = len(layout.destinations)
    if init == "shortest-path":
        for d, dest in enumerate(layout.destinations):
            dist = layout.distances_to(layout.index(dest)).astype(np.float64)
            reach = np.where(nbrs >= 0, dist[np.clip(nbrs, 0, None)], -1.0)
            vals = np.where(reach >= 0, value * gamma ** np.maximum(reach, 0.0), 0.0)  # (cells, n_actions)
            view = q.reshape(layout.n_cells, n_dest, occ, n_actions)
            view[:, d, :, :] = vals[:, None, :]
        return q
    best = np.empty((layout.n_cells, n_dest), dtype=np.int64)
    rows, cols = np.divmod(np.arange(layout.n_cells), layout.width)
    for d, dest in enumerate(layout.destinations):
        if init == "dijkstra":
            dist = layout.distances_to(layout.index(dest)).astype(np.float64)
            dist[dist < 0] = np.inf
            cand = np.where(nbrs >= 0, dist[np.clip(nbrs, 0, None)], np.inf)
        else:
            dr = np.array([m[0] for m in MOVES] + [0] * (n_actions - N_ACTIONS))
            dc = np.array([m[1] for m in MOVES] + [0] * (n_actions - N_ACTIONS))
            cand = np.abs(rows[:, None] + dr[None, :] - dest[0]) + np.abs(cols[:, None] + dc[None, :] - dest[1])
            cand = np.where(nbrs >= 0, cand, np.inf).astype(np.float64)
        best[:, d] = np.argmin(cand, axis=1)
    cells = np.repeat(np.arange(layout.n_cells), len(layout.destinations) * occ)
    dests = np.tile(np.repeat(np.arange(len(layout.destinations)), occ), layout.n_cells)
    q[np.arange(encoding.n_states), best[cells, dests]] = value
    return q


def q_update(q: np.ndarray, s: int, a: int, r: float, target_value: float | None, alpha: float, gamma: float) -> None:
    """Eq. 3.23 when `target_value` (max_a Q(s', a)) is given, eq. 3.24 when it is None (episode ended)."""
    core.q_update_table(q, s, a, r, 0.0 if target_value is None else target_value, target_value is None, alpha, gamma)


def _mask_array(mask: list[int] | np.ndarray | None, n: int) -> np.ndarray:
    return np.ones(n, np.int8) if mask is None else np.asarray(mask, np.int8)


def greedy(row: list[float] | np.ndarray, mask: list[int] | np.ndarray | None,
           rng: np.random.Generator | core.RawStream) -> int:
    """Arg-max of `row` over the allowed actions, ties broken with `rng.integers` (`core.greedy_action`)."""
    values = np.asarray(row, np.float64)
    stream = rng if isinstance(rng, core.RawStream) else core.RawStream(rng, refill=64)
    r = stream.reserve(64)
    a = int(core.greedy_row(values, _mask_array(mask, len(values)), r.raw, r.st))
    if not isinstance(rng, core.RawStream):
        stream.sync()
    return a


def allowed_moves(static: list[int] | np.ndarray, bits: int, last_action: int, dynamic_mask: bool,
                  no_reversal: bool) -> list[int]:
    """The moves a robot may choose from (`core.allowed_mask`): the map's `static` mask, then (while
    another move stays open) no contested cell (`bits`, see `contested_bits`) and no undoing of
    `last_action` (-1: none). A `static` of 5 entries includes the wait (`warehouse.sim.WAIT`).

    Shared by training (`run_episodes`) and the served fleet (`warehouse.fleet`).
    """
    st = np.asarray(static, np.int8)
    out = np.empty_like(st)
    core.allowed_mask_entry(st, bits, last_action, dynamic_mask, no_reversal, _REVERSE[st.size > N_ACTIONS], out)
    return out.tolist()  # type: ignore[no-any-return]


def best_value(row: list[float] | np.ndarray, mask: list[int] | np.ndarray | None) -> float:
    values = np.asarray(row, np.float64)
    return float(core.best_value_row(values, _mask_array(mask, len(values))))


@dataclass
class EpisodeStats:
    """What one episode did, robot by robot."""

    success: list[bool]
    deliveries: list[int]
    collisions: list[int]
    steps: int
    """Ticks the episode lasted."""
    agent_steps: int
    """Robot moves made, summed over the robots."""
    truncated: bool
    loops_broken: int = 0
    """Greedy moves the loop-breaking rule replaced (`GreedyRules.loop_break`)."""
    waits_broken: int = 0
    """Greedy waits the wait-breaking rule replaced (`GreedyRules.wait_break`)."""
    gave_way: int = 0
    """Robots that began giving way (`GreedyRules.give_way`)."""
    held_back: int = 0
    """Greedy moves the hold-back rule replaced by a wait (`GreedyRules.hold_back`)."""

    @property
    def success_rate(self) -> float:
        return sum(self.success) / len(self.success)

    @property
    def throughput(self) -> float:
        """Deliveries per 100 ticks (the lifelong stage's measure)."""
        return 100.0 * sum(self.deliveries) / self.steps if self.steps else 0.0


def run_episodes(
    tables: np.ndarray,
    table_of: list[int],
    env: WarehouseConfig,
    hp: QLearningConfig,
    episodes: int,
    rng: np.random.Generator,
    *,
    learn: bool = True,
    on_episode: Callable[[int, float, EpisodeStats], bool | None] | None = None,
    on_tick: Callable[[WarehouseSim], None] | None = None,
    on_step: Callable[[WarehouseSim, list[int], list[float]], None] | None = None,
    stop_every: int = 0,
    rules: GreedyRules | None = None,
    priorities: Priorities | None = None,
) -> list[EpisodeStats]:
    """Run `episodes` episodes of `env`; robot i acts on (and, if `learn`, updates) `tables[table_of[i]]`.

    Training uses ε-greedy with ε (and optionally α) decaying linearly over
    the episodes; `learn=False` acts greedily and changes nothing. `tables`
    (float64 or float32) are updated in place.

    `on_episode(index, epsilon, stats)` may return True to stop: episodes run
    compiled in chunks and the callbacks see each chunk once it is done, so
    the run stops at the end of the chunk. `stop_every` > 0 makes a chunk end
    after every episode whose index is a multiple of it (and after the last),
    so that a stop asked for there is exact. `on_tick(sim)` sees the
    simulation after every reset and every step and `on_step(sim, actions,
    rewards)` after every step, before that step's `on_tick` (so what `on_tick` saw last is the
    state the step started from): with either, the episodes are played tick by
    tick (the same kernels, called from Python). `rules` (greedy play only; None: all off) are the
    thresholds of the greedy-play rules (`warehouse.rules.GreedyRules`); training ignores them.
    `priorities` (None, or no weight above 0: the rewards of eqs. 3.20–3.22 as they are) shapes the
    rewards by path length, safety and energy (`stage_shaping`, `warehouse.core.shaping`).
    """
    if tables.ndim != 3 or tables.dtype not in (np.float64, np.float32):
        raise ValueError(f"tables: expected a float64 or float32 (tables, states, actions) array, got "
                         f"{tables.dtype} {tables.shape}")
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    with_occ = enc.occupancy_states > 1
    use_mask = hp.action_mask or hp.dynamic_mask or hp.no_reversal
    n = env.n_robots
    grid = make_grid(env)
    n_actions = grid.nbrs.shape[1]
    if tables.shape[1:] != (enc.n_states, n_actions):
        raise ValueError(f"tables: expected (tables, {enc.n_states}, {n_actions}) for this layout, encoding and "
                         f"action set (WarehouseConfig.wait={env.wait}), got {tables.shape}")
    lr = core.new_learner(n, n_actions, np.array(table_of, np.int64), with_occ=with_occ,
                          need_bits=with_occ or hp.dynamic_mask, use_mask=use_mask, dynamic_mask=hp.dynamic_mask,
                          no_reversal=hp.no_reversal, gamma=hp.gamma, rules=rules,
                          n_cells=env.layout.n_cells,
                          dest_dist=_dest_dist(grid) if rules is not None and rules.any_on else None,
                          shaping=stage_shaping(env, grid, priorities))
    eps = np.array([linear(hp.epsilon_start, hp.epsilon_end, ep, episodes) if learn else 0.0
                    for ep in range(episodes)], np.float64)
    alphas = np.array([linear(hp.alpha, hp.alpha_end, ep, episodes) if hp.alpha_end is not None else hp.alpha
                       for ep in range(episodes)], np.float64)
    explore_every = hp.exploring_starts if (learn and env.stage == 4) else 0
    state = core.new_state(n, env.n_humans, env.layout.n_cells)
    per_episode = core.episode_reserve(n, env.max_steps)
    # Raw outputs drawn a few episodes' worth at a time (at most 32 MiB), so one compiled call plays
    # several episodes; the same outputs are read in the same order (`RawStream.sync` puts back the rest).
    stream = core.RawStream(rng, refill=max(1 << 16, min(8 * per_episode, 1 << 22)))
    out: list[EpisodeStats] = []
    if on_tick is not None or on_step is not None:
        return _run_ticks(tables, env, grid, lr, eps, alphas, explore_every, learn, rng, stream, on_episode,
                          on_tick, on_step)
    bounds = _chunks(episodes, stop_every)
    goal_draws = n if env.lifelong else 0
    hst = np.zeros(5, np.int64)
    first = 0
    with _no_gc():
        for last in bounds:
            m = last - first
            human_raw = core.human_streams(rng, m, env.n_humans, env.max_steps, goal_draws)
            success = np.zeros((m, n), np.bool_)
            deliveries = np.zeros((m, n), np.int64)
            collisions = np.zeros((m, n), np.int64)
            ticks = np.zeros(m, np.int64)
            agent_steps = np.zeros(m, np.int64)
            truncated = np.zeros(m, np.bool_)
            loops = np.zeros(m, np.int64)
            waits = np.zeros(m, np.int64)
            gave = np.zeros(m, np.int64)
            held = np.zeros(m, np.int64)
            done = 0
            while done < m:
                r = stream.reserve(per_episode)
                done += core.play(grid, state, tables, lr, eps[first + done:last], alphas[first + done:last],
                                  first + done, learn, explore_every, r, human_raw[done:], hst, success[done:],
                                  deliveries[done:], collisions[done:], ticks[done:], agent_steps[done:],
                                  truncated[done:], loops[done:], waits[done:], gave[done:], held[done:], 0,
                                  False, per_episode)
                stream.check()
            stop = False
            rows = zip(success.tolist(), deliveries.tolist(), collisions.tolist(), ticks.tolist(),
                       agent_steps.tolist(), truncated.tolist(), loops.tolist(), waits.tolist(), gave.tolist(),
                       held.tolist(), strict=True)
            for e, (succ, deliv, coll, tick, steps, trunc, loop, wait, gv, hb) in enumerate(rows):
                stats = EpisodeStats(success=succ, deliveries=deliv, collisions=coll, steps=tick,
                                     agent_steps=steps, truncated=trunc, loops_broken=loop, waits_broken=wait,
                                     gave_way=gv, held_back=hb)
                out.append(stats)
                if on_episode is not None and not stop and on_episode(first + e, float(eps[first + e]), stats):
                    stop = True
            first = last
            if stop:
                break
    stream.sync()
    return out


def stage_shaping(env: WarehouseConfig, grid: core.Grid, priorities: Priorities | None) -> core.Shaping | None:
    """The reward shaping of `priorities` in `env`'s world (None: off). Static obstacles are the stage's
    shelves and, from stage 2 (where leaving the map is a crash), the walls around the map."""
    if priorities is None or not priorities.any_weight:
        return None
    lay = env.layout
    return core.new_shaping(lay.height, lay.width, grid.blocked, env.has_shelves, length=priorities.length,
                            energy=priorities.energy, safety=priorities.safety, min_dist=priorities.min_dist,
                            obstacles=priorities.obstacles, human_weight=priorities.human_weight)


def _dest_dist(grid: core.Grid) -> np.ndarray:
    """(destinations, cells) shortest-path steps to each of `grid.dest_cells` around the blocked cells."""
    n_cells = grid.nbrs.shape[0]
    out = np.full((grid.dest_cells.size, n_cells), -1, np.int64)
    for d, target in enumerate(grid.dest_cells.tolist()):
        out[d, target] = 0
        frontier = [target]
        while frontier:
            nxt = []
            for c in frontier:
                for n in grid.nbrs[c].tolist():
                    if n >= 0 and out[d, n] < 0 and not grid.blocked[n]:
                        out[d, n] = out[d, c] + 1
                        nxt.append(n)
            frontier = nxt
    return out


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """The collector off while the episodes' small objects pile up (it would scan them over and over)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _chunks(episodes: int, stop_every: int, size: int = 512) -> list[int]:
    """Episode indices at which a compiled chunk ends."""
    ends = set(range(size, episodes, size)) | {episodes}
    if stop_every > 0:
        ends |= {ep + 1 for ep in range(0, episodes, stop_every)}
    return sorted(e for e in ends if e > 0)


def _run_ticks(
    tables: np.ndarray, env: WarehouseConfig, grid: core.Grid, lr: core.Learner, eps: np.ndarray,
    alphas: np.ndarray, explore_every: int, learn: bool, rng: np.random.Generator, stream: core.RawStream,
    on_episode: Callable[[int, float, EpisodeStats], bool | None] | None,
    on_tick: Callable[[WarehouseSim], None] | None,
    on_step: Callable[[WarehouseSim, list[int], list[float]], None] | None,
) -> list[EpisodeStats]:
    """`run_episodes` tick by tick (`core.play` with a budget of one tick), for callbacks that look at every tick."""
    sim = WarehouseSim(env)
    sim.rng = rng
    s = sim.state
    n = env.n_robots
    out: list[EpisodeStats] = []
    hst = np.zeros(5, np.int64)
    success = np.zeros((1, n), np.bool_)
    deliveries = np.zeros((1, n), np.int64)
    collisions = np.zeros((1, n), np.int64)
    ticks = np.zeros(1, np.int64)
    agent_steps = np.zeros(1, np.int64)
    truncated = np.zeros(1, np.bool_)
    loops = np.zeros(1, np.int64)
    waits = np.zeros(1, np.int64)
    gave = np.zeros(1, np.int64)
    held = np.zeros(1, np.int64)
    for ep in range(len(eps)):
        human_raw = core.human_streams(rng, 1, env.n_humans, env.max_steps, env.n_robots if env.lifelong else 0)
        sim.human_rng = core.Rng(human_raw[0], hst, np.zeros(0))
        r = stream.reserve(core.episode_reserve(n, env.max_steps))
        args = (grid, s, tables, lr, eps[ep:ep + 1], alphas[ep:ep + 1], ep, learn, explore_every, r, human_raw, hst,
                success, deliveries, collisions, ticks, agent_steps, truncated, loops, waits, gave, held, 1)
        core.play(*args, False, 0)
        if on_tick is not None:
            on_tick(sim)
        done = False
        while not done:
            done = core.play(*args, True, 0) == 1
            stream.check()
            if on_step is not None:
                on_step(sim, lr.actions.tolist(), s.rewards.tolist())
            if on_tick is not None:
                on_tick(sim)
        stats = EpisodeStats(
            success=success[0].tolist(), deliveries=deliveries[0].tolist(), collisions=collisions[0].tolist(),
            steps=int(ticks[0]), agent_steps=int(agent_steps[0]), truncated=bool(truncated[0]),
            loops_broken=int(loops[0]), waits_broken=int(waits[0]), gave_way=int(gave[0]),
            held_back=int(held[0]),
        )
        out.append(stats)
        if on_episode is not None and on_episode(ep, float(eps[ep]), stats):
            break
    stream.sync()
    return out


def warm_up(notify: Callable[[str], None] | None = None, dtype: str = "float64") -> float:
    """Compile (or load from the disk cache) the episode kernel for `dtype` Q-tables; returns seconds.

    `notify` hears "compiling kernels (first run only)…" when they are not cached yet
    (`warehouse.core.kernels_cached`). Also reachable as `warehouse.core.warm_up`.
    """
    cold = not core.kernels_cached()
    if cold and notify is not None:
        notify("compiling kernels (first run only)…")
    start = time.perf_counter()
    env = WarehouseConfig(layout=parse_layout("RD.G\n.#H.\n"), stage=4, max_steps=5)
    hp = QLearningConfig(q_dtype=dtype)  # type: ignore[arg-type]
    n_states = StateEncoding.for_layout(hp.encoding, env.layout).n_states
    run_episodes(np.zeros((1, n_states, env.n_actions), dtype=dtype), [0], env, hp, 1, np.random.default_rng(0))
    seconds = time.perf_counter() - start
    if cold and notify is not None:
        notify(f"compiled in {seconds:.1f} s (cached for later runs)")
    return seconds
