"""Tabular Q-learning: hyperparameters, Q-table initialisation, the update rules and the episode loop.

Updates follow thesis eqs. 3.23 (the episode goes on) and 3.24 (it ended).
A time-limit truncation is not an end: it bootstraps with eq. 3.23. The same
loop runs training (ε-greedy, learning) and greedy evaluation, so both see
exactly the transitions of `warehouse.sim`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse.encoding import EncodingName, StateEncoding
from warehouse.layout import MOVES, Layout
from warehouse.sim import (
    N_ACTIONS,
    SUCCESS,
    UniformStream,
    WarehouseConfig,
    WarehouseSim,
    contested_bits,
)

REVERSE = (1, 0, 3, 2)
"""The action that undoes each action (up/down, left/right)."""
InitName = Literal["zeros", "heuristic", "dijkstra", "shortest-path"]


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

    def __post_init__(self) -> None:
        for name in ("alpha", "gamma", "epsilon_start", "epsilon_end", "threshold", "attenuation"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: must be in [0, 1], got {v}")
        if self.alpha_end is not None and not 0.0 <= self.alpha_end <= 1.0:
            raise ValueError(f"alpha_end: must be in [0, 1], got {self.alpha_end}")
        if self.init not in ("zeros", "heuristic", "dijkstra", "shortest-path"):
            raise ValueError(f"init: must be zeros, heuristic, dijkstra or shortest-path, got {self.init!r}")
        if self.exploring_starts < 0:
            raise ValueError(f"exploring_starts: must be >= 0, got {self.exploring_starts}")


FAITHFUL = QLearningConfig(
    encoding="cell-dest", init="zeros", action_mask=False, dynamic_mask=False, no_reversal=False, exploring_starts=0
)
"""The literal reading of the thesis: cell × destination, zero tables, no masks, no exploring starts."""

TUNED = QLearningConfig()
"""The default: contested-neighbour encoding, zero tables (as the thesis), static and dynamic
action masks, no immediate reversals (see README, "What it takes to reach the thesis's figure")."""


def linear(start: float, end: float, i: int, n: int) -> float:
    """Linear schedule from `start` (i = 0) to `end` (i = n - 1)."""
    if n <= 1:
        return end
    return start + (end - start) * i / (n - 1)


def initial_q_table(
    encoding: StateEncoding, layout: Layout, init: InitName, value: float, gamma: float = 0.95
) -> np.ndarray:
    """A fresh (n_states, 4) table.

    ``dijkstra`` raises to `value` the first move of a shortest path around
    the shelves to the state's destination; ``heuristic`` the move that most
    reduces the distance to it, shelves ignored (appendix A.4: one action per
    state). ``shortest-path`` goes further and gives every move the value it
    would have in a warehouse without humans or other robots,
    ``value * gamma ** d`` with ``d`` the steps left after the move, so the
    table starts Bellman-consistent: no state looks better than it is, and
    greedy play cannot circle between optimistic states.
    """
    q = np.zeros((encoding.n_states, N_ACTIONS), dtype=np.float64)
    if init == "zeros":
        return q
    nbrs = np.array(layout.neighbours, dtype=np.int64)  # (cells, 4)
    occ = encoding.occupancy_states
    n_dest = len(layout.destinations)
    if init == "shortest-path":
        for d, dest in enumerate(layout.destinations):
            dist = layout.distances_to(layout.index(dest)).astype(np.float64)
            reach = np.where(nbrs >= 0, dist[np.clip(nbrs, 0, None)], -1.0)
            vals = np.where(reach >= 0, value * gamma ** np.maximum(reach, 0.0), 0.0)  # (cells, 4)
            view = q.reshape(layout.n_cells, n_dest, occ, N_ACTIONS)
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
            dr = np.array([m[0] for m in MOVES])
            dc = np.array([m[1] for m in MOVES])
            cand = np.abs(rows[:, None] + dr[None, :] - dest[0]) + np.abs(cols[:, None] + dc[None, :] - dest[1])
            cand = np.where(nbrs >= 0, cand, np.inf).astype(np.float64)
        best[:, d] = np.argmin(cand, axis=1)
    cells = np.repeat(np.arange(layout.n_cells), len(layout.destinations) * occ)
    dests = np.tile(np.repeat(np.arange(len(layout.destinations)), occ), layout.n_cells)
    q[np.arange(encoding.n_states), best[cells, dests]] = value
    return q


def q_update(q: np.ndarray, s: int, a: int, r: float, target_value: float | None, alpha: float, gamma: float) -> None:
    """Eq. 3.23 when `target_value` (max_a Q(s', a)) is given, eq. 3.24 when it is None (episode ended)."""
    old = q.item(s, a)  # a Python float: the same IEEE arithmetic without numpy scalar overhead
    if target_value is None:
        q[s, a] = (1.0 - alpha) * old + alpha * r
    else:
        q[s, a] = (1.0 - alpha) * old + alpha * (r + gamma * target_value)


def greedy(row: list[float], mask: list[int] | None, rng: np.random.Generator | UniformStream) -> int:
    """Arg-max of `row` over the allowed actions, ties broken at random with `rng`."""
    best = -np.inf
    ties: list[int] = []
    for a in range(N_ACTIONS):
        if mask is not None and not mask[a]:
            continue
        v = row[a]
        if v > best:
            best, ties = v, [a]
        elif v == best:
            ties.append(a)
    if not ties:  # boxed in: every move is blocked
        ties = list(range(N_ACTIONS))
    if len(ties) == 1:
        return ties[0]
    return ties[rng.below(len(ties))] if isinstance(rng, UniformStream) else ties[int(rng.integers(len(ties)))]


def allowed_moves(static: list[int], bits: int, last_action: int, dynamic_mask: bool, no_reversal: bool) -> list[int]:
    """The moves a robot may choose from: the map's `static` mask, then (while another move stays
    open) no contested cell (`bits`, see `contested_bits`) and no undoing of `last_action` (-1: none).

    Shared by training (`run_episodes`) and the served fleet (`warehouse.fleet`). `static` is never modified.
    """
    mask = static
    if dynamic_mask and bits:
        free = [m if not bits >> a & 1 else 0 for a, m in enumerate(mask)]
        if any(free):
            mask = free
    if no_reversal and last_action >= 0:
        back = REVERSE[last_action]
        if mask[back] and sum(mask) > 1:
            mask = mask.copy()
            mask[back] = 0
    return mask


def best_value(row: list[float], mask: list[int] | None) -> float:
    if mask is None:
        return max(row)
    vals = [v for v, m in zip(row, mask) if m]  # noqa: B905 - both have one entry per action
    return max(vals) if vals else max(row)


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

    @property
    def success_rate(self) -> float:
        return sum(self.success) / len(self.success)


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
) -> list[EpisodeStats]:
    """Run `episodes` episodes of `env`; robot i acts on (and, if `learn`, updates) `tables[table_of[i]]`.

    Training uses ε-greedy with ε (and optionally α) decaying linearly over
    the episodes; `learn=False` acts greedily and changes nothing.
    `on_episode(index, epsilon, stats)` may return True to stop early;
    `on_tick(sim)` sees the simulation after every reset and every step;
    `on_step(sim, actions, rewards)` after every step, with what was played.
    """
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    n_dest = enc.n_destinations
    with_occ = enc.occupancy_states > 1
    use_mask = hp.action_mask or hp.dynamic_mask or hp.no_reversal
    no_rev = hp.no_reversal
    last: list[int] = []
    dyn_mask = hp.dynamic_mask
    gamma = hp.gamma
    sims = [WarehouseSim(env)]
    if learn and hp.exploring_starts and env.stage == 4:
        sims.append(WarehouseSim(_with_random_starts(env)))
    n = env.n_robots
    out: list[EpisodeStats] = []
    q_of = [tables[table_of[i]] for i in range(n)]
    draw = UniformStream(rng)

    need_bits = with_occ or dyn_mask

    def observe(sim: WarehouseSim, i: int) -> tuple[int, list[int] | None]:
        """Robot i's table row and the moves it may choose from."""
        cell = sim.pos[i]
        s = cell * n_dest + sim.legs[i][sim.leg[i]]
        bits = contested_bits(cell, i, sim.occ, sim.robot_at, sim.neighbours) if need_bits else 0
        if with_occ:
            s = s * 16 + bits
        if not use_mask:
            return s, None
        return s, allowed_moves(sim.static_masks[cell], bits, last[i], dyn_mask, no_rev)

    for ep in range(episodes):
        eps = linear(hp.epsilon_start, hp.epsilon_end, ep, episodes) if learn else 0.0
        alpha = linear(hp.alpha, hp.alpha_end, ep, episodes) if hp.alpha_end is not None else hp.alpha
        sim = sims[1] if len(sims) > 1 and ep % hp.exploring_starts == hp.exploring_starts - 1 else sims[0]
        sim.reset(rng=rng)
        last = [-1] * n
        if on_tick is not None:
            on_tick(sim)
        obs = [observe(sim, i) for i in range(n)]
        states = [o[0] for o in obs]
        masks = [o[1] for o in obs]
        while not sim.done:
            active = list(sim.live)
            actions = [0] * n
            for i in active:
                mask = masks[i]
                if learn and draw.random() < eps:
                    if mask is None:
                        actions[i] = draw.below(N_ACTIONS)
                    else:
                        allowed = [a for a in range(N_ACTIONS) if mask[a]] or list(range(N_ACTIONS))
                        actions[i] = allowed[draw.below(len(allowed))]
                else:
                    actions[i] = greedy(q_of[i][states[i]].tolist(), mask, draw)
            legs = [sim.leg[i] for i in active]
            rewards = sim.step(actions)
            if on_tick is not None:
                on_tick(sim)
            if on_step is not None:
                on_step(sim, actions, rewards)
            for k, i in enumerate(active):
                last[i] = actions[i] if sim.leg[i] == legs[k] else -1
                if sim.active[i]:
                    s_next, masks[i] = observe(sim, i)
                    if learn:
                        q = q_of[i]
                        q_update(q, states[i], actions[i], rewards[i], best_value(q[s_next].tolist(), masks[i]), alpha, gamma)
                    states[i] = s_next
                elif learn:
                    q_update(q_of[i], states[i], actions[i], rewards[i], None, alpha, gamma)
        stats = EpisodeStats(
            success=[m.outcome == SUCCESS for m in sim.metrics],
            deliveries=[m.deliveries for m in sim.metrics],
            collisions=[m.collisions for m in sim.metrics],
            steps=sim.t,
            agent_steps=sum(m.steps for m in sim.metrics),
            truncated=sim.truncated,
        )
        out.append(stats)
        if on_episode is not None and on_episode(ep, eps, stats):
            break
    return out


def _with_random_starts(env: WarehouseConfig) -> WarehouseConfig:
    from dataclasses import replace

    return replace(env, random_starts=True)
