"""The ``qtable-gpibt`` planner: guided PIBT whose move ranking adds what a trained Q-table learned.

`GpibtPlanner` ranks a robot's candidate cells by its cost-to-go map (unit
steps plus the traffic costs of the last ticks). This planner adds, per
candidate move, the policy's **learned excess**: how many more steps than
the shortest path the Q-table says the move costs,

    steps(s, a)  = log(Q(s, a) / V) / log(gamma)        (V: `QLearningConfig.init_value`)
    excess(s, a) = steps(s, a) - d(cell after a, destination)

with ``d`` the shortest free-path distance. A table that is Bellman-exact
on an empty floor (``init="shortest-path"``: ``Q = V * gamma ** d``) has
excess 0 everywhere; what training in a crowded lifelong world added (moves
whose intended step was often refused, cells from which the rest of the way
was slow) shows up as positive excess. The key a candidate is ranked by is
``cost-to-go + q_weight * excess``; with ``q_weight=0``, or a table whose
excess is 0, the planner makes exactly the moves of ``gpibt`` with the same
options and seed (it draws no random numbers of its own).

Rows are read without contested neighbours (``occ = 0`` of ``cell-dest-occ4``
tables); robots whose goal is not a destination of the policy, and rows
training never changed (all actions equal), keep the plain ``gpibt`` order.
Priorities, maps, the long-stall rule and PIBT's search are ``gpibt``'s,
so every step is free of vertex and swap conflicts whatever the table says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse.layout import Layout
from warehouse.planners.gpibt import GpibtConfig, GpibtPlanner
from warehouse.policy import Policy

EXCESS_CAP = 32.0
"""Learned excess is clipped to [0, EXCESS_CAP] steps (a Q-value at or below 0 reads as the cap). It is never
negative: no move is worth more than on an empty floor, so a value above that is an estimation error."""
EXCESS_FLOOR = 0.01
"""Excess smaller than this (in steps) is the rounding of a Bellman-exact value and reads as 0."""


@dataclass(frozen=True)
class QGpibtConfig(GpibtConfig):
    """Options of the ``qtable-gpibt`` planner: ``gpibt``'s, the policy, and the weight of its learned excess."""

    policy: Policy | None = None
    """The trained policy whose Q-values add their learned excess to the ranking (required; table 0 is read for
    every robot)."""
    q_weight: float = 1.0
    """Steps of cost-to-go one step of learned excess is worth in the ranking (0: plain gpibt)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.policy, Policy):
            raise ValueError("policy: the qtable planners need a trained policy (policy=Policy), got "
                             f"{type(self.policy).__name__}")
        w = self.q_weight
        if isinstance(w, bool) or not isinstance(w, int | float) or not w >= 0:
            raise ValueError(f"q_weight: must be a number >= 0, got {w!r}")


def destination_distances(layout: Layout) -> np.ndarray:
    """(destinations, cells) shortest free-path steps from every cell to each destination (-1: unreachable)."""
    return np.stack([layout.distances_to(layout.index(d)) for d in layout.destinations]).astype(np.int64)


def candidate_cells(layout: Layout) -> np.ndarray:
    """(cells, 5): the cell each action leads to (up, down, left, right, wait), -1 into a shelf or off the grid."""
    nb = np.asarray(layout.neighbour_array, np.int64).copy()
    nb[nb >= 0] = np.where(layout.shelf_mask[nb[nb >= 0]], -1, nb[nb >= 0])
    return np.concatenate([nb, np.arange(layout.n_cells, dtype=np.int64)[:, None]], axis=1)


class LearnedExcess:
    """A policy's learned excess per (cell, destination, action), `excess` of shape (cells, destinations, 5)."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        layout = policy.layout
        hp = policy.hyperparameters
        self.value = float(hp.init_value)
        self.log_gamma = float(np.log(hp.gamma))
        if not self.value > 0 or not 0 < hp.gamma < 1:
            raise ValueError(f"policy: its init_value ({self.value}) must be > 0 and gamma ({hp.gamma}) in (0, 1) "
                             "to read Q-values as steps")
        self.n_dest = len(layout.destinations)
        self.occ = policy.encoding.occupancy_states
        self.n_actions = policy.n_actions
        self.q = policy.table_for(0)
        """The table read (a view: training may update it, then call `refresh`)."""
        self.cand = candidate_cells(layout)
        self.dist = destination_distances(layout)
        self.dest_of = np.full(layout.n_cells, -1, np.int64)
        for k, d in enumerate(layout.destinations):
            self.dest_of[layout.index(d)] = k
        self.excess = np.zeros((layout.n_cells, self.n_dest, 5), np.float64)
        cells = np.repeat(np.arange(layout.n_cells), self.n_dest)
        dests = np.tile(np.arange(self.n_dest), layout.n_cells)
        self.refresh(cells, dests)

    def rows(self, cells: np.ndarray, dests: np.ndarray) -> np.ndarray:
        """Q-table row indices of (cell, destination) pairs, read uncontested (occ = 0)."""
        out: np.ndarray = (cells * self.n_dest + dests) * self.occ
        return out

    def refresh(self, cells: np.ndarray, dests: np.ndarray) -> None:
        """Recompute the excess of these (cell, destination) pairs from the current Q-values."""
        if not cells.size:
            return
        q = np.asarray(self.q[self.rows(cells, dests)], np.float64)  # (m, n_actions)
        cand = self.cand[cells][:, : self.n_actions]
        d_after = self.dist[dests[:, None], np.clip(cand, 0, None)].astype(np.float64)
        steps = np.where(q > 0, np.log(np.maximum(q, 1e-300) / self.value) / self.log_gamma, EXCESS_CAP + d_after)
        ex = np.clip(steps - d_after, 0.0, EXCESS_CAP)
        ex[(cand < 0) | (d_after < 0) | (np.abs(ex) < EXCESS_FLOOR)] = 0.0
        untrained = np.all(q == q[:, :1], axis=1)
        ex[untrained] = 0.0
        out = np.zeros((cells.size, 5))
        out[:, : self.n_actions] = ex
        self.excess[cells, dests] = out


class QGpibtPlanner(GpibtPlanner):
    """Guided PIBT ranked by cost-to-go plus the policy's learned excess (module docstring)."""

    name = "qtable-gpibt"

    def __init__(self, layout: Layout, config: QGpibtConfig, rng: np.random.Generator,
                 learned: LearnedExcess | None = None) -> None:
        super().__init__(layout, config, rng)
        assert config.policy is not None  # QGpibtConfig refuses None
        self.qconfig = config
        self.learned = LearnedExcess(config.policy) if learned is None else learned
        self.first_choice = np.zeros(0, np.int64)
        """Each robot's first-ranked cell on the last tick (what it meant to do; -1 where it had no candidate)."""
        self.record_first = False
        """Fill `first_choice` every tick (training reads it; off by default, it costs time)."""

    def _plan(self, pos: np.ndarray, goal: np.ndarray, busy: np.ndarray, noise: np.ndarray, human: np.ndarray,
              ranking: np.ndarray, stay_last: np.ndarray) -> np.ndarray:
        le = self.learned
        dests = le.dest_of[goal]
        robots = np.flatnonzero(busy & (dests >= 0)) if self.qconfig.q_weight > 0 else np.zeros(0, np.int64)
        r = c = np.zeros(0, np.int64)
        saved = np.zeros(0)
        if robots.size:
            cells = pos[robots]
            adj = self.qconfig.q_weight * le.excess[cells, dests[robots]]  # (m, 5)
            cand = le.cand[cells]
            use = (cand >= 0) & (adj != 0)
            r = np.repeat(robots, 5).reshape(-1, 5)[use]
            c = cand[use]
            saved = self.table[r, c].copy()
            self.table[r, c] += adj[use]
        try:
            if self.record_first:
                self.first_choice = self._first(pos, noise, human, stay_last)
            return super()._plan(pos, goal, busy, noise, human, ranking, stay_last)
        finally:
            self.table[r, c] = saved

    def _first(self, pos: np.ndarray, noise: np.ndarray, human: np.ndarray, stay_last: np.ndarray) -> np.ndarray:
        """The cell each robot ranks first, by the keys `gpibt_kernels._preferences` uses."""
        from warehouse.gpibt_kernels import STAY_LAST

        cand = self.learned.cand[pos]  # (n, 5)
        safe = np.clip(cand, 0, None)
        keys = self.table[np.arange(pos.size)[:, None], safe] + noise
        occupied = np.zeros(self.layout.n_cells, np.bool_)
        occupied[pos] = True
        own = cand == pos[:, None]
        if self.config.occupied_last:
            keys = keys + np.where(~own & occupied[safe], 0.5, 0.0)
        keys = keys + np.where(own & stay_last[:, None], STAY_LAST, 0.0)
        keys[(cand < 0) | (~own & human[safe])] = np.inf
        best = np.argmin(keys, axis=1)
        first: np.ndarray = cand[np.arange(pos.size), best]
        return first
