"""The warehouse simulation: its configuration and `WarehouseSim`, the state of one episode.

The rules themselves are the compiled kernels of `warehouse.core`;
`WarehouseSim` holds one episode's arrays and calls them. The PettingZoo
adapter (`warehouse.env`), rendering, the trainer's per-tick path and the
benchmarks drive it. No gymnasium or pettingzoo import here.

Rules (thesis 3.4.1–3.4.4, eqs. 3.20–3.22):

* Actions 0–3 move a robot up, down, left, right by one cell. With
  ``WarehouseConfig(wait=True)`` action 4 (`WAIT`) keeps it on its cell for
  the tick: reward ``-wait_cost`` (default 0: like a move, eqs. 3.20–3.22,
  waiting then costs time only through discounting; the tuned learner trains
  with 1), never an arrival, and no reversal to forbid afterwards. A robot moving onto a waiting robot's cell is two robots on one
  cell: both collide. Humans never step onto a robot, waiting or not.
* Stage 1 has no obstacles: shelves are absent and a move off the grid
  leaves the robot where it is, with no penalty.
* From stage 2 a move into a shelf or off the grid is a collision: −K and
  that robot's episode ends (it leaves the floor).
* From stage 3 humans walk the floor; moving into a human's cell is a
  collision. Humans move after the robots and never into shelves, desks,
  robots or each other.
* Two robots entering one cell, or two robots swapping cells, collide
  (both −K, both out).
* Stages 1–3: a random start and a random destination (one of the desks
  and goals); +K on arrival ends the episode.
* Stage 4: robot *i* goes to its desk (``i mod desks``) if it does not start
  there, picks an object (no reward), takes it to its goal (+K) and returns
  to its desk (+K, credited only after the goal); that ends its episode.
* Reaching ``max_steps`` truncates the episode (not a termination).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from warehouse import core
from warehouse.layout import Layout, LayoutError, default_layout

Stage = Literal[1, 2, 3, 4]
HumanMotion = Literal["random_walk", "static"]
N_ACTIONS = 4
"""The four moves (the thesis's action set); `WAIT` is a fifth action when `WarehouseConfig.wait`."""
WAIT = 4
"""Action index of waiting in place (`WarehouseConfig.wait`)."""
ACTION_NAMES = ("up", "down", "left", "right", "wait")

# Why a robot's episode ended (or 0 while it runs).
RUNNING, SUCCESS, CRASH_STATIC, CRASH_HUMAN, CRASH_ROBOT = (
    core.RUNNING, core.SUCCESS, core.CRASH_STATIC, core.CRASH_HUMAN, core.CRASH_ROBOT)
OUTCOME_NAMES = {RUNNING: "running", SUCCESS: "success", CRASH_STATIC: "hit shelf or wall",
                 CRASH_HUMAN: "hit human", CRASH_ROBOT: "hit robot"}
# Legs of a stage-4 delivery.
LEG_PICK, LEG_DELIVER, LEG_RETURN = 0, 1, 2


@dataclass(frozen=True)
class WarehouseConfig:
    """Everything that defines one warehouse episode distribution."""

    layout: Layout = field(default_factory=default_layout)
    """The warehouse grid."""
    stage: Stage = 4
    """Curriculum stage 1–4 (thesis 3.4.1–3.4.4)."""
    robots: int | None = None
    """Number of robots; None: 1 in stages 1–3, every robot start cell in stage 4."""
    humans: int | None = None
    """Number of humans; None: every human start cell from stage 3 (always 0 before)."""
    reward_k: float = 100.0
    """The reward constant K of eqs. 3.20–3.22."""
    max_steps: int = 200
    """Steps before the episode is truncated."""
    human_motion: HumanMotion = "random_walk"
    """How humans move: a seeded random walk, or not at all."""
    human_move_prob: float = 0.5
    """Chance that a walking human tries a step on a given tick."""
    random_starts: bool = False
    """Stage 4 only: robots start on random floor cells instead of their start cells (exploring starts)."""
    lifelong: bool = False
    """Stage 4 only: lifelong mode. A robot back at its desk takes its next task (a new goal) at once, and a
    refused move (a crash) costs −K but leaves the robot in play in its cell; the episode lasts `max_steps`
    ticks. See `warehouse.core.arrivals` and `settle_moves`."""
    wait: bool = False
    """A fifth action, `WAIT` (stay on the cell for a tick), beside the four moves."""
    wait_cost: float = 0.0
    """Reward subtracted for each wait (0: waiting costs time only through discounting)."""

    @property
    def n_actions(self) -> int:
        """Actions per robot: 4 moves, plus the wait when `wait`."""
        return N_ACTIONS + 1 if self.wait else N_ACTIONS

    def __post_init__(self) -> None:
        if self.stage not in (1, 2, 3, 4):
            raise ValueError(f"stage: must be 1, 2, 3 or 4, got {self.stage!r}")
        if self.n_robots < 1:
            raise ValueError(f"robots: must be at least 1, got {self.n_robots}")
        if self.stage == 4 and not self.random_starts and self.n_robots > len(self.layout.robot_starts):
            raise LayoutError(
                f"robots: {self.n_robots} robots but the layout has only "
                f"{len(self.layout.robot_starts)} robot start cells ('R')"
            )
        if self.n_humans > len(self.layout.human_starts):
            raise LayoutError(
                f"humans: {self.n_humans} humans but the layout has only "
                f"{len(self.layout.human_starts)} human start cells ('H')"
            )
        if self.n_humans < 0:
            raise ValueError(f"humans: must not be negative, got {self.n_humans}")
        if self.lifelong and self.stage != 4:
            raise ValueError(f"lifelong: only stage 4 has a lifelong mode, got stage {self.stage}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps: must be at least 1, got {self.max_steps}")
        if not 0.0 <= self.wait_cost <= self.reward_k:
            raise ValueError(f"wait_cost: must be in [0, reward_k], got {self.wait_cost}")
        if not 0.0 <= self.human_move_prob <= 1.0:
            raise ValueError(f"human_move_prob: must be in [0, 1], got {self.human_move_prob}")

    @property
    def n_robots(self) -> int:
        if self.robots is not None:
            return self.robots
        return len(self.layout.robot_starts) if self.stage == 4 else 1

    @property
    def n_humans(self) -> int:
        if self.stage < 3:
            return 0
        return len(self.layout.human_starts) if self.humans is None else self.humans

    @property
    def has_shelves(self) -> bool:
        return self.stage >= 2


@dataclass
class RobotMetrics:
    """Per-robot progress of the current episode."""

    deliveries: int = 0
    collisions: int = 0
    steps: int = 0
    outcome: int = RUNNING


_FRESH_ST = core.new_rng().st
"""A fresh `core.Rng` position: nothing read, no 32-bit half buffered."""

_AHEAD = 4096
"""Raw outputs the own generator's resets draw ahead at a time (`WarehouseSim._reset_ahead`)."""
_NOT_OWN = object()
"""`WarehouseSim._reset_ahead`: this generator cannot be read ahead of."""

REVERSE = (1, 0, 3, 2)
"""The action that undoes each move (up/down, left/right); a wait (`WAIT`) has none (-1): after a
wait the no-reversal rule forbids nothing."""


def neighbour_array(layout: Layout, wait: bool = False) -> np.ndarray:
    """(cells, 4) int64: `Layout.neighbours` as an array (-1 off the grid); with `wait`, (cells, 5):
    a fifth column holding each cell itself (waiting leads to the robot's own cell)."""
    return _neighbour_array(layout, wait)


@functools.lru_cache(maxsize=64)
def _neighbour_array(layout: Layout, wait: bool = False) -> np.ndarray:
    a = np.array(layout.neighbours, dtype=np.int64).reshape(layout.n_cells, N_ACTIONS)
    if wait:
        a = np.concatenate([a, np.arange(layout.n_cells, dtype=np.int64)[:, None]], axis=1)
    a.setflags(write=False)
    return a


def reverse_array(wait: bool = False) -> np.ndarray:
    """`REVERSE` as an array, with -1 for the wait when `wait`."""
    return np.array(REVERSE + ((-1,) if wait else ()), np.int64)


@functools.lru_cache(maxsize=64)
def make_grid(config: WarehouseConfig) -> core.Grid:
    """The kernels' static arrays for `config` (cached: configs are frozen)."""
    lay = config.layout
    nbrs = _neighbour_array(lay, config.wait)
    blocked = lay.shelf_mask.astype(np.bool_) if config.has_shelves else np.zeros(lay.n_cells, np.bool_)
    static = ((nbrs >= 0) & ~blocked[np.clip(nbrs, 0, None)]).astype(np.int8)
    forbidden = blocked.copy()
    for d in lay.desks:
        forbidden[lay.index(d)] = True
    n = config.n_robots
    return core.Grid(
        nbrs=nbrs, blocked=blocked, human_forbidden=forbidden, static_mask=static,
        dest_cells=np.array([lay.index(d) for d in lay.destinations], np.int64),
        floor=np.flatnonzero(~blocked).astype(np.int64),
        starts=np.array([lay.index(c) for c in lay.robot_starts], np.int64),
        human_starts=np.array([lay.index(c) for c in lay.human_starts[: config.n_humans]], np.int64),
        desk_of=np.arange(n, dtype=np.int64) % len(lay.desks),
        reverse=reverse_array(config.wait),
        stage=core.STAGE_LIFELONG if config.lifelong else int(config.stage), n_desks=len(lay.desks),
        n_goals=len(lay.goals),
        reward_k=float(config.reward_k), max_steps=int(config.max_steps),
        human_walk=config.human_motion == "random_walk", human_move_prob=float(config.human_move_prob),
        random_starts=bool(config.random_starts), wait_cost=float(config.wait_cost),
    )


class Cells(np.ndarray):
    """An episode array as `WarehouseSim` hands it out: writable in place, and compared as a whole
    (``sim.pos == [3, 4]`` is one bool, as it was when these were lists)."""

    def __eq__(self, other: object) -> bool:
        return bool(np.array_equal(np.asarray(self), np.asarray(other)))

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    __hash__ = None


def _cells(a: np.ndarray) -> np.ndarray:
    return a.view(Cells)


class WarehouseSim:
    """One warehouse episode's arrays; `reset` then `step` until `done` (the rules: `warehouse.core`)."""

    def __init__(self, config: WarehouseConfig | None = None) -> None:
        self.config = config if config is not None else WarehouseConfig()
        lay = self.config.layout
        self.layout = lay
        self.n_robots = self.config.n_robots
        self.n_humans = self.config.n_humans
        self.grid = make_grid(self.config)
        self.neighbours = lay.neighbours
        """Per flat cell, the cell each action leads to (-1: off the grid)."""
        self.static_masks: list[list[int]] = self.grid.static_mask.tolist()
        self.state = core.new_state(self.n_robots, self.n_humans, lay.n_cells)
        self._actions = np.zeros(self.n_robots, np.int64)
        self._rng = np.random.default_rng()
        self._own_rng = True
        """Whether `_rng` is the sim's own generator, held by nobody else (made by `reset` from an int
        seed or none): its resets then read ahead of it (`_ahead`, `_unspawned`)."""
        self._ahead: core.Rng | None = None
        """Own generator: raw outputs drawn from it but not yet read by a reset, at ``st[0]`` (with the
        32-bit half buffered in ``st[1:3]``); None when the generator is in step."""
        self._unspawned = 0
        """Own generator: children of its `SeedSequence` the humans' streams used but not spawned yet."""
        # The humans' stream of the episode: one buffer, refilled at every reset.
        self._goal_draws = self.n_robots if self.config.lifelong else 0
        width = (core.human_raw_count(self.n_humans, self.config.max_steps, self._goal_draws)
                 if self.n_humans or self._goal_draws else 1)
        self._human_raw = np.zeros(width, np.uint64)
        self.human_rng = core.new_rng(self._human_raw)
        self._reset: Any = None
        self._reset_rng = core.new_rng()  # its position and 32-bit half, reused by every reset
        self._reset_guess = min(self.n_robots + 16, core.reset_reserve(self.n_robots))
        """Raw outputs a reset draws first (`reset_with`)."""
        self.reset()

    def __getstate__(self) -> dict[str, object]:
        self._sync_rng()
        state = self.__dict__.copy()
        state.pop("_step", None)  # compiled code does not pickle: looked up again on load
        state["_reset"] = None
        return state

    def __setstate__(self, state: dict[str, object]) -> None:
        self.__dict__.update(state)
        self._step = core.compiled(core.step, self._step_args)

    @property
    def rng(self) -> np.random.Generator:
        """The simulation's generator (starts, destinations, goals; the humans' streams are spawned
        from its seed sequence, one child per reset). Handed out exactly where a reset drawing from it
        directly would have left it; from then on resets do draw from it directly, until a seeded reset."""
        self._sync_rng()
        self._own_rng = False
        return self._rng

    @rng.setter
    def rng(self, gen: np.random.Generator) -> None:
        self._sync_rng()
        self._rng = gen
        self._own_rng = False

    def _sync_rng(self) -> None:
        """Put the own generator in step: rewound to just after the last raw output a reset read, its
        32-bit half restored, and the children the humans' streams used spawned from its seed sequence."""
        r = self._ahead
        if r is not None:
            core.put_back(core.pcg64(self._rng), r.st, r.raw.size)
            self._ahead = None
        if self._unspawned:
            self._rng.bit_generator.seed_seq.spawn(self._unspawned)  # type: ignore[attr-defined]
            self._unspawned = 0

    @property
    def human_rng(self) -> core.Rng:
        """The humans' raw stream of the current episode (`step` reads it)."""
        return self._human_rng

    @human_rng.setter
    def human_rng(self, rng: core.Rng) -> None:
        self._human_rng = rng
        # `step` passes the same arrays every tick: its compiled code is called directly.
        self._step_args = (self.grid, self.state, self._actions, rng)
        self._step = core.compiled(core.step, self._step_args)

    # ----------------------------------------------------------------- reset
    def reset(self, seed: int | np.random.SeedSequence | None = None, rng: np.random.Generator | None = None) -> None:
        """Start a new episode. `rng` (if given) is used as is; else a generator is made from `seed`."""
        if self._reset is None:  # the argument types never change: look the compiled code up once
            self._reset = core.compiled(core.reset, self._reset_types())
        self.reset_with(self._reset, (), seed, rng)

    def reset_with(self, kernel: Any, tail: tuple[Any, ...], seed: int | np.random.SeedSequence | None = None,
                   rng: np.random.Generator | None = None) -> Any:
        """`reset`, through ``kernel(grid, state, rng, random_starts, *tail)``: `core.reset` or an entry
        kernel that starts with it (the PettingZoo env's `core.reset_observe` also observes the
        robots in the same call); returns what `kernel` returns."""
        if rng is not None:
            self.rng = rng
        elif seed is not None or not hasattr(self, "_seeded"):
            # A new generator: the old one's read-ahead is dropped (nobody else holds an own generator).
            self._ahead, self._unspawned = None, 0
            self._rng = np.random.default_rng(seed)
            self._own_rng = not isinstance(seed, np.random.SeedSequence)  # a caller's sequence may spawn more
        self._seeded = True
        if self._human_rng.raw is not self._human_raw:
            self.human_rng = core.new_rng(self._human_raw)
        if self._own_rng:
            out = self._reset_ahead(kernel, tail)
            if out is not _NOT_OWN:
                return out
        self._sync_rng()
        core.human_streams(self._rng, 1, self.n_humans, self.config.max_steps, self._goal_draws,
                           out=self._human_raw.reshape(1, -1))
        self._human_rng.st[:] = _FRESH_ST
        # The reset's draws: a block of the generator's raw outputs, then the generator put back just
        # after the ones read (`core.put_back`, as `core.RawStream` does, without its object per reset).
        # A reset reads about one raw output per robot: a block of `_reset_guess` first, and only if
        # that ran short (rejections) the generous `core.reset_reserve`, the reset done again from the
        # same position (it rewrites the whole state, so the second one is the only one that counts).
        bg = core.pcg64(self._rng)
        before = bg.state
        r = self._reset_rng
        for count in (self._reset_guess, core.reset_reserve(self.n_robots)):
            r.st[:] = _FRESH_ST
            r.st[1], r.st[2] = before["has_uint32"], before["uinteger"]
            out = kernel(self.grid, self.state, core.Rng(bg.random_raw(count), r.st, r.block),
                         self.config.random_starts, *tail)
            if r.st[0] <= count:
                break
            bg.advance(-count)
        core.put_back(bg, r.st, count)
        return out

    def _reset_ahead(self, kernel: Any, tail: tuple[Any, ...]) -> Any:
        """`reset_with` for the sim's own generator, with the same draws and streams: the humans' stream
        is the next child of its seed sequence, computed without spawning it (`core.child_streams`;
        spawned when the generator is handed out, `_sync_rng`), and the reset reads a block of raw outputs
        drawn ahead (`_ahead`, refilled when fewer than `_reset_guess` are left, and to `core.reset_reserve`
        for a reset that reads past them, done again) instead of drawing and putting the generator back
        every time. `_NOT_OWN` (nothing done) for a seed sequence that is not numpy's own."""
        seq = self._rng.bit_generator.seed_seq
        first = seq.n_children_spawned + self._unspawned  # type: ignore[attr-defined]
        if self.n_humans or self._goal_draws:
            if not core.child_streams(seq, first, self._human_raw.reshape(1, -1)):
                return _NOT_OWN
        elif type(seq) is not np.random.SeedSequence:
            return _NOT_OWN
        self._unspawned += 1
        self._human_rng.st[:] = _FRESH_ST
        # As `reset_with` does: `_reset_guess` raw outputs at hand first; a reset that reads past them (many
        # rejections) is done again from the same position with the generous `core.reset_reserve`.
        r = self._ahead
        if r is None or r.raw.size - r.st[0] < self._reset_guess:
            r = self._ahead = self._draw_ahead(r, self._reset_guess)
        r.st[3], r.st[4] = _FRESH_ST[3], _FRESH_ST[4]
        at = r.st[:3].tolist()
        out = kernel(self.grid, self.state, r, self.config.random_starts, *tail)
        if r.st[0] > r.raw.size:
            r.st[:3] = at
            r = self._ahead = self._draw_ahead(r, core.reset_reserve(self.n_robots))
            r.st[3], r.st[4] = _FRESH_ST[3], _FRESH_ST[4]
            out = kernel(self.grid, self.state, r, self.config.random_starts, *tail)
        core.check_read(r.st, r.raw.size)
        return out

    def _draw_ahead(self, r: core.Rng | None, need: int) -> core.Rng:
        """`_ahead` with at least `need` raw outputs left: the unread ones, then fresh ones."""
        bg = core.pcg64(self._rng)
        if r is None:
            state = bg.state
            st = _FRESH_ST.copy()
            st[1], st[2] = state["has_uint32"], state["uinteger"]
            return core.Rng(bg.random_raw(max(need, _AHEAD)), st, self._reset_rng.block)
        fresh = bg.random_raw(max(need - (r.raw.size - int(r.st[0])), _AHEAD))
        at = int(r.st[0])
        r.st[0] = 0
        return core.Rng(np.concatenate([r.raw[at:], fresh]), r.st, r.block)

    def _reset_types(self) -> tuple[Any, ...]:
        """Arguments of the types `reset_with` passes its kernel first (to look compiled code up by)."""
        r = self._reset_rng
        return self.grid, self.state, core.Rng(np.zeros(1, np.uint64), r.st, r.block), self.config.random_starts

    # ----------------------------------------------------------------- views of the arrays
    # The episode's own arrays (writing to them changes the episode, as the tests' set-ups do).
    @property
    def pos(self) -> np.ndarray:
        """Flat cell of every robot (a robot that left keeps its last cell)."""
        return _cells(self.state.pos)

    @property
    def active(self) -> np.ndarray:
        """Whether each robot is still on the floor."""
        return _cells(self.state.active)

    @property
    def live(self) -> list[int]:
        """Indices of the robots still on the floor."""
        return np.flatnonzero(self.state.active).tolist()

    @property
    def leg(self) -> np.ndarray:
        """Index into `legs` of each robot's current destination."""
        return _cells(self.state.leg)

    @property
    def legs(self) -> np.ndarray:
        """Each robot's destinations: (robots, 1) in stages 1–3, (robots, 3) desk, goal, desk in stage 4."""
        return _cells(self.state.legs if self.config.stage == 4 else self.state.legs[:, :1])

    @property
    def humans(self) -> np.ndarray:
        return _cells(self.state.humans)

    @property
    def occ(self) -> np.ndarray:
        """Robots and humans per cell."""
        return _cells(self.state.occ)

    @property
    def robot_at(self) -> np.ndarray:
        """The robot on each cell, or -1."""
        return _cells(self.state.robot_at)

    @property
    def t(self) -> int:
        return int(self.state.t[0])

    @property
    def metrics(self) -> list[RobotMetrics]:
        s = self.state
        return [RobotMetrics(int(d), int(c), int(n), int(o))
                for d, c, n, o in zip(s.deliveries, s.collisions, s.steps, s.outcome, strict=True)]

    # ----------------------------------------------------------------- queries
    def destination(self, i: int) -> int:
        """Index (into `layout.destinations`) of where robot `i` is heading now."""
        return int(self.state.legs[i, self.state.leg[i]])

    def occupancy_bits(self, i: int) -> int:
        """Contested-neighbour bits of robot `i` (see `contested_bits`)."""
        s = self.state
        return int(core.contested_bits_entry(self.grid.nbrs, s.occ, s.robot_at, int(s.pos[i]), i))

    def static_mask(self, i: int) -> list[int]:
        """1 for each action that does not run robot `i` into a shelf or off the grid (a shared list: do not modify)."""
        return self.static_masks[int(self.state.pos[i])]

    @property
    def done(self) -> bool:
        s = self.state
        return bool(s.t[0] >= self.config.max_steps or not s.active.any())

    @property
    def truncated(self) -> bool:
        return self.t >= self.config.max_steps and bool(self.state.active.any())

    # ----------------------------------------------------------------- step
    def step(self, actions: list[int] | np.ndarray) -> list[float]:
        """Apply one action per robot (ignored for inactive robots); return each robot's reward."""
        self._actions[:] = actions
        return self.step_in_place()

    @property
    def action_buffer(self) -> np.ndarray:
        """(robots,) int64: the actions `step_in_place` applies (write them here; robots off the floor
        ignore theirs)."""
        return self._actions

    def step_in_place(self) -> list[float]:
        """`step` with the actions already in `action_buffer` (saves converting an action list)."""
        self._step(*self._step_args)
        if self._human_rng.st[0] > self._human_rng.raw.size:
            raise RuntimeError(f"step: the episode ran past max_steps ({self.config.max_steps}); call reset()")
        return self.state.rewards.tolist()  # type: ignore[no-any-return]

    def place(self, i: int, cell: tuple[int, int]) -> None:
        """Put robot i on `cell` (row, column), occupancy kept in step: to set up a situation by hand."""
        s = self.state
        here = int(s.pos[i])
        s.occ[here] -= 1
        s.robot_at[here] = -1
        there = self.layout.index(cell)
        s.pos[i] = there
        s.occ[there] += 1
        s.robot_at[there] = i

    # ----------------------------------------------------------------- views
    def robot_cells(self) -> list[int]:
        """Flat cells of the robots still on the floor."""
        return self.state.pos[self.state.active].tolist()  # type: ignore[no-any-return]

    def success(self, i: int) -> bool:
        return bool(self.state.outcome[i] == SUCCESS)


def contested_bits(cell: int, robot: int, occ: np.ndarray | list[int], robot_at: np.ndarray | list[int],
                   nbrs: np.ndarray) -> int:
    """Bit k set when the cell in direction k of `robot` (standing on `cell`) is contested (`core.contested_bits`).

    A cell is contested when a human or another robot stands on it (`occ`
    counts both), or a robot of higher priority (a lower index, from
    `robot_at`: cell -> robot index or -1) stands next to it and so could
    enter it on this tick. Yielding only to higher priorities makes the bits
    asymmetric, which breaks the livelock of two robots that each back away
    from the other forever. `nbrs`: `neighbour_array(layout)`.
    """
    return int(core.contested_bits_entry(nbrs, np.asarray(occ, np.int64), np.asarray(robot_at, np.int64), cell, robot))


def move_humans(
    humans: list[int],
    occ: list[int],
    forbidden: np.ndarray,
    nbrs: np.ndarray,
    rng: np.random.Generator | core.RawStream,
    move_prob: float,
) -> None:
    """One tick of the humans' seeded random walk (`core.human_walk`), in place on the lists.

    Each human tries a step with probability `move_prob` in a random
    direction, and takes it only if the cell is on the grid, not `forbidden`
    (shelves, desks) and not occupied (`occ`: humans and robots per cell,
    updated as humans move). A `Generator` is drawn from as if one number at
    a time and left where the walk stopped; a `RawStream` is read on (its
    Generator is not synced: use it for a stream only the humans read).
    """
    stream = rng if isinstance(rng, core.RawStream) else core.RawStream(rng, refill=2 * len(humans) + 1)
    r = stream.reserve(2 * len(humans) + 1)
    h = np.array(humans, np.int64)
    o = np.array(occ, np.int64)
    hocc = np.zeros(len(occ), np.int64)
    np.add.at(hocc, h, 1)
    core.human_walk(nbrs, np.asarray(forbidden, np.bool_), o, hocc, h, r.raw, r.st, move_prob)
    if not isinstance(rng, core.RawStream):
        stream.sync()
    humans[:] = h.tolist()
    occ[:] = o.tolist()
