"""The PettingZoo adapter: `WarehouseEnv` wraps one `WarehouseSim` as a `ParallelEnv`.

Movement, collisions and rewards all happen in `warehouse.sim`; this module
only turns the simulation's state into observations, infos and spaces (the
step and the observations of all robots from one compiled call, `warehouse.core.step_observe`;
a reset likewise, `warehouse.core.reset_observe`).
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Iterator
from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from warehouse import core
from warehouse.encoding import EncodingName, StateEncoding
from warehouse.observation import FlatLayout, flat_layout
from warehouse.render import frame_ansi, frame_rgb
from warehouse.sim import (
    N_ACTIONS,
    OUTCOME_NAMES,
    WarehouseConfig,
    WarehouseSim,
)

Observation = dict[str, Any] | NDArray[np.float32]
ObservationForm = Literal["dict", "flat"]
# What `step` returns: observations, rewards, terminations, truncations, infos.
Report = tuple[
    dict[str, Observation],
    dict[str, float],
    dict[str, bool],
    dict[str, bool],
    dict[str, dict[str, Any]],
]
# Local-view channels.
VIEW_STATIC, VIEW_ROBOTS, VIEW_HUMANS, VIEW_DESTINATION = 0, 1, 2, 3
N_VIEW_CHANNELS = 4
TRUNCATED_OUTCOME = "truncated"
"""`infos[agent]["outcome"]` of a robot stopped by the time limit."""
_BLOCK_BYTES = 1 << 17
"""About the size of the blocks the ticks' fresh observation blocks are cut from."""


# pettingzoo ships no type information, so mypy sees ParallelEnv as Any.
class WarehouseEnv(ParallelEnv[str, Observation, Any]):  # type: ignore[misc]
    """Delivery robots on a warehouse grid, one PettingZoo agent per robot.

    ## Description
    A grid warehouse (by default the 21×21 floor of thesis Table 11) with
    shelves, operation desks, delivery goals, humans and robots. Every robot
    is an agent ``robot_i`` and all of them move at once on each tick. The
    curriculum stage of the `WarehouseConfig` decides what is on the floor:

    1. free space: one robot, no shelves, a random start and a random
       destination (a desk or a goal); moving off the grid leaves it in place;
    2. shelves: moving into a shelf or off the grid is a collision;
    3. humans walk the floor (a seeded random walk) and are obstacles too;
    4. desk operation: robot *i* fetches an object at desk ``i mod desks``,
       takes it to its goal and returns to its desk.

    Robots that enter the same cell or swap cells collide. A robot leaves the
    floor (its agent terminates) when it collides or finishes its task. The
    rules live in `warehouse.sim.WarehouseSim`, which this class wraps.

    ## Action Space
    ``Discrete(4)`` for every robot (``Discrete(5)`` with ``WarehouseConfig(wait=True)``):

    - 0: move up (row − 1)
    - 1: move down (row + 1)
    - 2: move left (column − 1)
    - 3: move right (column + 1)
    - 4: wait (stay on the cell; only with ``wait=True``; ``action_mask`` always allows it)

    ## Observation Space
    A ``gymnasium.spaces.Dict`` per robot; ``r`` is `view_radius`, cells are
    (row, column) with (0, 0) the top-left corner:

    | Key | Space | Element | Meaning |
    |---|---|---|---|
    | ``"state"`` | ``Discrete(n_states)`` | – | The tabular state of `warehouse.encoding.StateEncoding`: ``cell·D + dest`` for ``"cell-dest"``, ``(cell·D + dest)·16 + occ`` for ``"cell-dest-occ4"``; ``cell`` = row·width + column, ``dest`` the destination index (desks then goals, reading order), ``D`` = desks + goals, bit k of ``occ`` set when the neighbour in action direction k is contested (`WarehouseSim.occupancy_bits`). |
    | ``"local_view"`` | ``Box(0, 1, (4, 2r+1, 2r+1), int8)`` | ``[0, y, x]`` | 1 when cell (row + y − r, column + x − r) is off the grid, or holds a shelf (stages 2–4; stage 1 has no shelves). |
    | | | ``[1, y, x]`` | 1 when another robot still on the floor stands there. |
    | | | ``[2, y, x]`` | 1 when a human stands there. |
    | | | ``[3, y, x]`` | 1 when it is this robot's current destination. |
    | ``"action_mask"`` | ``Box(0, 1, (4,), int8)`` | ``[a]`` | 1 when action a neither runs into a shelf nor leaves the grid (`WarehouseSim.static_mask`); it says nothing about robots and humans. |

    The view is centred on the robot: ``local_view[:, r, r]`` is its own cell.
    The observation that comes with a robot's last step describes the cell it
    ended on (the cell it tried to leave, if it collided).

    With ``observation="flat"`` each robot observes one
    ``Box(low, high, (n,), float32)`` instead, for learners and wrappers that
    take a single Box (SuperSuit's ``black_death_v3``, Stable-Baselines3). Its
    elements, in order (``k = 2r + 1``, ``D`` = desks + goals, ``H`` × ``W``
    the grid; `warehouse.observation` builds it and `flat_layout` names every
    field's slice):

    | Field | Length | Range | Meaning |
    |---|---|---|---|
    | ``local_view`` | 4·k·k | {0, 1} | ``local_view`` above, flattened in C order (channel, view row, view column). |
    | ``action_mask`` | 4 | {0, 1} | ``action_mask`` above. |
    | ``contested`` | 4 | {0, 1} | Bit k of `WarehouseSim.occupancy_bits` (whatever the `encoding`): the neighbour in direction k holds a human or robot, or a robot of lower index stands next to it. |
    | ``position`` | 2 | [0, 1] | row / (H − 1), column / (W − 1). |
    | ``destination_offset`` | 2 | [−1, 1] | (destination row − row) / (H − 1), (destination column − column) / (W − 1). |
    | ``destination`` | D | {0, 1} | One-hot destination index, as in the state. |
    | ``leg`` | 3 | {0, 1} | One-hot leg (stage 4: 0 to the desk, 1 to the goal, 2 back; stages 1–3: always 0). |
    | ``time`` | 1 | [0, 1] | Ticks elapsed / ``max_steps``. |

    On the default 21×21 layout with ``r = 2`` that is 100 + 4 + 4 + 2 + 2 + 6
    + 3 + 1 = 122 elements. The action mask stays reachable as PettingZoo's
    masked-action examples expect: ``infos[agent]["action_mask"]`` (int8, flat
    form only) and ``env.action_mask(agent)`` (either form).

    ## Reward
    With K = `WarehouseConfig.reward_k` (100 by default), per robot and tick:

    - stage 1 (eq. 3.20): K on reaching the destination, 0 otherwise;
    - stages 2–3 (eq. 3.21): K on reaching the destination, −K on hitting an
      obstacle (a shelf, the edge of the grid, a human or another robot),
      0 otherwise;
    - stage 4 (eq. 3.22): K on reaching the goal with the object, K on
      returning to the desk afterwards, −K on hitting an obstacle, 0
      otherwise (picking the object up at the desk earns nothing).

    ## Starting State
    Stages 1–3: the robot starts on a random free cell, not its destination.
    Stage 4: robots start on the layout's ``R`` cells (random free cells with
    `WarehouseConfig.random_starts`) and draw a random goal each; humans start
    on the ``H`` cells.

    ## Episode End
    A robot's agent *terminates* when it collides (−K) or finishes its task
    (+K): it is removed from ``agents``. When ``max_steps`` ticks have passed
    every robot still on the floor is *truncated*. The episode is over when
    ``agents`` is empty.

    ## Information
    ``infos[agent]`` holds ``"deliveries"`` (objects delivered), ``"collisions"``,
    ``"steps"`` (ticks the robot moved), ``"outcome"`` (one of
    `warehouse.sim.OUTCOME_NAMES`: ``"running"``, ``"success"``, ``"hit shelf
    or wall"``, ``"hit human"``, ``"hit robot"``; ``"truncated"`` for a robot
    stopped by the time limit), ``"destination"`` (index as
    in the state), ``"leg"`` (stage 4: 0 to the desk, 1 to the goal, 2 back)
    and ``"cell"`` ([row, column]); with ``observation="flat"`` also
    ``"action_mask"`` (the Dict form's ``action_mask``).

    ## Arguments
    ```python
    from warehouse.env import parallel_env
    env = parallel_env(config=WarehouseConfig(stage=4), render_mode="rgb_array",
                       encoding="cell-dest-occ4", view_radius=2)
    ```
    - `config`: the `WarehouseConfig` (layout, stage, robots, humans, K,
      ``max_steps``, human motion); None → the default stage-4 warehouse.
    - `render_mode`: ``"ansi"`` (text, `warehouse.render.frame_ansi`),
      ``"rgb_array"`` (`warehouse.render.frame_rgb`) or None.
    - `encoding`: ``"cell-dest-occ4"`` (default) or ``"cell-dest"``, the
      tabular state in ``obs["state"]``.
    - `view_radius`: cells the local view reaches on each side (default 2).
    - `observation`: ``"dict"`` (default) or ``"flat"`` (one float32 Box, above).

    ``reset(seed=...)`` seeds the simulation's one generator (starts,
    destinations, goals, humans); ``reset()`` without a seed continues it, so
    a seed given only to the first reset makes a whole run reproducible.
    ``options`` are accepted and ignored.

    - `infos`: True (default) fills ``infos[agent]`` as described above;
      False leaves every entry an empty dict (PettingZoo's minimum) and saves
      building them on every step, for learners that never read them.

    Every step hands out fresh arrays for what changes: the local views of one
    tick are rows of a (robots, 4, 2r+1, 2r+1) block, and the flat vectors
    rows of a (robots, F) block, that no other tick writes (a tick's block is
    one slice of a ~128 KiB block shared by consecutive ticks, so an
    observation kept keeps that much memory alive). An action mask depends on the
    robot's cell only, so it is that cell's own **read-only** int8 array, the
    same object every time a robot stands there (it never changes, so it can
    be kept; writing to it raises ``ValueError``; `action_mask` gives a
    writable copy). A step is one compiled call (`warehouse.core.step_observe`:
    the tick, then every live robot's observation, reward and leaving flag;
    `warehouse.core.step_observe_flat` writes the flat vectors instead of the
    views; both through their ``_at`` forms, which take the ~45 arrays as one
    table, `warehouse.core.step_table`); a reset is one too
    (`warehouse.core.reset_observe`, `reset_observe_flat`: the simulation's
    reset, then the same).

    ## Version History
    - v0: initial version. Within v0, infos of robots stopped by the time limit report
      ``outcome`` ``"truncated"`` (they said ``"running"`` before), and the
      ``observation="flat"`` option was added; the default Dict observations,
      rewards and transitions are unchanged. Since the compiled flat step, action masks
      are their cell's read-only arrays (same values; they were writable copies).
    """

    metadata: dict[str, Any] = {
        "name": "warehouse_v0",
        "render_modes": ["ansi", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 8,
    }

    def __init__(
        self,
        config: WarehouseConfig | None = None,
        render_mode: str | None = None,
        encoding: EncodingName = "cell-dest-occ4",
        view_radius: int = 2,
        observation: ObservationForm = "dict",
        infos: bool = True,
    ) -> None:
        if view_radius < 0:
            raise ValueError(f"view_radius: must not be negative, got {view_radius}")
        if observation not in ("dict", "flat"):
            raise ValueError(f"observation: expected 'dict' or 'flat', got {observation!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            # A warning, not an error: PettingZoo's render_test builds the env with "human" first.
            gymnasium.logger.warn(
                f"render_mode: {render_mode!r} is not supported "
                f"(expected one of {self.metadata['render_modes']}); render() will return None"
            )
        self.config = config if config is not None else WarehouseConfig()
        self.render_mode = render_mode
        self.view_radius = view_radius
        self.observation = observation
        self.infos = infos
        """Whether `step` and `reset` fill ``infos[agent]`` (else each is an empty dict)."""
        self.sim = WarehouseSim(self.config)
        layout = self.sim.layout
        self.encoding = StateEncoding.for_layout(encoding, layout)
        self.possible_agents = [f"robot_{i}" for i in range(self.sim.n_robots)]
        self.agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._with_occ = self.encoding.occupancy_states > 1
        # Every robot's observation integers, reward and leaving flag, written in place by one kernel
        # call per tick (`warehouse.core.step_observe`: the step and the observations at once); its
        # compiled code is looked up once (the arguments are always arrays of these types).
        n, k = self.sim.n_robots, 2 * view_radius + 1
        self._which = np.zeros(n, np.int64)
        """Robots on the floor, in `agents` order (the first ``_count[0]``; the kernel keeps them)."""
        self._count = np.zeros(1, np.int64)
        self._obs_ints = np.zeros((n, core.N_OBS_INTS), np.int64)
        self._obs_rewards = np.zeros(n, np.float64)
        self._obs_gone = np.zeros(n, np.bool_)
        self._move_bytes = bytearray(n)
        """The live robots' actions, in `agents` order (one slice assignment checks 0–255 ints)."""
        self._n_actions = self.config.n_actions
        self.flat_layout: FlatLayout = flat_layout(layout, view_radius, self._n_actions)
        """Where each field of the ``"flat"`` observation lies (`warehouse.observation`)."""
        self._flat = observation == "flat"
        # A robot's action mask depends on its cell only: one read-only array per cell, handed out as is.
        self._cell_masks = [_frozen(row) for row in self.sim.grid.static_mask[:, : self._n_actions]]
        # A tick's fresh observation block (its first `len(agents)` rows are handed out) is one of the
        # ticks of a bigger block allocated every `_BLOCK_BYTES` or so: a step takes the next one.
        row_shape = (self.flat_layout.size,) if self._flat else (N_VIEW_CHANNELS, k, k)
        row_bytes = int(np.prod(row_shape)) * (4 if self._flat else 1)
        self._block_shape = (max(1, _BLOCK_BYTES // max(1, n * row_bytes)), n, *row_shape)
        self._block_dtype = np.float32 if self._flat else np.int8
        self._compile()

    def _compile(self) -> None:
        """Look up the compiled kernels for this env's arrays, and make the views of its buffers
        (again after unpickling: pickle copies views)."""
        sim = self.sim
        n = sim.n_robots
        self._moves = np.frombuffer(self._move_bytes, np.uint8)
        # The first m rows of the per-tick buffers, for every m (slicing anew each tick costs more).
        self._cuts = [(self._obs_ints[:m], self._obs_rewards[:m], self._obs_gone[:m]) for m in range(n + 1)]
        self._cut_cells = [self._obs_ints[:m, core.OBS_CELL] for m in range(n + 1)]
        # The flat form without infos reads only the robots' cells (for their masks): one short row to convert.
        self._literal = {(on, leaving): [(_no_agents, self._obs_ints[:0]),
                                         *((_literal_tick(m, self._flat, on, leaving),
                                            self._cut_cells[m] if self._flat and not on else self._obs_ints[:m])
                                           for m in range(1, min(n, _LITERAL_TICKS) + 1))]
                         for on in (False, True) for leaving in (False, True)}
        """`_literal_tick` by `infos`, leaving and number of agents, each with the rows it reads (`_obs_ints`'
        first rows, or their cells) (generated functions do not pickle)."""
        self._scratch_masks = np.zeros((n, self._n_actions), np.int8)
        """The Dict form's masks, written by the kernel; robots get `_cell_masks`."""
        self._blocks: Iterator[NDArray[Any]] = iter(())
        """The fresh per-tick blocks left in the current big block (`_next_block`)."""
        spec = self.flat_layout
        # What the kernels take after the sim's own arrays, all but the tick's fresh block.
        if self._flat:  # the flat vectors straight from the world: no view or mask block
            ends: tuple[Any, ...] = (spec.cell_positions, spec.dest_positions, spec.at)
        else:
            ends = (self._scratch_masks,)
        self._observe_tail: tuple[Any, ...] = (sim.layout.width, self._with_occ, self._which, self._count,
                                               self._obs_ints, *ends)
        self._step_tail: tuple[Any, ...] = (sim.layout.width, self._with_occ, self._which, self._count,
                                            self._moves, self._obs_ints, self._obs_rewards, self._obs_gone, *ends)
        block = self._next_block()
        reset_kernel = core.reset_observe_flat if self._flat else core.reset_observe
        self._reset_observe = core.compiled(reset_kernel, (*sim._reset_types(), *self._observe_tail, block))
        self._bind_step()
        self._bind_agents([])

    def _bind_step(self) -> None:
        """The step kernel's compiled code and arguments, for the sim's current `_step_args`."""
        sim = self.sim
        self._step_args = sim._step_args
        """The sim's arrays the step kernel was bound to (`WarehouseSim.human_rng` may replace them)."""
        call = (*sim._step_args, *self._step_tail)
        if core.ARGUMENT_TABLES:  # the ~45 arrays as one table (`core.step_table`), unboxed at once
            self._step_arrays = call
            """The arrays the step table points into (kept alive with it)."""
            self._step_call: tuple[Any, ...] = core.step_table(call)
            """The step kernel's arguments but the tick's fresh block."""
            kernel: Any = core.step_observe_flat_at if self._flat else core.step_observe_at
        else:
            self._step_call = call
            kernel = core.step_observe_flat if self._flat else core.step_observe
        self._step_kernel = core.compiled(kernel, (*self._step_call, self._next_block()))

    def _next_block(self) -> NDArray[Any]:
        """A fresh (robots, ...) block for one tick's observations (flat vectors or local views)."""
        block = next(self._blocks, None)
        if block is None:
            self._blocks = iter(np.empty(self._block_shape, self._block_dtype))
            block = next(self._blocks)
        return block

    def _bind_agents(self, agents: list[str]) -> None:
        """Make `agents` the live agents, with what `step` keeps per agents list."""
        self.agents = agents
        self._bound = agents
        """The `agents` list the following are for (a step checks it is still `agents`)."""
        self._pick: Any = None
        """``actions`` → the live agents' actions as a tuple (two agents or more; made on first use)."""
        self._all_false: dict[str, bool] | None = None
        """Terminations and truncations of a tick nobody left in (copied; made on first use)."""

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for name in ("_reset_observe", "_step_kernel", "_step_call", "_step_args", "_step_arrays", "_moves", "_cuts",
                     "_cut_cells",
                     "_observe_tail", "_step_tail", "_scratch_masks", "_blocks", "_literal",
                     "_pick"):
            state.pop(name, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        agents = self.agents
        self._compile()  # compiled code does not pickle; views of this copy's buffers
        self._bind_agents(agents)

    # ----------------------------------------------------------------- spaces
    # Cached per (env, agent) so each agent keeps one space object (seeding it sticks);
    # the cache holds the env alive, an accepted cost for a handful of envs per process.
    @functools.cache  # noqa: B019
    def observation_space(self, agent: str) -> spaces.Dict | spaces.Box:
        self._check_agent(agent)
        if self.observation == "flat":
            return self.flat_layout.space()
        k = 2 * self.view_radius + 1
        return spaces.Dict(
            {
                "state": spaces.Discrete(self.encoding.n_states),
                "local_view": spaces.Box(0, 1, (N_VIEW_CHANNELS, k, k), np.int8),
                "action_mask": spaces.Box(0, 1, (self._n_actions,), np.int8),
            }
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return spaces.Discrete(self._n_actions)

    def action_mask(self, agent: str) -> NDArray[np.int8]:
        """1 for each move of `agent` that neither runs into a shelf nor leaves the grid.

        The mask of the cell the robot stands on now (for a robot that left the floor, the
        cell it left from): the ``action_mask`` of its latest observation or info entry.
        """
        self._check_agent(agent)
        return np.array(self.sim.static_mask(self.agent_index[agent]), dtype=np.int8)

    def _check_agent(self, agent: str) -> None:
        if agent not in self.agent_index:
            raise KeyError(
                f"agent: unknown agent {agent!r} (expected one of {', '.join(self.possible_agents)})"
            )

    # ----------------------------------------------------------------- episode
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        # One compiled call: the sim's reset, then every robot's observation (and flat vector).
        block = self._next_block()
        n = self.sim.reset_with(self._reset_observe, (*self._observe_tail, block), seed)
        possible = self.possible_agents
        agents = possible.copy() if n == len(possible) else [possible[i] for i in self._which[:n].tolist()]
        self._bind_agents(agents)
        return self._observations_infos(agents, block, False)

    def step(self, actions: dict[str, Any]) -> Report:
        agents = self.agents
        if agents is not self._bound:  # someone assigned `agents`
            self._bind_agents(agents)
        n = len(agents)
        if not n:
            raise RuntimeError(
                "step: the episode is over (no robot left on the floor); call reset()"
            )
        try:
            # Ints 0–255 (and numpy integers, bools) go straight in; the kernel rejects those past the last
            # action.
            if n == 1:
                self._move_bytes[0] = actions[agents[0]]
            else:
                pick = self._pick
                if pick is None:
                    pick = self._pick = operator.itemgetter(*agents)
                self._move_bytes[:n] = pick(actions)
        except (KeyError, TypeError, ValueError):  # a missing agent, a float, a negative number ...
            self._move_bytes[:n] = [_checked_action(actions, agent, self._n_actions) for agent in agents]
        if self.sim._step_args is not self._step_args:
            self._bind_step()
        # The kernel steps, observes and fills the first n rows of a fresh block (views, or flat vectors);
        # the Dict form's masks go to a scratch block: robots get their cell's read-only mask.
        block = next(self._blocks, None)
        if block is None:
            block = self._next_block()
        result = self._step_kernel(*self._step_call, block)
        cell_masks = self._cell_masks
        _, rewards, gone = self._cuts[n]
        if n <= _LITERAL_TICKS:
            if not result:  # nobody left: the five dicts as literal displays
                tick, rows = self._literal[self.infos, False][n]
                return tick(agents, block, rewards.tolist(), rows.tolist(), cell_masks)
            if result == core.SOMEONE_LEFT:  # the same, the terminations from the leaving flags
                tick, rows = self._literal[self.infos, True][n]
                left = gone.tolist()
                report = tick(agents, block, rewards.tolist(), rows.tolist(), cell_masks, left)
                self._bind_agents([agent for agent, out in zip(agents, left, strict=False) if not out])
                return report
        # zip without strict: the lengths agree by construction, `agents` comes first (the block's rows
        # past n are not taken) and strict's end check costs more than the dicts themselves here.
        if result:  # someone left, the time is up, or an error
            if result < 0:  # nothing stepped
                _checked_action(actions, agents[-result - 1], self._n_actions)  # raises: not an action
                raise AssertionError("step: the kernel rejected a valid action")  # pragma: no cover
            if result & core.HUMANS_RAN_OUT:
                raise RuntimeError(f"step: the episode ran past max_steps ({self.config.max_steps}); call reset()")
            left = gone.tolist()
            terminations = dict(zip(agents, left, strict=False))
            out_of_time = bool(result & core.OUT_OF_TIME)
            if out_of_time:  # every robot still on the floor
                truncations = {agent: not out for agent, out in zip(agents, left, strict=False)}
                self._bind_agents([])
            else:
                truncations = dict.fromkeys(agents, False)
                self._bind_agents([agent for agent, out in zip(agents, left, strict=False) if not out])
        else:  # the common tick: everyone stays (`agents` and the kernel's `_which` stay as they are)
            out_of_time = False
            all_false = self._all_false
            if all_false is None:
                all_false = self._all_false = dict.fromkeys(agents, False)
            terminations = all_false.copy()
            truncations = all_false.copy()
        observations, infos = self._observations_infos(agents, block, out_of_time)
        return observations, dict(zip(agents, rewards.tolist(), strict=False)), terminations, truncations, infos

    def _observations_infos(self, agents: list[str], block: NDArray[Any], out_of_time: bool
                            ) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        """The observations and infos of `agents` (the robots the kernel observed into the first
        rows of `_obs_ints` and of `block`), for a reset or a tick (`out_of_time`: the step limit
        was reached)."""
        n = len(agents)
        cell_masks = self._cell_masks
        if not self._flat:
            rows = self._cuts[n][0].tolist()
            if self.infos:
                return _observations_and_infos(agents, rows, block, cell_masks, out_of_time)
            return _observations(agents, rows, block, cell_masks), {agent: {} for agent in agents}
        if self.infos:
            rows = self._cuts[n][0].tolist()
            infos = self._infos(agents, rows, out_of_time)
            for agent, row in zip(agents, rows, strict=False):
                infos[agent]["action_mask"] = cell_masks[row[core.OBS_CELL]]
        else:
            infos = {agent: {"action_mask": cell_masks[cell]}
                     for agent, cell in zip(agents, self._cut_cells[n].tolist(), strict=False)}
        return dict(zip(agents, block, strict=False)), infos

    # ----------------------------------------------------------------- observations
    def _infos(self, agents: list[str], rows: list[list[int]], out_of_time: bool) -> dict[str, dict[str, Any]]:
        """``infos`` of `agents` from their `observe_robots` rows (empty dicts with ``infos=False``)."""
        if not self.infos:
            return {agent: {} for agent in agents}
        names = OUTCOME_NAMES
        infos = {
            agent: {"deliveries": deliveries, "collisions": collisions, "steps": steps,
                    "outcome": names[outcome], "destination": dest, "leg": leg, "cell": [row, col]}
            for agent, (_, _, dest, deliveries, collisions, steps, outcome, leg, row, col, _, _) in zip(
                agents, rows, strict=False)
        }
        if out_of_time:
            for agent, row in zip(agents, rows, strict=False):
                if row[core.OBS_ACTIVE]:
                    infos[agent]["outcome"] = TRUNCATED_OUTCOME
        return infos

    # ----------------------------------------------------------------- rendering
    def render(self) -> str | NDArray[np.uint8] | None:
        if self.render_mode == "ansi":
            return frame_ansi(self.sim)
        if self.render_mode == "rgb_array":
            return frame_rgb(self.sim)
        gymnasium.logger.warn(
            f"render: render_mode is {self.render_mode!r}; pass one of "
            f"{self.metadata['render_modes']} to the constructor to get frames"
        )
        return None

    def close(self) -> None:
        """Nothing to release: rendering is headless."""


def _observations(
    agents: list[str], rows: list[list[int]], views: NDArray[np.int8], cell_masks: list[NDArray[np.int8]]
) -> dict[str, Observation]:
    """The Dict observations of `agents`: state from their `observe_robots` rows, the first rows of the
    tick's fresh view block, and their cells' read-only masks."""
    cell = core.OBS_CELL
    return {
        agent: {"state": row[0], "local_view": view, "action_mask": cell_masks[row[cell]]}
        for agent, row, view in zip(agents, rows, views, strict=False)
    }


_LITERAL_TICKS = 16
"""Ticks with up to this many agents on the floor and nobody leaving build their dicts by `_literal_tick`."""


def _no_agents(*_: Any) -> Report:  # pragma: no cover - a step refuses an empty `agents` first
    raise AssertionError("a tick without agents")


@functools.cache
def _literal_tick(n: int, flat: bool, infos: bool, leaving: bool = False) -> Callable[..., Report]:
    """What `WarehouseEnv.step` returns on a tick of `n` agents nobody leaves, as a function of the agents,
    the tick's block, the rewards, the `observe_robots` rows (the flat form without infos: only their
    `OBS_CELL` entries) and the cells' masks. With `leaving`: a tick before the step limit that some
    leave, the terminations from one more argument, the agents' leaving flags.

    The same dicts as the general path, built as literal displays ``{a0: …, a1: …}`` by a function
    written for `n` (``dict(zip(...))`` and comprehensions cost 3–4× as much for a few agents).
    """
    def row(k: int, col: int) -> str:
        if flat and not infos:  # the rows are the cells
            assert col == core.OBS_CELL
            return f"w{k}"
        return f"w{k}[{col}]"

    def obs(k: int) -> str:
        if flat:
            return f"b[{k}]"
        return (f"{{'state': {row(k, core.OBS_STATE)}, 'local_view': b[{k}], "
                f"'action_mask': m[{row(k, core.OBS_CELL)}]}}")

    def info(k: int) -> str:
        fields = []
        if infos:
            fields = [f"'deliveries': {row(k, core.OBS_DELIVERIES)}", f"'collisions': {row(k, core.OBS_COLLISIONS)}",
                      f"'steps': {row(k, core.OBS_STEPS)}", f"'outcome': names[{row(k, core.OBS_OUTCOME)}]",
                      f"'destination': {row(k, core.OBS_DEST)}", f"'leg': {row(k, core.OBS_LEG)}",
                      f"'cell': [{row(k, core.OBS_ROW)}, {row(k, core.OBS_COL)}]"]
        if flat:
            fields.append(f"'action_mask': m[{row(k, core.OBS_CELL)}]")
        return "{" + ", ".join(fields) + "}"

    ks = range(n)
    agents = ", ".join(f"a{k}" for k in ks)
    rows = ", ".join(f"w{k}" for k in ks)
    rewards = ", ".join(f"r{k}" for k in ks)

    def display(value: Callable[[int], str]) -> str:
        return "{" + ", ".join(f"a{k}: {value(k)}" for k in ks) + "}"

    leaves = ", ".join(f"d{k}" for k in ks)
    source = (f"def tick(a, b, r, w, m{', d' if leaving else ''}):\n"
              f"    {agents}, = a\n    {rows}, = w\n    {rewards}, = r\n"
              + (f"    {leaves}, = d\n" if leaving else "")
              + f"    return ({display(obs)}, {display(lambda k: f'r{k}')}, "
              f"{display(lambda k: f'd{k}' if leaving else 'False')}, "
              f"{display(lambda k: 'False')}, {display(info)})\n")
    namespace: dict[str, Any] = {"names": OUTCOME_NAMES}
    exec(source, namespace)  # noqa: S102 - our own source, from ints and fixed names
    return namespace["tick"]  # type: ignore[no-any-return]


def _observations_and_infos(
    agents: list[str], rows: list[list[int]], views: NDArray[np.int8], cell_masks: list[NDArray[np.int8]],
    out_of_time: bool,
) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
    """`_observations` and `WarehouseEnv._infos` (infos on) in one pass over the rows."""
    names = OUTCOME_NAMES
    observations: dict[str, Observation] = {}
    infos: dict[str, dict[str, Any]] = {}
    for agent, (state, _, dest, deliveries, collisions, steps, outcome, leg, r, c, active, cell), view in zip(
            agents, rows, views, strict=False):
        observations[agent] = {"state": state, "local_view": view, "action_mask": cell_masks[cell]}
        infos[agent] = {"deliveries": deliveries, "collisions": collisions, "steps": steps,
                        "outcome": TRUNCATED_OUTCOME if out_of_time and active else names[outcome],
                        "destination": dest, "leg": leg, "cell": [r, c]}
    return observations, infos


def _frozen(mask: NDArray[Any]) -> NDArray[np.int8]:
    """`mask` as a read-only int8 array of its own."""
    out = np.array(mask, dtype=np.int8)
    out.setflags(write=False)
    return out


def _checked_action(actions: dict[str, Any], agent: str, n_actions: int = N_ACTIONS) -> int:
    """``actions[agent]`` as an int in 0–3, or the error saying why not."""
    try:
        action = actions[agent]
    except KeyError:
        raise KeyError(f"actions: no action for live agent {agent!r}") from None
    move = int(action)
    if not 0 <= move < n_actions:
        raise ValueError(f"actions: {agent} got {move}, expected 0–{n_actions - 1}")
    return move


def parallel_env(**kwargs: Any) -> WarehouseEnv:
    """The parallel environment: ``parallel_env(config=..., render_mode=..., encoding=...,
    view_radius=..., observation="dict" | "flat")``."""
    return WarehouseEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv[str, Observation, Any]:
    """The same environment with turn-by-turn (AEC) stepping, order-enforced by PettingZoo."""
    return parallel_to_aec(WarehouseEnv(**kwargs))
