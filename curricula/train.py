"""One call from (layout, strategy, schedule, seed) to a policy: what the CLI and the service both run."""

from __future__ import annotations

from collections.abc import Callable

from curricula.manager import CurriculumManager, Progress, TrainingResult
from curricula.stages import make_strategy
from warehouse.core import warm_up
from warehouse.layout import Layout, default_layout
from warehouse.limits import resolve_max_steps, route_robots
from warehouse.policy import Policy, make_policy
from warehouse.qlearning import QLearningConfig


def train_policy(
    layout: Layout | None = None,
    strategy: str = "tl-cl",
    episodes: tuple[int, ...] | None = None,
    *,
    seed: int = 0,
    robots: int | None = None,
    humans: int | None = None,
    max_steps: int | None = None,
    hp: QLearningConfig | None = None,
    on_progress: Callable[[Progress], bool | None] | None = None,
    notify: Callable[[str], None] | None = None,
) -> tuple[Policy, TrainingResult]:
    """Train `strategy` (Table 12 names) and wrap the Q-tables as a `Policy`.

    `on_progress` is called every few episodes; returning True cancels the
    run (the result then has ``cancelled`` set and the policy holds the
    tables as they were). The compiled kernels are loaded (or, the first
    time, compiled) before training starts, so that the recorded training
    time is training only; `notify` hears when they are being compiled.
    `max_steps` None: the layout's step limit (`warehouse.limits.resolve_max_steps`, fixed starts);
    the policy records it and its source (``max_steps``, ``max_steps_source``).
    """
    layout = layout if layout is not None else default_layout()
    hp = hp if hp is not None else QLearningConfig()
    strat = make_strategy(strategy, episodes)
    limit, source = resolve_max_steps(layout, route_robots(layout, robots), max_steps)
    warm_up(notify, hp.q_dtype)
    manager = CurriculumManager(
        layout, hp, robots=robots, humans=humans, max_steps=limit, seed=seed, on_progress=on_progress
    )
    result = manager.run(strat)
    policy = make_policy(
        result.tables, layout, hp,
        strategy=strategy, schedule=strat.schedule, seed=seed, robots=result.robots, humans=humans,
        max_steps=limit, max_steps_source=source, stage_success=[s.final_success for s in result.stages],
        training_seconds=result.wall_seconds,
    )
    return policy, result

