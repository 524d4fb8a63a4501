"""The ``qtable-wppl`` planner: windowed PIBT with LNS repair whose cost-to-go adds what a Q-table learned.

`WpplPlanner` plans each robot's window against its cost-to-go map (unit
steps plus the traffic costs of the last ticks): the rollout's PIBT ranks
candidate cells by it, and LNS scores a window as its ticks plus the
cost-to-go of the cell it ends on. This planner adds, per busy robot and
cell, the policy's **learned excess from that cell** (the state-value form
of `warehouse.planners.qgpibt.LearnedExcess`):

    steps(s)  = 1 + min over the four moves a of (excess(s, a) + d(cell after a))
    excess(s) = steps(s) - d(s)                  (clipped to [0, EXCESS_CAP]; 0 on the destination)

with ``d`` the shortest free-path distance to the robot's destination: how
many more steps than the shortest path the Q-table says the rest of the way
from ``s`` takes. The excess is then lowered where it rises faster than
`SLOPE` per cell (the largest function below it that changes by at most
`SLOPE` between neighbours), so that with ``q_weight`` x `SLOPE` below 1 a
map still falls along every cost-to-go path and has no dip away from the
goal for PIBT to settle in. The map a robot is planned on is ``cost-to-go +
q_weight * excess``, for the rollout, the plan-reuse check and every LNS
repair alike;
a table that is Bellman-exact on an empty floor has excess 0 everywhere, and
with ``q_weight=0`` (or such a table) the planner makes exactly ``wppl``'s
moves with the same options and seed (it draws no random numbers of its
own). Robots whose goal is not a destination of the policy keep the plain
map. Conflicts are checked as in ``wppl``, so no table can make a step
collide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from warehouse.layout import Layout
from warehouse.planners.qgpibt import EXCESS_CAP, LearnedExcess, QGpibtConfig
from warehouse.planners.wppl import WpplConfig, WpplPlanner

SLOPE = 0.5
"""Steps of learned excess a map may gain or lose from one cell to the next (`state_excess`)."""


@dataclass(frozen=True)
class QWpplConfig(WpplConfig, QGpibtConfig):
    """Options of the ``qtable-wppl`` planner: ``wppl``'s, the policy, and the weight of its learned excess."""

    q_weight: float = 1.0
    """Steps of cost-to-go one step of learned excess is worth in a robot's map (0: plain wppl)."""


def state_excess(learned: LearnedExcess, slope: float | None = SLOPE) -> np.ndarray:
    """(destinations, cells): the learned extra steps from each cell to each destination, lowered to rise by at
    most `slope` per cell (module docstring; None: as the table says)."""
    d = learned.dist.T.astype(np.float64)  # (cells, dests)
    cand = learned.cand[:, :4]  # the moves; a wait's value is the cell's own in a Bellman-exact table
    after = d[np.clip(cand, 0, None)]  # (cells, 4, dests)
    after = np.where((cand[:, :, None] >= 0) & (after >= 0), after, np.inf)
    steps = 1.0 + np.min(np.transpose(learned.excess[:, :, :4], (0, 2, 1)) + after, axis=1)  # (cells, dests)
    out = np.clip(steps - d, 0.0, EXCESS_CAP)
    out[(d <= 0) | ~np.isfinite(steps)] = 0.0
    rows = np.ascontiguousarray(out.T)  # (dests, cells): one row per destination
    return rows if slope is None else _below_slope(rows, cand, slope)


def _below_slope(excess: np.ndarray, cand: np.ndarray, slope: float) -> np.ndarray:
    """The largest (dests, cells) array at or below `excess` that changes by at most `slope` between neighbouring
    cells (`cand`: each cell's four neighbours, -1 none): relaxed from the neighbours until nothing changes."""
    out = excess.copy()
    nb = np.where(cand >= 0, cand, np.arange(cand.shape[0])[:, None])  # a missing neighbour: the cell itself
    for _ in range(int(np.ceil(EXCESS_CAP / slope)) + 1):
        lower = np.minimum(out, out[:, nb].min(axis=2) + slope)
        if np.array_equal(lower, out):
            break
        out = lower
    return out


class QWpplPlanner(WpplPlanner):
    """Windowed PIBT with LNS repair over cost-to-go plus the policy's learned excess (module docstring)."""

    name = "qtable-wppl"
    config: QWpplConfig

    def __init__(self, layout: Layout, config: QWpplConfig, rng: np.random.Generator) -> None:
        super().__init__(layout, config, rng)
        assert config.policy is not None  # the config refuses None
        self.learned = LearnedExcess(config.policy)
        self.extra = state_excess(self.learned)
        """(destinations, cells) learned excess, the rows added to the robots' maps."""

    def _plan(self, pos: np.ndarray, goal: np.ndarray, busy: np.ndarray, noise: np.ndarray, human: np.ndarray,
              ranking: np.ndarray, stay_last: np.ndarray) -> np.ndarray:
        dests = self.learned.dest_of[goal]
        robots = np.flatnonzero(busy & (dests >= 0)) if self.config.q_weight > 0 else np.zeros(0, np.int64)
        if not robots.size:
            return super()._plan(pos, goal, busy, noise, human, ranking, stay_last)
        plain = self.table
        self.table = plain.copy()
        self.table[robots] += self.config.q_weight * self.extra[dests[robots]]
        try:
            return super()._plan(pos, goal, busy, noise, human, ranking, stay_last)
        finally:
            self.table = plain
