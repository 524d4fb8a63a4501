"""Reading a policy's Q-rows the way training reads them: the row of a robot's cell and destination, and
the moves its masks allow (`warehouse.qlearning.allowed_moves`). Shared by the two qtable planners."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from warehouse.encoding import StateEncoding
from warehouse.layout import Layout
from warehouse.policy import Policy
from warehouse.qlearning import allowed_moves
from warehouse.sim import contested_bits, neighbour_array


class QRows:
    """A policy's tables per robot, and the row and allowed moves of a robot this tick."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.layout: Layout = policy.layout
        self.encoding: StateEncoding = policy.encoding
        hp = policy.hyperparameters
        self.with_occ = self.encoding.occupancy_states > 1
        self.dyn_mask = hp.dynamic_mask
        self.use_mask = hp.action_mask or hp.dynamic_mask or hp.no_reversal
        self.no_rev = hp.no_reversal
        self.gamma = hp.gamma
        self.wait_col = policy.wait
        """5-action tables: column 4 (`warehouse.pibt.STAY`) is waiting; always allowed, and a wait clears the
        no-reversal rule (``last_action`` -1), as in training."""
        self.nbr_array = neighbour_array(self.layout)
        self.nbrs = self.layout.neighbours
        self.shelf: list[bool] = self.layout.shelf_mask.tolist()
        self.dest_of = {self.layout.index(c): k for k, c in enumerate(self.layout.destinations)}
        """Flat cell -> its index in `layout.destinations` (the destination part of a Q-row's state)."""
        self._tables: list[np.ndarray] = []

    def table(self, robot: int) -> np.ndarray:
        while len(self._tables) <= robot:
            self._tables.append(self.policy.table_for(len(self._tables)))
        return self._tables[robot]

    def set_tables(self, tables: Sequence[np.ndarray]) -> None:
        """Read robot i's rows from ``tables[i]`` from now on (robots beyond them: the policy's)."""
        self._tables = list(tables)

    @staticmethod
    def occupancy(n_cells: int, positions: Sequence[int], humans: Sequence[int]) -> tuple[list[int], list[int]]:
        """Humans and robots per cell, and the robot index on each cell (-1: none)."""
        occ = [0] * n_cells
        for h in humans:
            occ[h] += 1
        for c in positions:
            occ[c] += 1
        robot_at = [-1] * n_cells
        for i, c in enumerate(positions):
            robot_at[c] = i
        return occ, robot_at

    def observe(self, robot: int, cell: int, dest: int, last_action: int, occ: list[int],
                robot_at: list[int]) -> tuple[int, list[int] | None]:
        """The robot's table row and the moves it may choose from (as in training)."""
        bits = contested_bits(cell, robot, occ, robot_at, self.nbr_array) if (self.with_occ or self.dyn_mask) else 0
        s = self.encoding.encode(cell, dest, bits)
        if not self.use_mask:
            return s, None
        static = [1 if (j >= 0 and not self.shelf[j]) else 0 for j in self.nbrs[cell]] + [1] * self.wait_col
        return s, allowed_moves(static, bits, last_action, self.dyn_mask, self.no_rev)
