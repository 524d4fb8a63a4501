"""Greedy evaluation of a trained policy on stage-4 episodes seeded apart from training."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from warehouse.limits import DEFAULT_FLOOR, Starts, default_max_steps, max_steps_rule
from warehouse.path_metrics import METRIC_KEYS, MIN_DIST, PathMetrics
from warehouse.policy import Policy
from warehouse.qlearning import QLearningConfig, run_episodes
from warehouse.rules import RULE_NAMES, GreedyRules
from warehouse.sim import WarehouseConfig, WarehouseSim

LOOP_BREAK_VISITS = 3
"""Greedy evaluation's loop-breaking threshold for four-action policies: entering a cell a fourth time in
one leg is a loop (chosen on pockets_21 and aisles_31, seeds 0-1, before the wait action)."""

LOOP_BREAK_VISITS_WAIT = 8
"""The same for policies with the wait action, whose waits are broken too (`WAIT_BREAK_TICKS`): the ninth
entry is a loop (chosen with wait breaking on, on pockets_21 and aisles_31, seeds 0-1)."""

WAIT_BREAK_TICKS = 5
"""Greedy evaluation's wait-breaking threshold: a robot that has waited this many ticks in a row moves on
when it can (`warehouse.core.break_wait`; 0: off; chosen on pockets_21 and aisles_31, seeds 0-1)."""


GIVE_WAY_TICKS = 2
"""Greedy evaluation's give-way threshold: two robots facing each other, one of them having waited this many
ticks in a row, one gives way (`warehouse.core.give_way_action`; 0: off; chosen from 1, 2, 3, 5 on the tuning
layouts default, pockets_21, aisles_31, cross_41, big_64, tune_ring_17 and tune_comb_25: docs/hard_layouts.md
"Giving way")."""

HOLD_BACK_TICKS = 3
"""Greedy evaluation's hold-back threshold: a robot whose greedy move brings it no nearer its destination
while a neighbour is contested waits instead, up to this many ticks in a row (`warehouse.core.hold_back_action`;
0: off; tried against the "q" fallback and shortest-route fallbacks on the tuning layouts default, pockets_21,
aisles_31, cross_41, big_64, tune_ring_17 and tune_comb_25: docs/design-notes.md, holding back)."""


def evaluation_rng(seed: int) -> np.random.Generator:
    """Evaluation episodes draw from stream 1 of `seed`; training draws from stream 0."""
    return np.random.default_rng([1, seed])


@dataclass(frozen=True)
class Evaluation:
    episodes: int
    robots: int
    success_rate: float
    """Robot-level: delivered, back at the desk, no collision, within the step limit."""
    episode_success_rate: float
    """Episodes in which every robot succeeded."""
    collision_rate: float
    """Robots that collided, per robot-episode."""
    truncation_rate: float
    """Episodes cut by the step limit."""
    mean_steps: float
    """Mean episode length in ticks."""
    deliveries: int
    starts: str = "fixed"
    """Where the robots start: their layout start cells ("fixed") or random free cells ("random")."""
    max_steps: int = 200
    """The step limit the episodes ran with."""
    max_steps_source: str = "policy"
    """Where the limit came from (module docstring of `evaluate`)."""
    rules: GreedyRules = GreedyRules()
    """The greedy-play rules the episodes were played with (their thresholds; 0: off)."""
    loops_broken: int = 0
    """Greedy moves the loop-breaking rule replaced, over all episodes."""
    waits_broken: int = 0
    """Greedy waits the wait-breaking rule replaced, over all episodes."""
    gave_way: int = 0
    """Times a robot began giving way (the give-way rule's interventions), over all episodes."""
    held_back: int = 0
    """Greedy moves the hold-back rule replaced by a wait, over all episodes."""
    route: dict[str, Any] | None = None
    """The route metrics over all episodes (`warehouse.path_metrics.METRIC_KEYS`, robots measured while on
    the floor; ``min_dist`` their MinDist); None: not measured."""

    @property
    def loop_break(self) -> int:
        """The loop-breaking threshold (0: off)."""
        return self.rules.loop_break

    @property
    def wait_break(self) -> int:
        """The wait-breaking threshold (0: off)."""
        return self.rules.wait_break

    @property
    def give_way(self) -> int:
        """The give-way threshold (0: off)."""
        return self.rules.give_way

    @property
    def hold_back(self) -> int:
        """The hold-back threshold (0: off)."""
        return self.rules.hold_back

    def as_dict(self) -> dict[str, Any]:
        """The fields as JSON-ready values; the rules as their four thresholds, each before its count."""
        data = dict(self.__dict__)
        data.pop("rules")
        route = data.pop("route")
        counts = {"loop_break": "loops_broken", "wait_break": "waits_broken", "give_way": "gave_way",
                  "hold_back": "held_back"}
        for name in RULE_NAMES:
            data[name] = getattr(self.rules, name)
            data[counts[name]] = data.pop(counts[name])
        if route is not None:
            data.update(route)
        return data


def eval_max_steps(policy: Policy, robots: int, starts: Starts, max_steps: int | None = None) -> tuple[int, str]:
    """The step limit of an evaluation and where it came from.

    `max_steps` given: that (``"--max-steps"``). Else the policy's limit (``"policy"``), except
    with random starts when the policy's limit was not set by hand (its ``max_steps_source`` is
    not ``"--max-steps"``): then the larger of the policy's and the map's random-starts limit
    (`warehouse.limits.default_max_steps` with ``starts="random"``), source ``"map (random starts): ..."``.
    """
    if max_steps is not None:
        if max_steps < 1:
            raise ValueError(f"max_steps: must be at least 1, got {max_steps}")
        return max_steps, "--max-steps"
    meta = policy.metadata
    own = int(meta.get("max_steps", DEFAULT_FLOOR))
    if starts == "random" and meta.get("max_steps_source") != "--max-steps":
        mapped = default_max_steps(policy.layout, robots, starts="random")
        if mapped > own:
            return mapped, f"{max_steps_rule()} (random starts)"
    return own, "policy"


def default_loop_break(policy: Policy) -> int:
    """`evaluate`'s loop-breaking threshold when none is given: `LOOP_BREAK_VISITS_WAIT` for a policy with
    the wait action, `LOOP_BREAK_VISITS` for a four-action one."""
    return LOOP_BREAK_VISITS_WAIT if policy.wait else LOOP_BREAK_VISITS


def default_rules(policy: Policy) -> GreedyRules:
    """The greedy-play rules `evaluate` plays with when none are given: loop breaking at
    `default_loop_break`, wait breaking at `WAIT_BREAK_TICKS`, giving way at `GIVE_WAY_TICKS`, holding
    back at `HOLD_BACK_TICKS` (`dataclasses.replace` changes one of them)."""
    return GreedyRules(loop_break=default_loop_break(policy), wait_break=WAIT_BREAK_TICKS, give_way=GIVE_WAY_TICKS,
                       hold_back=HOLD_BACK_TICKS)


def evaluation_world(policy: Policy, robots: int | None = None, humans: int | None = None, *,
                     starts: Starts = "fixed", max_steps: int | None = None
                     ) -> tuple[WarehouseConfig, QLearningConfig, str]:
    """The stage-4 world `evaluate` plays in, the hyperparameters it plays with, and where its step
    limit came from (`eval_max_steps`)."""
    if starts not in ("fixed", "random"):
        raise ValueError(f"starts: expected 'fixed' or 'random', got {starts!r}")
    meta = policy.metadata
    n_robots = robots if robots is not None else int(meta["robots"])
    limit, source = eval_max_steps(policy, n_robots, starts, max_steps)
    env = WarehouseConfig(
        layout=policy.layout, stage=4,
        robots=n_robots,
        humans=humans if humans is not None else meta.get("humans"),
        max_steps=limit, random_starts=starts == "random", wait=policy.wait,
    )
    return env, replace(policy.hyperparameters, exploring_starts=0), source


def evaluate(
    policy: Policy,
    episodes: int = 200,
    seed: int = 0,
    robots: int | None = None,
    humans: int | None = None,
    *,
    starts: Starts = "fixed",
    max_steps: int | None = None,
    rules: GreedyRules | None = None,
    measure_routes: bool = False,
    min_dist: float = MIN_DIST,
) -> Evaluation:
    """Run `episodes` greedy stage-4 episodes; the Q-tables are not changed.

    `starts` "random": every robot starts on a random free floor cell (else its layout start
    cell). The step limit is `eval_max_steps`. `rules` (`warehouse.rules.GreedyRules`; None:
    `default_rules`) are greedy play's rules; `GreedyRules.off()` plays the plain greedy policy (the
    thesis's evaluation, as Table 12 uses). `rules.loop_break` k > 0 (default `default_loop_break`, 8
    with the wait action, 3 without): a robot about to enter a cell
    it has entered k times since its leg began takes the allowed move into its least-visited
    neighbour instead, ties by Q-value (`warehouse.core.break_loop`); 0: off. `rules.wait_break` w > 0: a robot whose greedy
    choice is the wait after w waits in a row takes its allowed move with the highest Q-value instead
    (ties: nearer its destination, then lower action index), when it has one
    (`warehouse.core.break_wait`; applied before loop breaking); 0: off. `rules.give_way` g > 0: two robots
    that face each other (each one's next cell on its shortest route is the other's), one of them after
    g waits in a row: one gives way, stepping off the other's route until it has passed
    (`warehouse.core.give_way_action`; applied after holding back); 0: off. `rules.hold_back` h > 0: a robot
    whose greedy move brings it no nearer its destination (shortest path) while the wait is open to it
    (a neighbour contested) waits instead, unless it has waited h ticks in a row
    (`warehouse.core.hold_back_action`; applied first); 0: off. Four-action policies never wait, so
    none of the three waiting rules changes them.

    `measure_routes`: also the route metrics (`warehouse.path_metrics`, MinDist `min_dist`), read after
    every tick; the episodes then run tick by tick (the same kernels and draws, so the same results, slower).
    """
    if episodes < 1:
        raise ValueError(f"episodes: must be at least 1, got {episodes}")
    if rules is None:
        rules = default_rules(policy)
    elif not isinstance(rules, GreedyRules):
        raise TypeError(f"rules: expected a warehouse.rules.GreedyRules, got {type(rules).__name__}")
    env, hp, source = evaluation_world(policy, robots, humans, starts=starts, max_steps=max_steps)
    limit = env.max_steps
    tables = policy.q_tables.copy()
    table_of = [i % len(tables) for i in range(env.n_robots)]
    metrics = PathMetrics.for_layout(env.layout, env.n_robots, min_dist=min_dist) if measure_routes else None

    ticks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def flush() -> None:  # one compiled pass over the episode's ticks
        if metrics is not None and ticks:
            metrics.update_episode(*(np.stack(column) for column in zip(*ticks, strict=True)))
            ticks.clear()

    def measure(sim: WarehouseSim) -> None:
        if sim.t == 0:
            flush()
        ticks.append((sim.pos.copy(), sim.humans.copy(), sim.active.copy()))

    stats = run_episodes(tables, table_of, env, hp, episodes, evaluation_rng(seed), learn=False,
                         rules=rules, on_tick=measure if metrics is not None else None)
    flush()
    deliveries = sum(sum(s.deliveries) for s in stats)
    route = None
    if metrics is not None:
        figures = metrics.summary(deliveries)
        route = {key: figures[key] for key in METRIC_KEYS} | {"min_dist": float(min_dist)}
    robot_eps = sum(len(s.success) for s in stats)
    return Evaluation(
        episodes=episodes,
        robots=env.n_robots,
        success_rate=sum(sum(s.success) for s in stats) / robot_eps,
        episode_success_rate=sum(all(s.success) for s in stats) / episodes,
        collision_rate=sum(sum(1 for c in s.collisions if c) for s in stats) / robot_eps,
        truncation_rate=sum(s.truncated for s in stats) / episodes,
        mean_steps=float(np.mean([s.steps for s in stats])),
        deliveries=deliveries,
        starts=starts, max_steps=limit, max_steps_source=source, rules=rules,
        loops_broken=sum(s.loops_broken for s in stats), waits_broken=sum(s.waits_broken for s in stats),
        gave_way=sum(s.gave_way for s in stats), held_back=sum(s.held_back for s in stats), route=route,
    )
