"""`WarehouseVecEnv`: N warehouses stepped at once by the compiled core, numpy arrays in and out.

For learners that bring their own algorithm and want many transitions per
second: one call steps every warehouse (`warehouse.core` kernels, no Python
per robot), and resets finished ones in the same call.

## Arrays

``N`` = `num_envs`, ``R`` = robots per warehouse, ``A`` = actions (4).

| name | shape, dtype | meaning |
|---|---|---|
| ``obs["state"]`` | (N, R) int64 | the tabular state of `warehouse.encoding` (as the PettingZoo env's ``obs["state"]``) |
| ``obs["action_mask"]`` | (N, R, A) int8 | 1 where the move neither hits a shelf nor leaves the grid (as the PettingZoo env's; also for robots off the floor, whose actions are ignored) |
| ``obs["cell"]`` | (N, R) int64 | the robot's flat cell (row · width + column) |
| ``obs["destination"]`` | (N, R) int64 | where it is heading (desks then goals) |
| ``obs["active"]`` | (N, R) bool | still on the floor; robots off the floor ignore their actions and get reward 0 |
| ``obs["leg"]``, ``obs["tick"]`` | (N, R), (N,) int64 | the robot's leg (0 desk, 1 goal, 2 back), the warehouse's ticks so far |
| ``obs["contested"]`` | (N, R) int64 | the contested-neighbour bits (bit k: direction k), as `WarehouseSim.occupancy_bits` |
| ``obs["local_view"]`` | (N, R, 4, k, k) int8 | ``observation="flat"`` only: the PettingZoo env's local view (``k = 2·view_radius + 1``) |
| ``obs["flat"]`` | (N, R, F) float32 | ``observation="flat"`` only: the PettingZoo env's flat observation, `warehouse.observation.flatten`'s layout (F elements) |
| ``rewards`` | (N, R) float64 | this step's reward (eqs. 3.20–3.22) |
| ``terminations`` | (N, R) bool | the robot left the floor on this step (delivered and returned, or collided) |
| ``truncations`` | (N, R) bool | the step limit ended the episode with the robot still on the floor |

Auto-reset (same step): when a warehouse's episode ends (no robot on the
floor, or ``max_steps`` ticks), the returned ``obs`` already belong to its
next episode; ``infos["final_obs"]`` holds the observations the episode
ended with and ``infos["_final"]`` (N,) marks the warehouses that reset.

Seeding: ``reset(seed=s)`` gives warehouse i the generator
``np.random.default_rng([s, i])`` (or pass one seed per warehouse); every
start, destination, goal and human step of that warehouse comes from it, so
each warehouse's run is reproducible on its own. (The PettingZoo env draws
its humans from a child generator per episode instead; the two do not give
identical streams.)

Gymnasium's vector API, where it fits PettingZoo's many agents: `num_envs`,
`single_action_space`, `single_observation_space` (per robot), `reset`,
`step`, `close`; actions are one (N, R) integer array.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from warehouse import core
from warehouse.encoding import EncodingName, StateEncoding
from warehouse.observation import flat_layout, flatten
from warehouse.sim import WarehouseConfig, make_grid


class _Batch(NamedTuple):
    """`core.State` fields with a leading warehouse axis."""

    pos: np.ndarray
    active: np.ndarray
    leg: np.ndarray
    legs: np.ndarray
    deliveries: np.ndarray
    collisions: np.ndarray
    steps: np.ndarray
    outcome: np.ndarray
    occ: np.ndarray
    robot_at: np.ndarray
    human_occ: np.ndarray
    humans: np.ndarray
    t: np.ndarray
    rewards: np.ndarray
    targets: np.ndarray
    crashed: np.ndarray
    seen: np.ndarray
    mover_at: np.ndarray
    work: np.ndarray


_PER_CELL = ("occ", "robot_at", "human_occ", "seen", "mover_at")


def _batch(n_envs: int, n_robots: int, n_humans: int, n_cells: int) -> _Batch:
    """The episode arrays of `n_envs` warehouses; the per-cell ones as int16 (a quarter of the memory
    an int64 row takes, so that many warehouses' cells stay in the caches) when the counts fit."""
    one = core.new_state(n_robots, n_humans, n_cells)
    small = n_robots + n_humans < np.iinfo(np.int16).max
    return _Batch(*[np.repeat(a[None], n_envs, axis=0).astype(np.int16 if small and name in _PER_CELL else a.dtype)
                    for name, a in zip(core.State._fields, one, strict=True)])


class _Out(NamedTuple):
    """The observation arrays the kernels write (one set for the current, one for the final observations)."""

    states: np.ndarray
    masks: np.ndarray
    cells: np.ndarray
    dests: np.ndarray
    live: np.ndarray
    bits: np.ndarray
    views: np.ndarray
    legs: np.ndarray
    ticks: np.ndarray


@core.inlined
def _observe_env(g: core.Grid, b: _Batch, e: int, with_occ: bool, o: _Out, width: int) -> None:
    """Warehouse e's observations into row e of `o` (`core.observe_all`, plus cells, legs, on-floor flags)."""
    o.ticks[e] = b.t[e, 0]
    core.observe_all(g.nbrs, g.static_mask, g.dest_cells, g.blocked, b.pos[e], b.leg[e], b.legs[e], b.occ[e],
                     b.robot_at[e], b.human_occ[e], width, with_occ, o.states[e], o.masks[e], o.bits[e],
                     o.dests[e], o.views[e])
    pos, leg, active, cells, legs_out, live = b.pos[e], b.leg[e], b.active[e], o.cells[e], o.legs[e], o.live[e]
    for i in range(pos.size):
        cells[i] = pos[i]
        legs_out[i] = leg[i]
        live[i] = active[i]


@core.inlined
def _reset_env(g: core.Grid, b: _Batch, e: int, raw: np.ndarray, st: np.ndarray) -> None:
    core.reset_episode(g.stage, g.dest_cells, g.floor, g.starts, g.human_starts, g.desk_of, g.n_desks, g.n_goals,
                       b.pos[e], b.active[e], b.leg[e], b.legs[e], b.deliveries[e], b.collisions[e], b.steps[e],
                       b.outcome[e], b.occ[e], b.robot_at[e], b.human_occ[e], b.humans[e], b.t[e], raw[e], st[e],
                       g.random_starts, b.work[e])


@core.inlined
def _low(st: np.ndarray, width: int, per_step: int) -> bool:
    """Whether some warehouse has fewer than `per_step` unread raw outputs left."""
    low = False
    for e in range(st.shape[0]):
        if width - st[e, 0] < per_step:
            low = True
    return low


@core.hot
def _reset_all(g: core.Grid, b: _Batch, raw: np.ndarray, st: np.ndarray, with_occ: bool, width: int,
               o: _Out) -> None:
    for e in range(b.pos.shape[0]):
        _reset_env(g, b, e, raw, st)
        _observe_env(g, b, e, with_occ, o, width)


@core.hot
def _step_all(g: core.Grid, b: _Batch, actions: np.ndarray, raw: np.ndarray, st: np.ndarray, with_occ: bool,
              width: int, o: _Out, rewards: np.ndarray, terms: np.ndarray, truncs: np.ndarray, final: np.ndarray,
              f: _Out, per_step: int) -> int:
    """Every warehouse one tick (`core.world_tick`), its observations, and a reset where the episode ended
    (the observations it ended with into `f`).

    Returns the flat index of the first action outside 0..A-1 (then nothing is stepped); else -1, or
    -2 when some warehouse is left with fewer than `per_step` raw outputs (refill before the next step).
    """
    n = b.pos.shape[1]
    n_actions = g.nbrs.shape[1]
    for e in range(actions.shape[0]):
        for i in range(n):
            if actions[e, i] < 0 or actions[e, i] >= n_actions:
                return int(e * n + i)
    max_steps = g.max_steps
    for e in range(b.pos.shape[0]):
        active, t = b.active[e], b.t[e]
        for i in range(n):
            terms[e, i] = active[i]  # on the floor before the tick
        core.world_tick(g.nbrs, g.blocked, g.human_forbidden, g.dest_cells, g.stage, g.reward_k, g.n_desks,
                        g.human_move_prob if g.human_walk else -1.0, b.pos[e], active, b.targets[e], b.crashed[e], b.leg[e], b.legs[e],
                        b.occ[e], b.robot_at[e], b.human_occ[e], b.humans[e], b.seen[e], b.mover_at[e], b.work[e],
                        b.steps[e], b.collisions[e], b.deliveries[e], b.outcome[e], b.rewards[e], t, raw[e], st[e],
                        actions[e])
        core.wait_costs(g.nbrs.shape[1], g.wait_cost, actions[e], b.targets[e], b.crashed[e], b.rewards[e])
        out_of_time = t[0] >= max_steps
        over = core._over(t, max_steps, active)
        for i in range(n):
            was = terms[e, i]
            rewards[e, i] = b.rewards[e, i] if was else 0.0
            terms[e, i] = was and not active[i]
            truncs[e, i] = out_of_time and active[i]
        final[e] = over
        if over:
            _observe_env(g, b, e, with_occ, f, width)
            _reset_env(g, b, e, raw, st)
        _observe_env(g, b, e, with_occ, o, width)
    return -2 if _low(st, raw.shape[1], per_step) else -1


class WarehouseVecEnv:
    """`num_envs` copies of one `WarehouseConfig`, stepped together (see the module docstring)."""

    metadata: dict[str, Any] = {"autoreset_mode": "same-step"}

    def __init__(self, num_envs: int, config: WarehouseConfig | None = None,
                 encoding: EncodingName = "cell-dest-occ4", observation: str = "dict", view_radius: int = 2) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs: must be at least 1, got {num_envs}")
        if observation not in ("dict", "flat"):
            raise ValueError(f"observation: expected 'dict' or 'flat', got {observation!r}")
        if view_radius < 0:
            raise ValueError(f"view_radius: must not be negative, got {view_radius}")
        self.config = config if config is not None else WarehouseConfig()
        self.observation = observation
        self.num_envs = num_envs
        self.num_agents = self.config.n_robots
        self.encoding = StateEncoding.for_layout(encoding, self.config.layout)
        self._grid = make_grid(self.config)
        self._with_occ = self.encoding.occupancy_states > 1
        n_actions = self._grid.nbrs.shape[1]
        self.single_action_space = spaces.Discrete(n_actions)
        self.single_observation_space: spaces.Space[Any] = spaces.Dict({
            "state": spaces.Discrete(self.encoding.n_states),
            "action_mask": spaces.Box(0, 1, (n_actions,), np.int8),
        })
        self._batch = _batch(num_envs, self.num_agents, self.config.n_humans, self.config.layout.n_cells)
        n, r = num_envs, self.num_agents
        self._k = 2 * view_radius + 1 if observation == "flat" else 0
        self.flat_layout = flat_layout(self.config.layout, view_radius, n_actions) if observation == "flat" else None
        if self.flat_layout is not None:
            spec = self.flat_layout
            self.single_observation_space = spaces.Box(
                np.array([f.low for f in spec.fields for _ in range(f.start, f.stop)], np.float32),
                np.array([f.high for f in spec.fields for _ in range(f.start, f.stop)], np.float32),
                dtype=np.float32)
        self._obs = self._obs_arrays(n, r, n_actions, self._k)
        self._final = self._obs_arrays(n, r, n_actions, self._k)
        self._out_now, self._out_final = self._out(self._obs), self._out(self._final)
        self._final_flag = np.zeros(n, np.bool_)
        self._rewards = np.zeros((n, r), np.float64)
        self._terms = np.zeros((n, r), np.bool_)
        self._truncs = np.zeros((n, r), np.bool_)
        # Per warehouse: a block of raw generator outputs and its position (see `core.Rng`), refilled
        # when fewer than a step and a reset may read are left. Small blocks (8 steps' worth) keep
        # the warehouses' blocks in the caches: with 16,384 outputs each, 256 warehouses' blocks span
        # 32 MiB, and the step took half again as long.
        self._per_step = 2 * self.config.n_humans + core.reset_reserve(r) + 1
        self._width = 8 * self._per_step
        self._raw = np.zeros((n, self._width), np.uint64)
        self._st = np.zeros((n, 5), np.int64)
        self._gens: list[np.random.Generator] = []
        self._started = False
        self._actions = np.zeros((n, r), np.int64)
        # The step kernel's arguments never change (the same arrays, written in place), so its compiled
        # code is looked up once and called without the dispatcher's per-call type resolution.
        self._step_args = (self._grid, self._batch, self._actions, self._raw, self._st, self._with_occ,
                           self.config.layout.width, self._out_now, self._rewards, self._terms, self._truncs,
                           self._final_flag, self._out_final, self._per_step)
        self._step_kernel = core.compiled(_step_all, self._step_args)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("_step_kernel", None)  # compiled code does not pickle: looked up again on load
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._step_kernel = core.compiled(_step_all, self._step_args)

    @staticmethod
    def _obs_arrays(n: int, r: int, a: int, k: int) -> dict[str, np.ndarray]:
        return {"state": np.zeros((n, r), np.int64), "action_mask": np.zeros((n, r, a), np.int8),
                "cell": np.zeros((n, r), np.int64), "destination": np.zeros((n, r), np.int64),
                "active": np.zeros((n, r), np.bool_), "contested": np.zeros((n, r), np.int64),
                "local_view": np.zeros((n, r if k else 0, 4, k, k), np.int8),
                "leg": np.zeros((n, r), np.int64), "tick": np.zeros(n, np.int64)}

    def _refill(self, rows: np.ndarray) -> None:
        for e in rows:
            at = int(self._st[e, 0])
            left = self._raw[e, at:].copy()
            self._raw[e, : left.size] = left
            self._raw[e, left.size:] = self._gens[e].bit_generator.random_raw(self._width - left.size)
            self._st[e, 0] = 0

    @staticmethod
    def _out(obs: dict[str, np.ndarray]) -> _Out:
        return _Out(obs["state"], obs["action_mask"], obs["cell"], obs["destination"], obs["active"], obs["contested"],
                    obs["local_view"], obs["leg"], obs["tick"])

    def reset(self, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start every warehouse; `seed`: one int (warehouse i uses ``[seed, i]``) or one seed per warehouse."""
        if seed is None and self._gens:
            seeds: list[Any] = [None] * self.num_envs
        elif isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != self.num_envs:
                raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
            seeds = list(seed)
        else:
            seeds = [None if seed is None else [int(seed), i] for i in range(self.num_envs)]
        if not self._gens or any(s is not None for s in seeds):
            self._gens = [np.random.default_rng(s) for s in seeds]
            self._st[:] = 0
            self._st[:, 0] = self._width
        self._refill(np.flatnonzero(self._width - self._st[:, 0] < self._per_step))
        _reset_all(self._grid, self._batch, self._raw, self._st, self._with_occ, self.config.layout.width,
                   self._out_now)
        self._refill(np.flatnonzero(self._width - self._st[:, 0] < self._per_step))
        self._started = True
        return self._copy(self._obs), {}

    def step(self, actions: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray,
                                                   dict[str, Any]]:
        """One tick of every warehouse; `actions` (N, R) integers in 0..A-1 (ignored for robots off the floor)."""
        if not self._started:
            raise RuntimeError("step: call reset() first")
        acts = np.asarray(actions)
        if acts.shape != self._actions.shape:
            raise ValueError(f"actions: expected shape ({self.num_envs}, {self.num_agents}), got {acts.shape}")
        if acts.dtype.kind not in "iub":
            raise ValueError(f"actions: expected integers, got {acts.dtype}")
        self._actions[...] = acts
        bad = self._step_kernel(*self._step_args)
        if bad >= 0:
            e, i = divmod(int(bad), self.num_agents)
            raise ValueError(f"actions: warehouse {e} robot {i} got {acts[e, i]}, "
                             f"expected 0–{self.single_action_space.n - 1}")
        if bad == -2:
            self._refill(np.flatnonzero(self._width - self._st[:, 0] < self._per_step))
        infos: dict[str, Any] = {}
        if self._final_flag.any():
            infos = {"final_obs": self._copy(self._final), "_final": self._final_flag.copy()}
        return self._copy(self._obs), self._rewards.copy(), self._terms.copy(), self._truncs.copy(), infos

    def _copy(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {k: v.copy() for k, v in obs.items() if k != "local_view" or self._k}
        if self.flat_layout is not None:
            n, r = self.num_envs, self.num_agents
            t = obs["tick"] / self.config.max_steps
            flat = flatten(self.flat_layout, obs["local_view"].reshape(n * r, 4, self._k, self._k),
                           obs["action_mask"].reshape(n * r, -1), obs["contested"].reshape(-1),
                           obs["cell"].reshape(-1), obs["destination"].reshape(-1), obs["leg"].reshape(-1),
                           np.repeat(t, r))
            out["flat"] = flat.reshape(n, r, -1)
        return out

    def close(self) -> None:
        """Nothing to release."""
