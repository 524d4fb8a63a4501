"""The warehouse simulation core: pure Python/numpy state and transitions.

This is the one truth for "what happens when a robot moves"; the PettingZoo
adapter (`warehouse.env`), the Q-learning trainer and the benchmarks all drive
`WarehouseSim`. No gymnasium or pettingzoo import here.

Rules (thesis 3.4.1–3.4.4, eqs. 3.20–3.22):

* Actions 0–3 move a robot up, down, left, right by one cell.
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

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from warehouse.layout import Layout, LayoutError, default_layout

Stage = Literal[1, 2, 3, 4]
HumanMotion = Literal["random_walk", "static"]
N_ACTIONS = 4
ACTION_NAMES = ("up", "down", "left", "right")

# Why a robot's episode ended (or 0 while it runs).
RUNNING, SUCCESS, CRASH_STATIC, CRASH_HUMAN, CRASH_ROBOT = 0, 1, 2, 3, 4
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
        if self.max_steps < 1:
            raise ValueError(f"max_steps: must be at least 1, got {self.max_steps}")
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


class UniformStream:
    """Uniform [0, 1) draws from a `Generator`, fetched in blocks: one numpy call per `block` draws.

    Per-draw calls into numpy cost more than the simulation step itself; the
    stream keeps every draw a pure function of the generator's state.
    """

    def __init__(self, rng: np.random.Generator, block: int = 2048) -> None:
        self.rng = rng
        self.block = block
        self._buf: list[float] = []
        self._i = 0

    def random(self) -> float:
        i = self._i
        if i >= len(self._buf):
            self._buf = self.rng.random(self.block).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]

    def below(self, n: int) -> int:
        """A uniform integer in [0, n)."""
        return int(self.random() * n)


class WarehouseSim:
    """Mutable state of one warehouse episode; `reset` then `step` until `done`."""

    def __init__(self, config: WarehouseConfig | None = None) -> None:
        self.config = config if config is not None else WarehouseConfig()
        lay = self.config.layout
        self.layout = lay
        self.n_robots = self.config.n_robots
        self.n_humans = self.config.n_humans
        self._nbrs = lay.neighbours
        self.neighbours = lay.neighbours
        """Per flat cell, the cell each action leads to (-1: off the grid)."""
        self._blocked = lay.shelf_mask.tolist() if self.config.has_shelves else [False] * lay.n_cells
        self.static_masks: list[list[int]] = [
            [1 if (j >= 0 and not self._blocked[j]) else 0 for j in self._nbrs[c]] for c in range(lay.n_cells)
        ]
        desk_cells = {lay.index(d) for d in lay.desks}
        self._human_forbidden = [self._blocked[i] or i in desk_cells for i in range(lay.n_cells)]
        self._desk_dest = [i % len(lay.desks) for i in range(self.n_robots)]
        self._dest_cells = [lay.index(d) for d in lay.destinations]
        self._n_desks = len(lay.desks)
        self._start_cells = [lay.index(c) for c in lay.robot_starts]
        self._floor = [i for i in range(lay.n_cells) if not self._blocked[i]]
        self._human_floor = [i for i in range(lay.n_cells) if not self._human_forbidden[i]]
        self.rng = np.random.default_rng()
        self.reset()

    # ----------------------------------------------------------------- reset
    def reset(self, seed: int | np.random.SeedSequence | None = None, rng: np.random.Generator | None = None) -> None:
        """Start a new episode. `rng` (if given) is used as is; else a generator is made from `seed`."""
        if rng is not None:
            self.rng = rng
        elif seed is not None or not hasattr(self, "_seeded"):
            self.rng = np.random.default_rng(seed)
        self._seeded = True
        self.human_rng = UniformStream(self.rng.spawn(1)[0], block=256)
        cfg = self.config
        self.t = 0
        self.metrics = [RobotMetrics() for _ in range(self.n_robots)]
        self.active = [True] * self.n_robots
        self.live: list[int] = list(range(self.n_robots))
        """Indices of the robots still on the floor (kept in step with `active`)."""
        self.occ = [0] * self.layout.n_cells
        self.robot_at = [-1] * self.layout.n_cells
        self.pos: list[int] = [-1] * self.n_robots
        self.legs: list[list[int]] = []
        self.leg = [0] * self.n_robots
        # Humans first, so that no robot starts on a human (or on another robot).
        self.humans: list[int] = [self.layout.index(c) for c in self.layout.human_starts[: self.n_humans]]
        for h in self.humans:
            self.occ[h] += 1
        if cfg.stage < 4:
            for i in range(self.n_robots):
                dest = int(self.rng.integers(len(self._dest_cells)))
                self.legs.append([dest])
                self._place(i, self._random_free_cell(avoid=self._dest_cells[dest]))
        else:
            starts = self._stage4_starts()
            goal_draw = self.rng.integers(len(self.layout.goals), size=self.n_robots)
            for i in range(self.n_robots):
                desk = self._desk_dest[i]
                goal = self._n_desks + int(goal_draw[i])
                self._place(i, starts[i])
                self.legs.append([desk, goal, desk])
                if starts[i] == self._dest_cells[desk]:
                    self.leg[i] = LEG_DELIVER

    def _place(self, i: int, cell: int) -> None:
        self.pos[i] = cell
        self.occ[cell] += 1
        self.robot_at[cell] = i

    def _random_free_cell(self, avoid: int) -> int:
        while True:
            cell = self._floor[int(self.rng.integers(len(self._floor)))]
            if cell != avoid and self.occ[cell] == 0:
                return cell

    def _stage4_starts(self) -> list[int]:
        if not self.config.random_starts:
            return self._start_cells[: self.n_robots]
        floor = [c for c in self._floor if not self.occ[c]]
        picks = self.rng.choice(len(floor), size=self.n_robots, replace=False)
        return [floor[int(k)] for k in picks]

    # ----------------------------------------------------------------- queries
    def destination(self, i: int) -> int:
        """Index (into `layout.destinations`) of where robot `i` is heading now."""
        return self.legs[i][self.leg[i]]

    def occupancy_bits(self, i: int) -> int:
        """Contested-neighbour bits of robot `i` (see `contested_bits`)."""
        return contested_bits(self.pos[i], i, self.occ, self.robot_at, self._nbrs)

    def static_mask(self, i: int) -> list[int]:
        """1 for each action that does not run robot `i` into a shelf or off the grid (a shared list: do not modify)."""
        return self.static_masks[self.pos[i]]

    @property
    def done(self) -> bool:
        return not self.live or self.t >= self.config.max_steps

    @property
    def truncated(self) -> bool:
        return self.t >= self.config.max_steps and bool(self.live)

    # ----------------------------------------------------------------- step
    def step(self, actions: list[int]) -> list[float]:
        """Apply one action per robot (ignored for inactive robots); return each robot's reward."""
        k = self.config.reward_k
        n = self.n_robots
        rewards = [0.0] * n
        nbrs, blocked, occ, pos, active = self._nbrs, self._blocked, self.occ, self.pos, self.active
        robot_at = self.robot_at
        humans = set(self.humans)
        stage1 = self.config.stage == 1
        targets = [-1] * n
        crashed = [0] * n
        live = self.live
        for i in live:
            target = nbrs[pos[i]][actions[i]]
            if target < 0:
                if stage1:
                    target = pos[i]
                else:
                    crashed[i] = CRASH_STATIC
            elif blocked[target]:
                crashed[i] = CRASH_STATIC
            elif target in humans:
                crashed[i] = CRASH_HUMAN
            targets[i] = target
        self._robot_collisions(targets, crashed)
        for i in live:
            m = self.metrics[i]
            m.steps += 1
            occ[pos[i]] -= 1
            if robot_at[pos[i]] == i:
                robot_at[pos[i]] = -1
            if crashed[i]:
                rewards[i] = -k
                m.collisions += 1
                m.outcome = crashed[i]
                active[i] = False
                continue
            pos[i] = targets[i]
            occ[pos[i]] += 1
            robot_at[pos[i]] = i
            rewards[i] = self._arrive(i)
        self.live = [i for i in live if active[i]]
        if self.humans and self.config.human_motion == "random_walk":
            self._move_humans()
        self.t += 1
        return rewards

    def _robot_collisions(self, targets: list[int], crashed: list[int]) -> None:
        """Mark robots entering the same cell, or swapping cells, as crashed."""
        pos = self.pos
        movers = [i for i in self.live if not crashed[i]]
        if len(movers) < 2:
            return
        seen: dict[int, int] = {}
        for i in movers:
            j = seen.get(targets[i])
            if j is not None:
                crashed[i] = crashed[j] = CRASH_ROBOT
            else:
                seen[targets[i]] = i
        at = {pos[i]: i for i in movers}
        for i in movers:
            j = at.get(targets[i])
            if j is not None and j != i and targets[j] == pos[i]:
                crashed[i] = crashed[j] = CRASH_ROBOT

    def _arrive(self, i: int) -> float:
        """Reward for robot `i` now standing on its cell; advances its delivery legs."""
        legs = self.legs[i]
        if self.pos[i] != self._dest_cells[legs[self.leg[i]]]:
            return 0.0
        k = self.config.reward_k
        m = self.metrics[i]
        if self.config.stage < 4:
            m.outcome = SUCCESS
            self._leave(i)
            return k
        leg = self.leg[i]
        if leg == LEG_PICK:
            self.leg[i] = LEG_DELIVER
            return 0.0
        if leg == LEG_DELIVER:
            m.deliveries += 1
            self.leg[i] = LEG_RETURN
            return k
        m.outcome = SUCCESS
        self._leave(i)
        return k

    def _leave(self, i: int) -> None:
        self.active[i] = False
        self.occ[self.pos[i]] -= 1
        self.robot_at[self.pos[i]] = -1

    def _move_humans(self) -> None:
        move_humans(self.humans, self.occ, self._human_forbidden, self._nbrs, self.human_rng, self.config.human_move_prob)

    # ----------------------------------------------------------------- views
    def robot_cells(self) -> list[int]:
        """Flat cells of the robots still on the floor."""
        return [p for p, a in zip(self.pos, self.active, strict=True) if a]

    def success(self, i: int) -> bool:
        return self.metrics[i].outcome == SUCCESS


def contested_bits(
    cell: int, robot: int, occ: list[int], robot_at: list[int], nbrs: tuple[tuple[int, int, int, int], ...]
) -> int:
    """Bit k set when the cell in direction k of `robot` (standing on `cell`) is contested.

    A cell is contested when a human or another robot stands on it (`occ`
    counts both), or a robot of higher priority (a lower index, from
    `robot_at`: cell -> robot index or -1) stands next to it and so could
    enter it on this tick. Yielding only to higher priorities makes the bits
    asymmetric, which breaks the livelock of two robots that each back away
    from the other forever.
    """
    bits = 0
    if robot == 0:  # nobody outranks robot 0: only occupied cells count
        for k, j in enumerate(nbrs[cell]):
            if j >= 0 and occ[j]:
                bits |= 1 << k
        return bits
    for k, j in enumerate(nbrs[cell]):
        if j < 0:
            continue
        if occ[j]:
            bits |= 1 << k
            continue
        for jj in nbrs[j]:
            if jj >= 0 and 0 <= robot_at[jj] < robot:
                bits |= 1 << k
                break
    return bits


def move_humans(
    humans: list[int],
    occ: list[int],
    forbidden: list[bool],
    nbrs: tuple[tuple[int, int, int, int], ...],
    rng: UniformStream | np.random.Generator,
    move_prob: float,
) -> None:
    """One tick of the humans' seeded random walk, in place.

    Each human tries a step with probability `move_prob` in a random
    direction, and takes it only if the cell is on the grid, not `forbidden`
    (shelves, desks) and not occupied (`occ`: humans and robots per cell,
    updated as humans move). A plain `Generator` is accepted and drawn from
    one number at a time.
    """
    if not isinstance(rng, UniformStream):
        rng = UniformStream(rng, block=1)
    for h in range(len(humans)):
        if rng.random() >= move_prob:
            continue
        cur = humans[h]
        target = nbrs[cur][rng.below(N_ACTIONS)]
        if target < 0 or forbidden[target] or occ[target]:
            continue
        occ[cur] -= 1
        occ[target] += 1
        humans[h] = target
