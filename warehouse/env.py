"""The PettingZoo adapter: `WarehouseEnv` wraps one `WarehouseSim` as a `ParallelEnv`.

Movement, collisions and rewards all happen in `warehouse.sim`; this module
only turns the simulation's state into observations, infos and spaces.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from warehouse.encoding import EncodingName, StateEncoding
from warehouse.layout import Layout
from warehouse.render import frame_ansi, frame_rgb
from warehouse.sim import N_ACTIONS, OUTCOME_NAMES, WarehouseConfig, WarehouseSim

Observation = dict[str, Any]
# Local-view channels.
VIEW_STATIC, VIEW_ROBOTS, VIEW_HUMANS, VIEW_DESTINATION = 0, 1, 2, 3
N_VIEW_CHANNELS = 4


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
    or wall"``, ``"hit human"``, ``"hit robot"``), ``"destination"`` (index as
    in the state), ``"leg"`` (stage 4: 0 to the desk, 1 to the goal, 2 back)
    and ``"cell"`` ([row, column]).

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

    ``reset(seed=...)`` seeds the simulation's one generator (starts,
    destinations, goals, humans); ``reset()`` without a seed continues it, so
    a seed given only to the first reset makes a whole run reproducible.
    ``options`` are accepted and ignored.

    ## Version History
    - v0: initial version.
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
    ) -> None:
        if view_radius < 0:
            raise ValueError(f"view_radius: must not be negative, got {view_radius}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            # A warning, not an error: PettingZoo's render_test builds the env with "human" first.
            gymnasium.logger.warn(
                f"render_mode: {render_mode!r} is not supported "
                f"(expected one of {self.metadata['render_modes']}); render() will return None"
            )
        self.config = config if config is not None else WarehouseConfig()
        self.render_mode = render_mode
        self.view_radius = view_radius
        self.sim = WarehouseSim(self.config)
        layout = self.sim.layout
        self.encoding = StateEncoding.for_layout(encoding, layout)
        self.possible_agents = [f"robot_{i}" for i in range(self.sim.n_robots)]
        self.agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self._live: list[int] = []
        has_shelves = self.config.has_shelves
        self._views = _static_views(layout, has_shelves, view_radius)
        self._masks = _static_masks(layout, has_shelves)
        self._dest_cells = [layout.index(c) for c in layout.destinations]
        self._with_occ = self.encoding.occupancy_states > 1

    # ----------------------------------------------------------------- spaces
    # Cached per (env, agent) so each agent keeps one space object (seeding it sticks);
    # the cache holds the env alive, an accepted cost for a handful of envs per process.
    @functools.cache  # noqa: B019
    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_agent(agent)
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

    def _check_agent(self, agent: str) -> None:
        if agent not in self.agent_index:
            raise KeyError(
                f"agent: unknown agent {agent!r} (expected one of {', '.join(self.possible_agents)})"
            )

    # ----------------------------------------------------------------- episode
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Observation], dict[str, dict[str, Any]]]:
        self.sim.reset(seed=seed)
        self._live = [i for i in range(self.sim.n_robots) if self.sim.active[i]]
        self.agents = [self.possible_agents[i] for i in self._live]
        return self._observations(self.agents, self._live), self._infos(self.agents, self._live)

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, Observation],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        if not self.agents:
            raise RuntimeError(
                "step: the episode is over (no robot left on the floor); call reset()"
            )
        sim = self.sim
        agents, live = self.agents, self._live
        moves = [0] * sim.n_robots
        for agent, i in zip(agents, live, strict=True):
            try:
                action = int(actions[agent])
            except KeyError:
                raise KeyError(f"actions: no action for live agent {agent!r}") from None
            if not 0 <= action < N_ACTIONS:
                raise ValueError(f"actions: {agent} got {action}, expected 0–{N_ACTIONS - 1}")
            moves[i] = action
        sim_rewards = sim.step(moves)
        active = sim.active
        out_of_time = sim.t >= self.config.max_steps
        rewards = {agent: sim_rewards[i] for agent, i in zip(agents, live, strict=True)}
        terminations = {agent: not active[i] for agent, i in zip(agents, live, strict=True)}
        truncations = {
            agent: out_of_time and active[i] for agent, i in zip(agents, live, strict=True)
        }
        observations = self._observations(agents, live)
        infos = self._infos(agents, live)
        if out_of_time:
            self._live, self.agents = [], []
        else:
            self._live = [i for i in live if active[i]]
            self.agents = [self.possible_agents[i] for i in self._live]
        return observations, rewards, terminations, truncations, infos

    # ----------------------------------------------------------------- observations
    def _observations(self, agents: list[str], robots: list[int]) -> dict[str, Observation]:
        sim = self.sim
        width = sim.layout.width
        radius = self.view_radius
        k = 2 * radius + 1
        pos, active = sim.pos, sim.active
        cells = [pos[i] for i in robots]
        # `take` copies: each step hands out fresh arrays, channel 0 already filled in.
        views = self._views.take(cells, axis=0)
        masks = self._masks.take(cells, axis=0)
        on_floor = [(j, divmod(pos[j], width)) for j in range(sim.n_robots) if active[j]]
        humans = [divmod(h, width) for h in sim.humans]
        encode = self.encoding.encode
        dest_cells = self._dest_cells
        with_occ = self._with_occ
        out: dict[str, Observation] = {}
        for n, (agent, i) in enumerate(zip(agents, robots, strict=True)):
            row, col = divmod(cells[n], width)
            top, left = row - radius, col - radius
            view = views[n]
            for j, (r, c) in on_floor:
                if j != i and 0 <= r - top < k and 0 <= c - left < k:
                    view[VIEW_ROBOTS, r - top, c - left] = 1
            for r, c in humans:
                if 0 <= r - top < k and 0 <= c - left < k:
                    view[VIEW_HUMANS, r - top, c - left] = 1
            dest = sim.destination(i)
            r, c = divmod(dest_cells[dest], width)
            if 0 <= r - top < k and 0 <= c - left < k:
                view[VIEW_DESTINATION, r - top, c - left] = 1
            bits = sim.occupancy_bits(i) if with_occ else 0
            out[agent] = {
                "state": encode(cells[n], dest, bits),
                "local_view": view,
                "action_mask": masks[n],
            }
        return out

    def _infos(self, agents: list[str], robots: list[int]) -> dict[str, dict[str, Any]]:
        sim = self.sim
        width = sim.layout.width
        infos: dict[str, dict[str, Any]] = {}
        for agent, i in zip(agents, robots, strict=True):
            m = sim.metrics[i]
            r, c = divmod(sim.pos[i], width)
            infos[agent] = {
                "deliveries": m.deliveries,
                "collisions": m.collisions,
                "steps": m.steps,
                "outcome": OUTCOME_NAMES[m.outcome],
                "destination": sim.destination(i),
                "leg": sim.leg[i],
                "cell": [r, c],
            }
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


@functools.lru_cache(maxsize=32)
def _static_views(layout: Layout, has_shelves: bool, radius: int) -> NDArray[np.int8]:
    """The local view of an empty floor around every flat cell: (cells, 4, 2r+1, 2r+1), channel 0 filled."""
    padded = np.ones((layout.height + 2 * radius, layout.width + 2 * radius), dtype=np.int8)
    inner = padded[radius : radius + layout.height, radius : radius + layout.width]
    inner[:] = layout.shelf_mask.reshape(layout.height, layout.width) if has_shelves else 0
    k = 2 * radius + 1
    windows = sliding_window_view(padded, (k, k)).reshape(layout.n_cells, k, k)
    views = np.zeros((layout.n_cells, N_VIEW_CHANNELS, k, k), dtype=np.int8)
    views[:, VIEW_STATIC] = windows
    views.setflags(write=False)
    return views


@functools.lru_cache(maxsize=32)
def _static_masks(layout: Layout, has_shelves: bool) -> NDArray[np.int8]:
    """`WarehouseSim.static_mask` for a robot on every flat cell, as one (cells, 4) table."""
    shelf = layout.shelf_mask
    masks = np.array(
        [
            [1 if j >= 0 and not (has_shelves and shelf[j]) else 0 for j in nbrs]
            for nbrs in layout.neighbours
        ],
        dtype=np.int8,
    )
    masks.setflags(write=False)
    return masks


def parallel_env(**kwargs: Any) -> WarehouseEnv:
    """The parallel environment: ``parallel_env(config=..., render_mode=..., encoding=..., view_radius=...)``."""
    return WarehouseEnv(**kwargs)


def env(**kwargs: Any) -> AECEnv[str, Observation, Any]:
    """The same environment with turn-by-turn (AEC) stepping, order-enforced by PettingZoo."""
    return parallel_to_aec(WarehouseEnv(**kwargs))
