"""The flat observation: one float32 vector per robot, for learners that take a single Box.

`FlatLayout` names every element of the vector (`FlatLayout.fields`, the table below) and
gives the Box bounds; `flatten` fills the vectors of any number of robots from arrays, so
the PettingZoo env and a batched simulator produce the one layout from the same call.
No gymnasium import beyond the space: the numbers come from plain numpy arrays.

Layout of the vector, in order (``r`` the view radius, ``k = 2r + 1``, ``D`` = desks +
goals, ``H`` × ``W`` the grid):

| Field | Length | Range | Meaning |
|---|---|---|---|
| ``local_view`` | 4·k·k | {0, 1} | The Dict observation's ``local_view`` flattened in C order: channel (shelf/off-grid, robots, humans, destination), then view row, then view column. |
| ``action_mask`` | 4 | {0, 1} | 1 when the move (up, down, left, right) hits no shelf and stays on the grid (`WarehouseSim.static_mask`). |
| ``contested`` | 4 | {0, 1} | Bit k of `WarehouseSim.occupancy_bits`: the neighbour in direction k holds a human or robot, or a robot of lower index stands next to it. |
| ``position`` | 2 | [0, 1] | The robot's row / (H − 1) and column / (W − 1) (0 on a one-cell axis). |
| ``destination_offset`` | 2 | [−1, 1] | (destination row − row) / (H − 1) and (destination column − column) / (W − 1). |
| ``destination`` | D | {0, 1} | One-hot destination index (desks then goals, reading order, as in the tabular state). |
| ``leg`` | 3 | {0, 1} | One-hot leg: 0 to the desk (stages 1–3: to the destination), 1 to the goal, 2 back to the desk. |
| ``time`` | 1 | [0, 1] | Ticks elapsed / ``max_steps``. |
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from warehouse import core
from warehouse.layout import Layout
from warehouse.sim import N_ACTIONS

N_VIEW_CHANNELS = 4
N_LEGS = 3


@dataclass(frozen=True)
class FlatField:
    """One named run of elements of the flat vector."""

    name: str
    start: int
    stop: int
    low: float
    high: float
    meaning: str

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass(frozen=True, eq=False)
class FlatLayout:
    """Where each field of the flat observation lies for one (layout, view radius)."""

    height: int
    width: int
    view_radius: int
    n_destinations: int
    cell_positions: NDArray[np.float32]
    """(cells, 2): the ``position`` field of a robot on every flat cell (row·W + column)."""
    dest_positions: NDArray[np.float32]
    """(D, 2): the ``position`` field of every destination's cell."""
    fields: tuple[FlatField, ...]
    """Every field in order; together they cover the vector exactly once."""
    start: dict[str, int]
    """First element of every field, by name."""
    at: NDArray[np.int64]
    """The first elements of the fields after the local view, in `warehouse.core`'s ``FLAT_*`` order,
    then the view radius (what the compiled fills, `core.flat_arrays` and `core.observe_flat_rows`,
    read)."""

    @property
    def size(self) -> int:
        return self.fields[-1].stop

    def field(self, name: str) -> FlatField:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(f"field: no field {name!r} (expected one of {', '.join(self.names)})")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def bounds(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Per-element (low, high) of the vector."""
        low = np.empty(self.size, dtype=np.float32)
        high = np.empty(self.size, dtype=np.float32)
        for f in self.fields:
            low[f.slice] = f.low
            high[f.slice] = f.high
        return low, high

    def space(self) -> spaces.Box:
        """The ``Box(low, high, (size,), float32)`` every flat observation lies in."""
        low, high = self.bounds()
        return spaces.Box(low, high, dtype=np.float32)


@functools.lru_cache(maxsize=32)
def flat_layout(layout: Layout, view_radius: int = 2, n_actions: int = N_ACTIONS) -> FlatLayout:
    """The flat observation layout of `layout` with a local view of `view_radius` cells; the action
    mask has `n_actions` entries (4 moves, or 5 with the wait; the contested bits stay 4)."""
    if view_radius < 0:
        raise ValueError(f"view_radius: must not be negative, got {view_radius}")
    if n_actions not in (N_ACTIONS, N_ACTIONS + 1):
        raise ValueError(f"n_actions: expected 4 or 5, got {n_actions}")
    k = 2 * view_radius + 1
    n_dest = len(layout.destinations)
    runs = (
        ("local_view", N_VIEW_CHANNELS * k * k, 0.0, 1.0,
         "local view flattened (channel, view row, view column): shelf/off-grid, robots, humans, destination"),
        ("action_mask", n_actions, 0.0, 1.0, "1 when the move hits no shelf and stays on the grid"
         + ("; the fifth, the wait, always 1" if n_actions > N_ACTIONS else "")),
        ("contested", N_ACTIONS, 0.0, 1.0, "1 when the neighbour in that direction is contested"),
        ("position", 2, 0.0, 1.0, "row / (H - 1), column / (W - 1)"),
        ("destination_offset", 2, -1.0, 1.0, "(destination - robot) row / (H - 1), column / (W - 1)"),
        ("destination", n_dest, 0.0, 1.0, "one-hot destination index (desks, then goals)"),
        ("leg", N_LEGS, 0.0, 1.0, "one-hot leg: to the desk, to the goal, back to the desk"),
        ("time", 1, 0.0, 1.0, "ticks elapsed / max_steps"),
    )
    rows_cols = np.stack(np.divmod(np.arange(layout.n_cells), layout.width), axis=1)
    fields = []
    start = 0
    for name, length, low, high, meaning in runs:
        fields.append(FlatField(name, start, start + length, low, high, meaning))
        start += length
    return FlatLayout(
        height=layout.height,
        width=layout.width,
        view_radius=view_radius,
        n_destinations=n_dest,
        cell_positions=_positions(rows_cols, layout),
        dest_positions=_positions(np.array(layout.destinations).reshape(n_dest, 2), layout),
        fields=tuple(fields),
        start={f.name: f.start for f in fields},
        at=np.array([*(f.start for f in fields[1:]), view_radius], dtype=np.int64),
    )


def _positions(cells: NDArray[np.int_], layout: Layout) -> NDArray[np.float32]:
    """(row / (H - 1), column / (W - 1)) of (row, column) pairs, read-only."""
    spans = np.array([max(layout.height - 1, 1), max(layout.width - 1, 1)], dtype=np.float32)
    # Divisions, not products with a reciprocal: (H - 1) / (H - 1) is exactly 1 in float32.
    positions = cells.astype(np.float32) / spans
    positions.setflags(write=False)
    return positions


def flatten(
    spec: FlatLayout,
    views: ArrayLike,
    masks: ArrayLike,
    contested: ArrayLike,
    cells: ArrayLike,
    destinations: ArrayLike,
    legs: ArrayLike,
    time: ArrayLike,
    out: NDArray[np.float32] | None = None,
) -> NDArray[np.float32]:
    """The flat observations of ``n`` robots as an (n, `spec.size`) float32 array.

    `views`: (n, 4, k, k) local views; `masks`: (n, 4 or 5) static action masks; `contested`:
    (n,) contested-neighbour bits (bit k for direction k); `cells`: (n,) flat cells
    (row·W + column);
    `destinations`: (n,) destination indices; `legs`: (n,) legs 0–2; `time`: ticks elapsed
    over ``max_steps``, a scalar or one per robot. `out`, if given, is filled and returned.
    """
    k = 2 * spec.view_radius + 1
    view_arr = np.ascontiguousarray(views, dtype=np.int8)
    n = view_arr.shape[0]
    view_arr = view_arr.reshape(n, N_VIEW_CHANNELS, k, k)
    if out is None:
        out = np.empty((n, spec.size), dtype=np.float32)

    def ints(values: ArrayLike) -> NDArray[np.int64]:
        return np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=np.int64), (n,)))

    core.flat_arrays(
        view_arr, np.ascontiguousarray(masks, dtype=np.int8), ints(contested), ints(cells), ints(destinations),
        ints(legs), np.ascontiguousarray(np.broadcast_to(np.asarray(time, dtype=np.float64), (n,))),
        spec.cell_positions, spec.dest_positions, spec.at, out,
    )
    return out


def field_table(spec: FlatLayout) -> str:
    """The fields of `spec` as a Markdown table (name, elements, range, meaning)."""
    lines = ["| Field | Elements | Range | Meaning |", "|---|---|---|---|"]
    for f in spec.fields:
        lines.append(f"| ``{f.name}`` | {f.start}–{f.stop - 1} | [{f.low:g}, {f.high:g}] | {f.meaning} |")
    return "\n".join(lines)
