"""Tabular state encodings and the inter-task mapping between curriculum stages.

The thesis's state is the robot's cell plus the obstacle cells. The shelves
never move, so they add nothing a table must index; what a tabular learner
does need is where the robot is heading. Two encodings:

``cell-dest`` (version 1)
    ``cell * D + dest``: the robot's flat cell and its destination
    (``D = desks + goals``, desks first). The literal reading: dynamic
    obstacles are not visible to the robot.

``cell-dest-occ4`` (version 1, the default)
    ``(cell * D + dest) * 16 + occ``, where bit k of ``occ`` is set when the
    neighbouring cell in action direction k (up, down, left, right) is
    contested: a human or another robot stands on it, or another robot stands
    next to it and so could enter it on the same tick (see
    `WarehouseSim.occupancy_bits`). 21×21 × 6 × 16 = 42,336 states.

The mapping between stages is a function of the encoding: a stage without
dynamic obstacles (1, 2) only ever sees ``occ = 0``, so a state of a later
stage maps to the same cell and destination with ``occ = 0``; between stages
that both have dynamic obstacles (3, 4) the mapping is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse.layout import Layout

EncodingName = Literal["cell-dest-occ4", "cell-dest"]
ENCODINGS: tuple[EncodingName, ...] = ("cell-dest-occ4", "cell-dest")
ENCODING_VERSION = 1


def stage_has_dynamic_obstacles(stage: int, robots: int = 1) -> bool:
    """Stages 3 and 4 have humans; any stage with several robots has other robots."""
    return stage >= 3 or robots > 1


@dataclass(frozen=True)
class StateEncoding:
    """Maps (cell, destination, neighbour occupancy) to a Q-table row."""

    name: EncodingName
    """Which encoding (see the module docstring)."""
    n_cells: int
    """Cells in the layout."""
    n_destinations: int
    """Desks plus goals."""

    @classmethod
    def for_layout(cls, name: EncodingName, layout: Layout) -> StateEncoding:
        if name not in ENCODINGS:
            raise ValueError(f"encoding: unknown encoding {name!r} (expected one of {', '.join(ENCODINGS)})")
        return cls(name=name, n_cells=layout.n_cells, n_destinations=len(layout.destinations))

    @property
    def version(self) -> str:
        return f"{self.name}/v{ENCODING_VERSION}"

    @property
    def occupancy_states(self) -> int:
        return 16 if self.name == "cell-dest-occ4" else 1

    @property
    def n_states(self) -> int:
        return self.n_cells * self.n_destinations * self.occupancy_states

    def encode(self, cell: int, dest: int, occ_bits: int) -> int:
        """The Q-table row of a robot at flat `cell` heading to destination `dest`."""
        base = cell * self.n_destinations + dest
        if self.occupancy_states == 1:
            return base
        return base * 16 + occ_bits

    def decode(self, state: int) -> tuple[int, int, int]:
        """(cell, dest, occ_bits) of a row index."""
        occ = 0
        if self.occupancy_states > 1:
            state, occ = divmod(state, 16)
        cell, dest = divmod(state, self.n_destinations)
        return cell, dest, occ

    def stage_mapping(self, source_dynamic: bool, target_dynamic: bool) -> np.ndarray:
        """For every target-stage state, the source-stage state it corresponds to.

        `source_dynamic` / `target_dynamic`: whether each stage has dynamic
        obstacles (see `stage_has_dynamic_obstacles`).
        """
        idx = np.arange(self.n_states, dtype=np.int64)
        if self.occupancy_states == 1 or (source_dynamic and target_dynamic) or not target_dynamic:
            return idx
        # Source never saw an occupied neighbour: look up the same cell and destination with occ = 0.
        return (idx // 16) * 16
