"""The curriculum manager: runs a strategy's stages in order, moving the Q-tables between them.

`CurriculumManager.run` trains a strategy to the end. `CurriculumManager.run_stages` is the same
training as an iterator that yields a `StageEnd` (the stage, its result, the tables, the generator)
after each stage, for callers that look at or branch off from a stage's end (e.g.
experiments/lifelong_variants.py trains several lifelong stages from one stage-4 snapshot);
`CurriculumManager.enter` makes a stage's starting tables from a previous stage's, as `run` does.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from curricula.stages import StageSpec, Strategy
from curricula.transfer import transfer_q, widen
from warehouse.encoding import StateEncoding, stage_has_dynamic_obstacles
from warehouse.layout import Layout, default_layout
from warehouse.limits import default_lifelong_episodes, resolve_max_steps, route_robots
from warehouse.qlearning import (
    EpisodeStats,
    QLearningConfig,
    initial_q_table,
    run_episodes,
    stage_action_count,
    stage_hyperparameters,
)
from warehouse.route import Priorities
from warehouse.sim import WarehouseConfig

MOVING_WINDOW = 10
"""Episodes in the moving success rate (thesis Fig. 46: the last 10 episodes)."""


@dataclass(frozen=True)
class Progress:
    """One training progress report."""

    stage_index: int
    stage: int
    episode: int
    episodes: int
    epsilon: float
    moving_success: float
    lifelong: bool = False
    """The lifelong stage: `moving_throughput` is its measure (`moving_success` stays 0)."""
    moving_throughput: float = 0.0
    """Deliveries per 100 ticks over the last `MOVING_WINDOW` episodes."""


@dataclass
class StageResult:
    spec: StageSpec
    robots: int
    success: np.ndarray
    """Robot-level success rate of every training episode."""
    agent_steps: int
    throughput: np.ndarray | None = None
    """Deliveries per 100 ticks of every training episode (every stage; the lifelong stage's measure)."""
    ticks: int = 0
    """Ticks played in the stage, summed over its episodes."""
    seconds: float = 0.0
    """Wall time of the stage (its episodes and their statistics; not the entry into it)."""

    @property
    def final_success(self) -> float:
        """Mean success over the stage's last `MOVING_WINDOW` episodes."""
        return float(self.success[-MOVING_WINDOW:].mean()) if len(self.success) else 0.0

    @property
    def final_throughput(self) -> float:
        """Mean deliveries per 100 ticks over the stage's last `MOVING_WINDOW` episodes."""
        t = self.throughput
        return float(t[-MOVING_WINDOW:].mean()) if t is not None and len(t) else 0.0


@dataclass
class TrainingResult:
    strategy: Strategy
    layout: Layout
    hp: QLearningConfig
    seed: int
    robots: int
    humans: int | None
    max_steps: int
    tables: np.ndarray
    """(n_tables, n_states, actions): one table per robot, or one shared; 4 or 5 actions (the last stage's)."""
    stages: list[StageResult] = field(default_factory=list)
    wall_seconds: float = 0.0
    cancelled: bool = False

    @property
    def agent_steps(self) -> int:
        return sum(s.agent_steps for s in self.stages)

    @property
    def curve(self) -> np.ndarray:
        """Per-episode success over the whole run."""
        return np.concatenate([s.success for s in self.stages]) if self.stages else np.zeros(0)


@dataclass(frozen=True)
class StageEnd:
    """What `CurriculumManager.run_stages` yields after each stage.

    `tables` and `rng` are the live training state, not copies: the next stage enters from these
    tables and draws on from this generator when the iteration resumes. A caller that branches off
    (trains something else from this point) copies both first.
    """

    index: int
    """The stage's position in the run (0 for the first)."""
    spec: StageSpec
    env: WarehouseConfig
    """The environment the stage trained in."""
    result: StageResult
    tables: np.ndarray
    """(n_tables, n_states, actions): the tables as the stage left them."""
    rng: np.random.Generator
    """The training generator as the stage left it."""
    dynamic: bool
    """Whether the stage had dynamic obstacles (`stage_has_dynamic_obstacles`): the next stage's entry
    by transfer maps states from this kind."""
    cancelled: bool = False
    """Progress asked to stop during this stage; it is the last one yielded."""


def training_rng(seed: int) -> np.random.Generator:
    """The generator of a training run: stream 0 of `seed` (evaluation draws from stream 1)."""
    return np.random.default_rng([0, seed])


class CurriculumManager:
    """Runs a `Strategy` on a layout: stage by stage, with ε schedules, transfer and progress callbacks."""

    def __init__(
        self,
        layout: Layout | None = None,
        hp: QLearningConfig | None = None,
        *,
        robots: int | None = None,
        humans: int | None = None,
        max_steps: int | None = None,
        reward_k: float = 100.0,
        seed: int = 0,
        on_progress: Callable[[Progress], bool | None] | None = None,
        progress_every: int = 50,
        priorities: Priorities | None = None,
    ) -> None:
        self.priorities = priorities
        """Reward shaping by path length, safety and energy in every stage (None: eqs. 3.20–3.22 as they are)."""
        self.layout = layout if layout is not None else default_layout()
        self.hp = hp if hp is not None else QLearningConfig()
        self.robots = robots
        self.humans = humans
        # None: the layout's step limit (warehouse.limits, fixed starts, the stage-4 robots).
        self.max_steps, self.max_steps_source = resolve_max_steps(
            self.layout, route_robots(self.layout, robots), max_steps)
        self.reward_k = reward_k
        self.seed = seed
        self.on_progress = on_progress
        self.progress_every = progress_every
        self.encoding = StateEncoding.for_layout(self.hp.encoding, self.layout)

    def env_config(self, spec: StageSpec) -> WarehouseConfig:
        """The stage's environment; with `hp.wait`, a wait action when the stage has dynamic obstacles
        (`warehouse.qlearning.stage_action_count`)."""
        robots = spec.robots if spec.robots is not None else (self.robots if spec.stage == 4 else None)
        env = WarehouseConfig(
            layout=self.layout, stage=spec.stage, robots=robots, humans=self.humans,
            reward_k=self.reward_k, max_steps=self.max_steps, lifelong=spec.lifelong,
        )
        if stage_action_count(self.hp, spec.stage, env.n_robots) > env.n_actions:
            env = replace(env, wait=True, wait_cost=self.hp.wait_cost)
        return env

    def stages_of(self, strategy: Strategy) -> tuple[StageSpec, ...]:
        """The strategy's stages, then the lifelong stage (`lifelong_episodes` > 0, after a stage 4).

        The lifelong stage is stage 4's world in lifelong mode for the step limit's ticks per episode,
        entered by transfer (the 60 %/60 % rule, identity mapping: stage 4's states), learning with
        `hp.lifelong_alpha` (`warehouse.qlearning.stage_hyperparameters`).
        """
        stages = strategy.stages
        episodes = self.lifelong_episodes()
        if episodes > 0 and stages and stages[-1].stage == 4:
            last = stages[-1]
            stages = stages + (StageSpec(4, episodes, "transfer", last.robots, lifelong=True),)
        return stages

    def lifelong_episodes(self) -> int:
        """Episodes of the lifelong stage: `hp.lifelong_episodes`, or with None (the tuned default) the
        default rule (`warehouse.limits.default_lifelong_episodes`: 300, shortened by the fleet with one
        shared table)."""
        n = self.hp.lifelong_episodes
        return default_lifelong_episodes(self.layout, self.robots, self.hp.shared_table) if n is None else n

    def enter(self, spec: StageSpec, prev: np.ndarray | None = None, prev_dynamic: bool = False) -> np.ndarray:
        """The tables `spec` starts with: fresh ones, or made from `prev` (the tables of a stage whose
        dynamic-obstacle kind is `prev_dynamic`, e.g. `StageEnd.tables` and `StageEnd.dynamic`) by
        `spec.entry`, as `run` makes them. `prev` is left as it is."""
        env = self.env_config(spec)
        n_tables = 1 if self.hp.shared_table else env.n_robots
        dynamic = stage_has_dynamic_obstacles(spec.stage, env.n_robots)
        return self._enter(spec, prev, prev_dynamic, n_tables, dynamic, env.n_actions)

    def _initial(self, n_actions: int) -> np.ndarray:
        q = initial_q_table(self.encoding, self.layout, self.hp.init, self.hp.init_value, self.hp.gamma, n_actions)
        return q.astype(self.hp.q_dtype, copy=False)

    def _enter(self, spec: StageSpec, prev: np.ndarray | None, prev_dynamic: bool, n_tables: int, dynamic: bool,
               n_actions: int) -> np.ndarray:
        """This stage's tables (`n_actions` wide), made from the previous stage's according to `spec.entry`.

        A 4-action stage entering a 5-action one: "reuse" widens the tables (`widen`: the wait
        column gets each row's minimum), "transfer" carries the moves and then widens (`transfer_q`).
        """
        if prev is None or spec.entry == "fresh":
            base = self._initial(n_actions)
            return np.stack([base] * n_tables)
        if spec.entry == "reuse":
            return np.stack([widen(prev[i % len(prev)], n_actions) for i in range(n_tables)])
        # Thesis 3.4.5: only the first stage is initialised; what transfer does not carry starts at zero.
        mapping = self.encoding.stage_mapping(prev_dynamic, dynamic)
        base = np.zeros((self.encoding.n_states, n_actions), dtype=self.hp.q_dtype)
        return np.stack([
            transfer_q(prev[i % len(prev)], mapping, base, self.hp.threshold, self.hp.attenuation)
            for i in range(n_tables)
        ]).astype(self.hp.q_dtype, copy=False)

    def _run_stage(
        self, k: int, spec: StageSpec, env: WarehouseConfig, tables: np.ndarray, rng: np.random.Generator
    ) -> tuple[StageResult, bool]:
        """Train one stage in place on `tables`; returns its result and whether progress asked to stop."""
        start = time.perf_counter()
        table_of = [0 if self.hp.shared_table else i for i in range(env.n_robots)]
        window: deque[float] = deque(maxlen=MOVING_WINDOW)
        rates: deque[float] = deque(maxlen=MOVING_WINDOW)
        steps = 0
        cancelled = False

        def on_episode(ep: int, eps: float, stats: EpisodeStats) -> bool:
            nonlocal steps, cancelled
            window.append(stats.success_rate)
            rates.append(stats.throughput)
            steps += stats.agent_steps
            last = ep == spec.episodes - 1
            if self.on_progress is not None and (last or ep % self.progress_every == 0):
                progress = Progress(k, spec.stage, ep + 1, spec.episodes, eps, sum(window) / len(window),
                                    spec.lifelong, sum(rates) / len(rates))
                if self.on_progress(progress):
                    cancelled = True
            return cancelled

        hp = stage_hyperparameters(self.hp, spec.lifelong)  # the lifelong stage's own learning rate
        episodes = run_episodes(tables, table_of, env, hp, spec.episodes, rng, on_episode=on_episode,
                                priorities=self.priorities)
        success = np.array([e.success_rate for e in episodes])
        throughput = np.array([e.throughput for e in episodes])
        return StageResult(spec=spec, robots=env.n_robots, success=success, agent_steps=steps,
                           throughput=throughput, ticks=sum(e.steps for e in episodes),
                           seconds=time.perf_counter() - start), cancelled

    def run_stages(self, strategy: Strategy, result: TrainingResult | None = None) -> Iterator[StageEnd]:
        """Trains `strategy` (and its lifelong stage, `stages_of`) stage by stage, yielding a `StageEnd`
        after each one; the next stage starts when the iteration resumes. `run` is this loop run to the
        end, so a caller that only watches the stages (reads their results, snapshots copies of the
        tables and the generator) trains exactly what `run` trains.

        With `result` (a `TrainingResult` of this manager), each stage's result is appended to
        ``result.stages`` and ``result.cancelled`` is set when progress asks to stop.
        """
        rng = training_rng(self.seed)
        tables: np.ndarray | None = None
        prev_dynamic = False
        for k, spec in enumerate(self.stages_of(strategy)):
            env = self.env_config(spec)
            n_tables = 1 if self.hp.shared_table else env.n_robots
            dynamic = stage_has_dynamic_obstacles(spec.stage, env.n_robots)
            tables = self._enter(spec, tables, prev_dynamic, n_tables, dynamic, env.n_actions)
            prev_dynamic = dynamic
            stage_result, cancelled = self._run_stage(k, spec, env, tables, rng)
            if result is not None:
                result.stages.append(stage_result)
                result.cancelled = cancelled
            yield StageEnd(k, spec, env, stage_result, tables, rng, dynamic, cancelled)
            if cancelled:
                return

    def run(self, strategy: Strategy) -> TrainingResult:
        start = time.perf_counter()
        result = TrainingResult(
            strategy=strategy, layout=self.layout, hp=self.hp, seed=self.seed,
            robots=self.env_config(StageSpec(4, 1, "fresh")).n_robots, humans=self.humans,
            max_steps=self.max_steps, tables=np.zeros((0, 0, 4)),
        )
        tables: np.ndarray | None = None
        for end in self.run_stages(strategy, result):
            tables = end.tables
        assert tables is not None
        result.tables = tables
        result.wall_seconds = time.perf_counter() - start
        return result
