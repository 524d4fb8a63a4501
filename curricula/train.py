"""One call from (layout, strategy, schedule, seed) to a policy: what the CLI and the service both run."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from curricula.manager import CurriculumManager, Progress, TrainingResult
from curricula.stages import Strategy, make_strategy
from warehouse.core import warm_up
from warehouse.layout import Layout, default_layout
from warehouse.limits import (
    LIFELONG_FLEET,
    default_lifelong_episodes,
    fleet_rule_text,
    fleet_scale,
    lifelong_rule,
    longest_route,
    map_schedule,
    resolve_max_steps,
    route_robots,
    schedule_rule,
    shares_table,
    sharing_rule,
    stage4_robots,
)
from warehouse.policy import Policy, make_policy
from warehouse.qlearning import FAITHFUL, QLearningConfig
from warehouse.route import Priorities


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
    init_source: str = "default",
    shared_table: bool | None = None,
    wait_cost: float | None = None,
    lifelong_episodes: int | None = None,
    priorities: Priorities | None = None,
) -> tuple[Policy, TrainingResult]:
    """Train `strategy` (Table 12 names) and wrap the Q-tables as a `Policy`.

    `on_progress` is called every few episodes; returning True cancels the
    run (the result then has ``cancelled`` set and the policy holds the
    tables as they were). The compiled kernels are loaded (or, the first
    time, compiled) before training starts, so that the recorded training
    time is training only; `notify` hears when they are being compiled.
    `max_steps` None: the layout's step limit (`warehouse.limits.resolve_max_steps`, fixed starts);
    the policy records it and its source (``max_steps``, ``max_steps_source``).
    `episodes` None: the strategy's thesis schedule scaled to the map (`default_schedule`); the
    policy records ``schedule_source`` and ``schedule_scale``, and `init_source` (where the
    caller took ``hp.init`` from: ``"--init"`` or ``"default"``) as ``init_source``.
    `shared_table` None: one Q-table for all robots when `hp.shared_table` says so or the map's rule
    does (`default_table_sharing`); True / False: that. The policy records ``shared_table_source``.
    `wait_cost` None: `hp.wait_cost` (`default_wait_cost`: every fleet's, no map rule); a number:
    that. The policy records ``wait_cost_source``.
    `lifelong_episodes` None: `hp.lifelong_episodes`, or with None there (the tuned default) the map's
    rule (`default_lifelong_stage`); a number: that (0: no lifelong stage). The policy records
    ``lifelong_stage_source`` and, when the stage ran, ``lifelong_stage``.
    `priorities` (None: off) shape every stage's rewards by path length, safety and energy
    (`warehouse.core.shaping`); the policy records them as ``priorities`` (`check_priorities`).
    """
    layout = layout if layout is not None else default_layout()
    hp = hp if hp is not None else QLearningConfig()
    check_priorities(hp, priorities)
    hp, sharing_source = default_table_sharing(layout, hp, robots, shared_table)
    hp, wait_source = default_wait_cost(hp, wait_cost)
    hp, lifelong_source = default_lifelong_stage(layout, hp, robots, lifelong_episodes)
    strat, schedule_source, factor = default_schedule(layout, strategy, episodes, robots,
                                                      shared=fleet_schedule(hp))
    limit, source = resolve_max_steps(layout, route_robots(layout, robots), max_steps)
    warm_up(notify, hp.q_dtype)
    manager = CurriculumManager(
        layout, hp, robots=robots, humans=humans, max_steps=limit, seed=seed, on_progress=on_progress,
        priorities=priorities,
    )
    result = manager.run(strat)
    policy = make_policy(
        result.tables, layout, hp,
        strategy=strategy, schedule=strat.schedule, seed=seed, robots=result.robots, humans=humans,
        max_steps=limit, max_steps_source=source, stage_success=[s.final_success for s in result.stages],
        training_seconds=result.wall_seconds, priorities=priorities,
    )
    fleet = fleet_scale(layout, robots, fleet_schedule(hp)) if episodes is None else 1.0
    policy.metadata.update(schedule_source=schedule_source, schedule_scale=round(factor, 4),
                           fleet_scale=round(fleet, 4), init_source=init_source,
                           shared_table=hp.shared_table, shared_table_source=sharing_source,
                           wait_cost=hp.wait_cost, wait_cost_source=wait_source,
                           lifelong_stage_source=lifelong_source)
    lifelong = [s for s in result.stages if s.spec.lifelong]
    if lifelong:
        # The stage after the strategy's: its episodes, ticks per episode and final deliveries per 100 ticks.
        policy.metadata["lifelong_stage"] = {"episodes": lifelong[0].spec.episodes, "ticks": limit,
                                             "throughput": round(lifelong[0].final_throughput, 3)}
    return policy, result


def check_priorities(hp: QLearningConfig, priorities: Priorities | None) -> None:
    """Priorities need a configuration that may change its rewards: the faithful one (`FAITHFUL`: the
    literal thesis's cell x destination learner) keeps eqs. 3.20–3.22 untouched and refuses them."""
    if priorities is None:
        return
    if not isinstance(priorities, Priorities):
        raise TypeError(f"priorities: expected a warehouse.route.Priorities, got {type(priorities).__name__}")
    if is_faithful(hp):
        raise ValueError("priorities: the faithful configuration keeps the thesis's warehouse rewards "
                         "(eqs. 3.20-3.22) untouched; train tuned or tuned4 with priorities")


def default_schedule(
    layout: Layout, strategy: str, episodes: tuple[int, ...] | None = None, robots: int | None = None,
    *, shared: bool = False,
) -> tuple[Strategy, str, float]:
    """(strategy, where its schedule came from, scale factor) for a training run on `layout`.

    `episodes` given: that schedule (``"--episodes"``, factor 1). Else the thesis schedule times
    `warehouse.limits.schedule_scale` (``max(1, L / 47)``, rounded up per stage): ``"thesis"`` when
    the factor is 1 (the default layout), else the rule with L and the factor. `shared` (stage 4
    trains one table for the fleet, `fleet_schedule`): the stage-4 stages then run
    `warehouse.limits.fleet_scale` of that (``8 / robots`` above 8 robots, rounded up), and the
    source says so. The returned factor is the map's (`schedule_scale`).
    """
    strat = make_strategy(strategy, episodes)  # validates the name and a given schedule
    if episodes is not None:
        return strat, "--episodes", 1.0
    sched, factor = map_schedule(strat.schedule, layout, robots)
    fleet = fleet_scale(layout, robots, shared)
    if fleet != 1.0:
        sched = tuple(math.ceil(e * fleet) if spec.stage == 4 else e
                      for e, spec in zip(sched, strat.stages, strict=True))
    fleet_text = "" if fleet == 1.0 else f"; stage 4 x {fleet_rule_text()}, {stage4_robots(layout, robots)} robots"
    if factor == 1.0 and fleet == 1.0:
        return strat, "thesis", 1.0
    if factor == 1.0:
        return make_strategy(strategy, sched), f"thesis{fleet_text}", 1.0
    route = longest_route(layout, route_robots(layout, robots)).steps
    return (make_strategy(strategy, sched), f"{schedule_rule()}, L = {route}: x{factor:.2f}{fleet_text}",
            factor)


def fleet_schedule(hp: QLearningConfig) -> bool:
    """Whether `hp`'s default schedule is shortened by the fleet (`warehouse.limits.fleet_scale`): one
    shared table (`hp.shared_table`, resolved by `default_table_sharing`), in any configuration but the
    literal thesis's (`FAITHFUL`), which keeps the map's schedule."""
    return hp.shared_table and not is_faithful(hp)


def is_faithful(hp: QLearningConfig) -> bool:
    """The faithful configuration's learner: the thesis's cell x destination encoding without masks."""
    return hp.encoding == FAITHFUL.encoding and not hp.action_mask


def default_lifelong_stage(
    layout: Layout, hp: QLearningConfig, robots: int | None = None, lifelong_episodes: int | None = None
) -> tuple[QLearningConfig, str]:
    """(hyperparameters with ``lifelong_episodes`` a number, where it came from) for a training run on `layout`.

    `lifelong_episodes` given: that (``"--lifelong-stage"``; 0 turns the stage off). Else a number in
    `hp` is kept (``"configuration"``: 0 in tuned4 and faithful); else, `hp.lifelong_episodes` None
    (the tuned default), the default rule (`warehouse.limits.default_lifelong_episodes`: 300
    episodes for every fleet) with the robots. The stage's learning rate is `hp.lifelong_alpha`.
    """
    if lifelong_episodes is not None:
        if lifelong_episodes < 0:
            raise ValueError(f"lifelong_episodes: must be >= 0, got {lifelong_episodes}")
        return replace(hp, lifelong_episodes=lifelong_episodes), "--lifelong-stage"
    if hp.lifelong_episodes is not None:
        return hp, "configuration"
    scale = fleet_scale(layout, robots, hp.shared_table, LIFELONG_FLEET)
    return (replace(hp, lifelong_episodes=default_lifelong_episodes(layout, robots, hp.shared_table)),
            f"{lifelong_rule(scale)}, {stage4_robots(layout, robots)} robots")


def default_table_sharing(
    layout: Layout, hp: QLearningConfig, robots: int | None = None, shared_table: bool | None = None
) -> tuple[QLearningConfig, str]:
    """(hyperparameters with ``shared_table`` set, where that came from) for a training run on `layout`.

    `shared_table` True / False: that (``"--shared-table"`` / ``"--no-shared-table"``). Else
    `hp.shared_table` True is kept (``"hyperparameters"``), and otherwise the map's rule
    (`warehouse.limits.shares_table`: one table when stage 4 trains more than 8 robots) decides:
    ``"default"`` when it keeps one table per robot, else the rule with the robots.
    """
    if shared_table is not None:
        return replace(hp, shared_table=shared_table), "--shared-table" if shared_table else "--no-shared-table"
    if hp.shared_table:
        return hp, "hyperparameters"
    if shares_table(layout, robots):
        return replace(hp, shared_table=True), f"{sharing_rule()}, {stage4_robots(layout, robots)} robots"
    return hp, "default"


def default_wait_cost(hp: QLearningConfig, wait_cost: float | None = None) -> tuple[QLearningConfig, str]:
    """(hyperparameters with ``wait_cost`` set, where it came from) for a training run.

    `wait_cost` given: that (``"--wait-cost"``). Else an `hp.wait_cost` other than the
    configuration default is kept (``"hyperparameters"``); else the default, 1 (``"default"``),
    for every map and fleet (a higher cost for fleets sharing one table was tried and left out:
    docs/design-notes.md, "a wait costs 1 in every fleet").
    """
    if wait_cost is not None:
        if wait_cost < 0:
            raise ValueError(f"wait_cost: must be >= 0, got {wait_cost}")
        return replace(hp, wait_cost=wait_cost), "--wait-cost"
    if hp.wait_cost != QLearningConfig.wait_cost:
        return hp, "hyperparameters"
    return hp, "default"
