"""The PettingZoo adapter: `WarehouseEnv` wraps one `WarehouseSim` as a `ParallelEnv`.

Movement, collisions and rewards all happen in `warehouse.sim`; this module
only turns the simulation's state into observations, infos and spaces: robot
by robot for a few robots, from whole-grid numpy planes for many.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, Literal, cast

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.lib.stride_tricks import as_strided, sliding_window_view
from numpy.typing import NDArray
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from warehouse.encoding import EncodingName, StateEncoding
from warehouse.layout import MOVES, Layout
from warehouse.observation import FlatLayout, flat_layout, flatten
from warehouse.render import frame_ansi, frame_rgb
from warehouse.sim import (
    N_ACTIONS,
    OUTCOME_NAMES,
    RobotMetrics,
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
# Live robots from which `_report_numpy` beats `_report_python` (measured; see benchmarks/README.md).
VECTORISE_FROM = 16
TRUNCATED_OUTCOME = "truncated"
"""`infos[agent]["outcome"]` of a robot stopped by the time limit."""
# Action values as a dict: one look-up accepts any int-like 0–3 and yields the plain int.
_MOVES: dict[Any, int] = {a: a for a in range(N_ACTIONS)}


def _contested_by(lower: bool) -> tuple[tuple[int, ...], ...]:
    """Contested-neighbour bits caused by a robot or human at offset (dr, dc), as ``[dr + 2][dc + 2]``.

    Anyone on neighbour k sets bit k; a robot of lower index also sets the bit of every
    neighbour it stands next to (it could enter it), as in `warehouse.sim.contested_bits`.
    """
    table = []
    for dr in range(-2, 3):
        row = []
        for dc in range(-2, 3):
            bits = 0
            for k, (mr, mc) in enumerate(MOVES):
                if (dr, dc) == (mr, mc) or (lower and abs(dr - mr) + abs(dc - mc) == 1):
                    bits |= 1 << k
            row.append(bits)
        table.append(tuple(row))
    return tuple(table)


_CONTESTED_BY_ANY = _contested_by(lower=False)
_CONTESTED_BY_LOWER = _contested_by(lower=True)
_BITS = np.array([1 << k for k in range(N_ACTIONS)], dtype=np.intp)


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
    ``Discrete(4)`` for every robot:

    - 0: move up (row − 1)
    - 1: move down (row + 1)
    - 2: move left (column − 1)
    - 3: move right (column + 1)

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

    Every step hands out fresh arrays: the local views of one tick are views
    into one new (agents, 4, 2r+1, 2r+1) block, the action masks into one new
    (agents, 4) block. With fewer than `vectorise_from` (16) robots observed
    on a tick the observations are computed robot by robot in Python, from
    that many on with numpy over the whole grid; the values are the same
    either way (benchmarks/README.md has the speeds).

    ## Version History
    - v0: initial version. Within v0, infos of robots stopped by the time limit report
      ``outcome`` ``"truncated"`` (they said ``"running"`` before), and the
      ``observation="flat"`` option was added; the default Dict observations,
      rewards and transitions are unchanged.
    """

    metadata: dict[str, Any] = {
        "name": "warehouse_v0",
        "render_modes": ["ansi", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 8,
    }

    vectorise_from: int = VECTORISE_FROM
    """Robots observed on a tick from which observations come from whole-grid numpy planes
    instead of a Python loop per robot; both give the same values, the switch is for speed."""

    def __init__(
        self,
        config: WarehouseConfig | None = None,
        render_mode: str | None = None,
        encoding: EncodingName = "cell-dest-occ4",
        view_radius: int = 2,
        observation: ObservationForm = "dict",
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
        self.sim = WarehouseSim(self.config)
        layout = self.sim.layout
        self.encoding = StateEncoding.for_layout(encoding, layout)
        self.possible_agents = [f"robot_{i}" for i in range(self.sim.n_robots)]
        self.agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._live: list[int] = []
        self._tables = _tables(layout, self.config.has_shelves, view_radius)
        self._with_occ = self.encoding.occupancy_states > 1
        # The numpy path's per-tick scratch, owned by this env: the planes (see `_Tables`), the
        # robot and human marks last written into them, and every view window over them.
        self._planes = self._tables.planes.copy()
        self._plane_cells = self._planes.reshape(-1)
        self._marked_robots: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._marked_humans: NDArray[np.intp] = np.zeros(0, dtype=np.intp)
        self._windows = _windows(self._planes, layout, view_radius)
        # Cell -> index of the robot on it, robots for a human, robots + 1 if empty; the last
        # entry is the sentinel cell off the grid (`_Tables.neighbours`), always empty.
        self._occupant = np.zeros(layout.n_cells + 1, dtype=np.int32)
        self.flat_layout: FlatLayout = flat_layout(layout, view_radius)
        """Where each field of the ``"flat"`` observation lies (`warehouse.observation`)."""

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
                "action_mask": spaces.Box(0, 1, (N_ACTIONS,), np.int8),
            }
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return spaces.Discrete(N_ACTIONS)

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
        sim = self.sim
        sim.reset(seed=seed)
        self._live = sim.live
        self.agents = [self.possible_agents[i] for i in self._live]
        observations, _, _, _, infos = self._report(
            self.agents, self._live, self._live, [0.0] * sim.n_robots, False
        )
        if self.observation == "flat":
            observations = self._flatten(observations, infos)
        return observations, infos

    def step(self, actions: dict[str, Any]) -> Report:
        if not self.agents:
            raise RuntimeError(
                "step: the episode is over (no robot left on the floor); call reset()"
            )
        sim = self.sim
        agents, live = self.agents, self._live
        moves = [0] * sim.n_robots
        for agent, i in zip(agents, live, strict=True):
            try:
                # Anything equal to 0–3 (int, numpy integer, bool, 2.0) maps to the plain int,
                # as int() would; the rest takes the checked conversion.
                moves[i] = _MOVES[actions[agent]]
            except (KeyError, TypeError):
                moves[i] = _checked_action(actions, agent)
        sim_rewards = sim.step(moves)
        out_of_time = sim.t >= self.config.max_steps
        active = sim.active.tolist()
        on_floor = [i for i in live if active[i]]
        result = self._report(agents, live, on_floor, sim_rewards, out_of_time)
        if self.observation == "flat":
            result = (self._flatten(result[0], result[4]), *result[1:])
        if out_of_time:
            self._live, self.agents = [], []
        elif len(on_floor) < len(live):
            names = self.possible_agents
            self._live = on_floor
            self.agents = [names[i] for i in on_floor]
        # else nobody left: `agents` and `_live` stay as they are.
        return result

    # ----------------------------------------------------------------- observations
    def _report(
        self,
        agents: list[str],
        robots: list[int],
        on_floor: list[int],
        sim_rewards: list[float],
        out_of_time: bool,
    ) -> Report:
        """Observations, rewards, terminations, truncations and infos of `robots`, in one pass.

        `on_floor`: those of `robots` still on the floor (the others left on earlier ticks).
        A few robots are cheapest one by one in Python; many, with numpy over the whole grid.
        """
        if len(robots) >= self.vectorise_from:
            return self._report_numpy(agents, robots, on_floor, sim_rewards, out_of_time)
        return self._report_python(agents, robots, on_floor, sim_rewards, out_of_time)

    def _report_python(
        self,
        agents: list[str],
        robots: list[int],
        on_floor: list[int],
        sim_rewards: list[float],
        out_of_time: bool,
    ) -> Report:
        """`_report` robot by robot, each looking at the few robots and humans near it.

        Only robots on the floor and humans within the view radius (for the view) or two cells
        (for the contested bits) matter, so each robot checks the others' offsets instead of
        reading cells: the same bits as `warehouse.sim.contested_bits`, fewer look-ups.
        """
        sim = self.sim
        tables = self._tables
        pos, active, legs, leg, metrics = (
            sim.pos.tolist(), sim.active.tolist(), sim.legs.tolist(), sim.leg.tolist(), sim.metrics
        )
        rows, cols = tables.rows, tables.cols
        radius = self.view_radius
        reach = max(radius, 2)
        cells = [pos[i] for i in robots]
        # `take` copies: each tick hands out fresh arrays, channel 0 already filled in.
        views = tables.views.take(cells, axis=0)
        masks = tables.masks.take(cells, axis=0)
        others = [(j, rows[pos[j]], cols[pos[j]]) for j in on_floor]
        humans = [(rows[h], cols[h]) for h in sim.humans]
        dest_rows, dest_cols = tables.dest_rows, tables.dest_cols
        on_grid = tables.on_grid_bits
        n_dest = self.encoding.n_destinations
        with_occ = self._with_occ
        observations: dict[str, Observation] = {}
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        for n, agent in enumerate(agents):
            i = robots[n]
            cell = cells[n]
            row, col = rows[cell], cols[cell]
            bits = 0
            for j, r, c in others:
                dr, dc = r - row, c - col
                if -reach <= dr <= reach and -reach <= dc <= reach and j != i:
                    if -radius <= dr <= radius and -radius <= dc <= radius:
                        views[n, VIEW_ROBOTS, dr + radius, dc + radius] = 1
                    if -2 <= dr <= 2 and -2 <= dc <= 2:
                        bits |= (_CONTESTED_BY_LOWER if j < i else _CONTESTED_BY_ANY)[dr + 2][
                            dc + 2
                        ]
            for r, c in humans:
                dr, dc = r - row, c - col
                if -reach <= dr <= reach and -reach <= dc <= reach:
                    if -radius <= dr <= radius and -radius <= dc <= radius:
                        views[n, VIEW_HUMANS, dr + radius, dc + radius] = 1
                    if -2 <= dr <= 2 and -2 <= dc <= 2:
                        bits |= _CONTESTED_BY_ANY[dr + 2][dc + 2]
            now = leg[i]
            dest = legs[i][now]
            dr, dc = dest_rows[dest] - row, dest_cols[dest] - col
            if -radius <= dr <= radius and -radius <= dc <= radius:
                views[n, VIEW_DESTINATION, dr + radius, dc + radius] = 1
            # StateEncoding.encode, inlined.
            state = cell * n_dest + dest
            if with_occ:
                state = state * 16 + (bits & on_grid[cell])
            observations[agent] = {"state": state, "local_view": views[n], "action_mask": masks[n]}
            rewards[agent] = sim_rewards[i]
            terminations[agent] = not active[i]
            m = metrics[i]
            infos[agent] = _info(m, dest, now, row, col)
        truncations = _truncations(agents, robots, active, out_of_time)
        _mark_truncated(infos, truncations)
        return observations, rewards, terminations, truncations, infos

    def _report_numpy(
        self,
        agents: list[str],
        robots: list[int],
        on_floor: list[int],
        sim_rewards: list[float],
        out_of_time: bool,
    ) -> Report:
        """`_report` with the observations of all robots computed at once."""
        sim = self.sim
        pos, active, legs, leg, metrics = (
            sim.pos.tolist(), sim.active.tolist(), sim.legs.tolist(), sim.leg.tolist(), sim.metrics
        )
        cells = [pos[i] for i in robots]
        dests = [legs[i][leg[i]] for i in robots]
        views, masks, states = self._observe_numpy(robots, cells, dests, on_floor)
        rows, cols = self._tables.rows, self._tables.cols
        observations: dict[str, Observation] = {}
        rewards: dict[str, float] = {}
        terminations: dict[str, bool] = {}
        infos: dict[str, dict[str, Any]] = {}
        for agent, i, cell, dest, state, view, mask in zip(
            agents, robots, cells, dests, states, views, masks, strict=True
        ):
            observations[agent] = {"state": state, "local_view": view, "action_mask": mask}
            rewards[agent] = sim_rewards[i]
            terminations[agent] = not active[i]
            m = metrics[i]
            infos[agent] = _info(m, dest, leg[i], rows[cell], cols[cell])
        truncations = _truncations(agents, robots, active, out_of_time)
        _mark_truncated(infos, truncations)
        return observations, rewards, terminations, truncations, infos

    def _observe_numpy(
        self, robots: list[int], cells: list[int], dests: list[int], on_floor: list[int]
    ) -> tuple[NDArray[np.int8], NDArray[np.int8], list[int]]:
        """(views, masks, states) for all robots at once, read out of per-tick planes."""
        sim = self.sim
        tables = self._tables
        radius = self.view_radius
        ids = np.array(robots, dtype=np.intp)
        here = np.array(cells, dtype=np.intp)
        codes = np.array(dests, dtype=np.intp)
        if len(on_floor) == len(robots):
            floor_ids, floor = ids, here
        else:
            pos = sim.pos
            floor_ids = np.array(on_floor, dtype=np.intp)
            floor = np.array([pos[j] for j in on_floor], dtype=np.intp)
        humans = np.array(sim.humans, dtype=np.intp)
        # Robots and humans onto their planes, in place of last time's marks.
        plane_cells = self._plane_cells
        plane_cells[self._marked_robots] = 0
        plane_cells[self._marked_humans] = 0
        self._marked_robots = tables.robot_spots.take(floor)
        self._marked_humans = tables.human_spots.take(humans)
        plane_cells[self._marked_robots] = 1
        plane_cells[self._marked_humans] = 1
        # One gather copies every window: fresh arrays, channels 0–2 final.
        gathered = self._windows[tables.corner.take(here)]
        # Channel 3 holds each destination's number + 1 at its cell: keep this robot's only.
        destination = gathered[:, VIEW_DESTINATION]
        np.equal(destination, tables.dest_codes.take(codes)[:, None, None], out=destination)
        # int16 planes only for more than 126 destinations.
        views = cast(
            NDArray[np.int8], gathered if gathered.dtype == np.int8 else gathered.astype(np.int8)
        )
        # A robot on the floor is alone on its cell, so its own mark is the only one there;
        # a robot that left keeps seeing any robot that has since entered its cell.
        views[:, VIEW_ROBOTS, radius, radius] = 0
        if len(on_floor) < len(robots):
            active, robot_at = sim.active, sim.robot_at
            for n, i in enumerate(robots):
                if not active[i] and robot_at[cells[n]] >= 0:
                    views[n, VIEW_ROBOTS, radius, radius] = 1
        masks = tables.masks.take(here, axis=0)
        states = here * self.encoding.n_destinations + codes
        if self._with_occ:
            # contested_bits for all: neighbour j is contested when someone stands on it
            # (occupant <= robots) or a robot of lower index stands next to it.
            occupant = self._occupant
            occupant[:] = sim.n_robots + 1
            occupant[humans] = sim.n_robots
            occupant[floor] = floor_ids  # after the humans: a robot's index wins
            contested = occupant[tables.neighbours.take(here, axis=0)] <= sim.n_robots
            # [n, q, k]: who stands on neighbour q of neighbour k; four (n, 4) minima, not a
            # reduction over a short axis (ten times slower).
            second = occupant[tables.second_neighbours.take(here, axis=0)]
            nearest = np.minimum(
                np.minimum(second[:, 0], second[:, 1]), np.minimum(second[:, 2], second[:, 3])
            )
            contested |= nearest < ids[:, None]
            states = states * 16 + contested @ _BITS
        return views, masks, states.tolist()

    def _flatten(
        self, observations: dict[str, Observation], infos: dict[str, dict[str, Any]]
    ) -> dict[str, Observation]:
        """The Dict observations as flat vectors (`warehouse.observation.flatten`); each
        robot's action mask moves into its info entry as ``"action_mask"``."""
        agents = list(observations)
        if not agents:
            return {}
        sim, index = self.sim, self.agent_index
        robots = [index[agent] for agent in agents]
        parts = [cast(dict[str, Any], observations[agent]) for agent in agents]
        masks = np.stack([p["action_mask"] for p in parts])
        if self._with_occ:
            # The occupancy states end in the contested bits.
            bits = [p["state"] & 15 for p in parts]
        else:
            bits = [sim.occupancy_bits(i) for i in robots]
        pos, legs, leg = sim.pos, sim.legs, sim.leg
        flat = flatten(
            self.flat_layout,
            np.stack([p["local_view"] for p in parts]),
            masks,
            bits,
            [pos[i] for i in robots],
            [legs[i][leg[i]] for i in robots],
            [leg[i] for i in robots],
            sim.t / self.config.max_steps,
        )
        for agent, mask in zip(agents, masks, strict=True):
            infos[agent]["action_mask"] = mask
        return dict(zip(agents, flat, strict=True))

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


def _truncations(
    agents: list[str], robots: list[int], active: list[bool], out_of_time: bool
) -> dict[str, bool]:
    """Time-limit truncation: every robot still on the floor once ``max_steps`` ticks have passed."""
    if out_of_time:
        return {agent: active[i] for agent, i in zip(agents, robots, strict=True)}
    return dict.fromkeys(agents, False)


def _mark_truncated(infos: dict[str, dict[str, Any]], truncations: dict[str, bool]) -> None:
    """A robot stopped by the time limit reports ``outcome`` ``"truncated"`` (not ``"running"``)."""
    for agent, cut in truncations.items():
        if cut:
            infos[agent]["outcome"] = TRUNCATED_OUTCOME


def _checked_action(actions: dict[str, Any], agent: str) -> int:
    """``actions[agent]`` as an int in 0–3, or the error saying why not."""
    try:
        action = actions[agent]
    except KeyError:
        raise KeyError(f"actions: no action for live agent {agent!r}") from None
    move = int(action)
    if not 0 <= move < N_ACTIONS:
        raise ValueError(f"actions: {agent} got {move}, expected 0–{N_ACTIONS - 1}")
    return move


@dataclass(frozen=True, eq=False)
class _Tables:
    """Read-only look-ups for one (layout, shelves, view radius), shared by every env on it.

    The numpy path reads local views out of `planes`: the grid padded by the view radius,
    one int8 per cell and view channel, channel last. Channel 0 holds the static obstacles
    (the padding included), 1 and 2 the robots and humans of the tick (each env fills its
    own copy), 3 the number + 1 of the destination on each destination cell. The window of
    the view at ``cell`` starts at padded cell ``corner[cell]``.
    """

    views: NDArray[np.int8]
    """(cells, 4, 2r+1, 2r+1): the view of an empty floor around every cell, channel 0 filled."""
    masks: NDArray[np.int8]
    """(cells, 4): `WarehouseSim.static_mask` for a robot on every cell."""
    rows: tuple[int, ...]
    """Row of every flat cell."""
    cols: tuple[int, ...]
    """Column of every flat cell."""
    on_grid_bits: tuple[int, ...]
    """Bit k set for every cell whose neighbour in direction k is on the grid."""
    dest_rows: tuple[int, ...]
    """Row of every destination."""
    dest_cols: tuple[int, ...]
    """Column of every destination."""
    planes: NDArray[np.int8 | np.int16]
    """(height + 2r, width + 2r, 4), robots and humans empty; int16 for over 126 destinations."""
    robot_spots: NDArray[np.intp]
    """Flat index into `planes` of every cell's robot mark."""
    human_spots: NDArray[np.intp]
    """Flat index into `planes` of every cell's human mark."""
    dest_codes: NDArray[np.int8 | np.int16]
    """Every destination's mark on channel 3 of `planes`: its number + 1."""
    corner: NDArray[np.intp]
    """Padded flat cell of the top-left corner of every cell's view window."""
    neighbours: NDArray[np.intp]
    """(cells + 1, 4): `Layout.neighbours` with -1 replaced by the sentinel cell ``cells``."""
    second_neighbours: NDArray[np.intp]
    """(cells + 1, 4, 4): [c, q, k] is neighbour q of neighbour k of c (sentinel: sentinel)."""


@functools.lru_cache(maxsize=32)
def _tables(layout: Layout, has_shelves: bool, radius: int) -> _Tables:
    height, width, n_cells = layout.height, layout.width, layout.n_cells
    k = 2 * radius + 1
    padded = np.ones((height + 2 * radius, width + 2 * radius), dtype=np.int8)
    inner = padded[radius : radius + height, radius : radius + width]
    inner[:] = layout.shelf_mask.reshape(height, width) if has_shelves else 0
    views = np.zeros((n_cells, N_VIEW_CHANNELS, k, k), dtype=np.int8)
    views[:, VIEW_STATIC] = sliding_window_view(padded, (k, k)).reshape(n_cells, k, k)

    shelf = layout.shelf_mask
    masks = np.array(
        [
            [1 if j >= 0 and not (has_shelves and shelf[j]) else 0 for j in nbrs]
            for nbrs in layout.neighbours
        ],
        dtype=np.int8,
    )

    padded_width = padded.shape[1]
    rows, cols = np.divmod(np.arange(n_cells), width)
    at = (rows + radius) * padded_width + cols + radius  # every cell, padded
    n_dest = len(layout.destinations)
    code_type = np.int8 if n_dest < np.iinfo(np.int8).max else np.int16
    planes = np.zeros((*padded.shape, N_VIEW_CHANNELS), dtype=code_type)
    planes[:, :, VIEW_STATIC] = padded
    flat = planes.reshape(-1)
    for d, cell in enumerate(layout.destinations):
        flat[at[layout.index(cell)] * N_VIEW_CHANNELS + VIEW_DESTINATION] = d + 1

    neighbours = np.array(layout.neighbours + ((-1,) * N_ACTIONS,), dtype=np.intp)
    neighbours[neighbours < 0] = n_cells
    tables = _Tables(
        views=views,
        masks=masks,
        rows=tuple(rows.tolist()),
        cols=tuple(cols.tolist()),
        on_grid_bits=tuple(
            sum(1 << k for k, j in enumerate(nbrs) if j >= 0) for nbrs in layout.neighbours
        ),
        dest_rows=tuple(r for r, _ in layout.destinations),
        dest_cols=tuple(c for _, c in layout.destinations),
        planes=planes,
        robot_spots=at * N_VIEW_CHANNELS + VIEW_ROBOTS,
        human_spots=at * N_VIEW_CHANNELS + VIEW_HUMANS,
        dest_codes=np.arange(1, n_dest + 1, dtype=code_type),
        corner=rows * padded_width + cols,
        neighbours=neighbours,
        second_neighbours=neighbours[neighbours].transpose(0, 2, 1).copy(),
    )
    for array in (
        tables.views,
        tables.masks,
        tables.planes,
        tables.robot_spots,
        tables.human_spots,
        tables.dest_codes,
        tables.corner,
        tables.neighbours,
        tables.second_neighbours,
    ):
        array.setflags(write=False)
    return tables


def _windows(
    planes: NDArray[np.int8 | np.int16], layout: Layout, radius: int
) -> NDArray[np.int8 | np.int16]:
    """A read-only (corners, 4, 2r+1, 2r+1) view of `planes`: [p] is the view window whose
    top-left corner is padded flat cell p (see `_Tables.corner`)."""
    k = 2 * radius + 1
    padded_width = planes.shape[1]
    n_corners = (layout.height - 1) * padded_width + layout.width
    channel = planes.strides[2]
    return as_strided(
        planes,
        shape=(n_corners, N_VIEW_CHANNELS, k, k),
        strides=(N_VIEW_CHANNELS * channel, channel, planes.strides[0], planes.strides[1]),
        writeable=False,
    )


def parallel_env(**kwargs: Any) -> WarehouseEnv:
    """The parallel environment: ``parallel_env(config=..., render_mode=..., encoding=...,
    view_radius=..., observation="dict" | "flat")``."""
    return WarehouseEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv[str, Observation, Any]:
    """The same environment with turn-by-turn (AEC) stepping, order-enforced by PettingZoo."""
    return parallel_to_aec(WarehouseEnv(**kwargs))


def _info(m: RobotMetrics, dest: int, leg: int, row: int, col: int) -> dict[str, Any]:
    """One robot's info entry (see the class docstring)."""
    return {
        "deliveries": m.deliveries,
        "collisions": m.collisions,
        "steps": m.steps,
        "outcome": OUTCOME_NAMES[m.outcome],
        "destination": dest,
        "leg": leg,
        "cell": [row, col],
    }
