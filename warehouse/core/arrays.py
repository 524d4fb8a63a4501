"""The arrays every kernel shares: `Grid` (one configuration, read only), `State` (one episode),
`Rng` (a block of raw PCG64 outputs), and the constants naming their values (outcomes, legs, stages).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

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
