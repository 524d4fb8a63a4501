"""Greedy evaluation of a trained policy on stage-4 episodes seeded apart from training."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from warehouse.policy import Policy
from warehouse.qlearning import run_episodes
from warehouse.sim import WarehouseConfig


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

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def evaluate(
    policy: Policy,
    episodes: int = 200,
    seed: int = 0,
    robots: int | None = None,
    humans: int | None = None,
) -> Evaluation:
    """Run `episodes` greedy stage-4 episodes; the Q-tables are not changed."""
    if episodes < 1:
        raise ValueError(f"episodes: must be at least 1, got {episodes}")
    meta = policy.metadata
    env = WarehouseConfig(
        layout=policy.layout, stage=4,
        robots=robots if robots is not None else int(meta["robots"]),
        humans=humans if humans is not None else meta.get("humans"),
        max_steps=int(meta.get("max_steps", 200)),
    )
    hp = replace(policy.hyperparameters, exploring_starts=0)
    tables = policy.q_tables.copy()
    table_of = [i % len(tables) for i in range(env.n_robots)]
    stats = run_episodes(tables, table_of, env, hp, episodes, evaluation_rng(seed), learn=False)
    robot_eps = sum(len(s.success) for s in stats)
    return Evaluation(
        episodes=episodes,
        robots=env.n_robots,
        success_rate=sum(sum(s.success) for s in stats) / robot_eps,
        episode_success_rate=sum(all(s.success) for s in stats) / episodes,
        collision_rate=sum(sum(1 for c in s.collisions if c) for s in stats) / robot_eps,
        truncation_rate=sum(s.truncated for s in stats) / episodes,
        mean_steps=float(np.mean([s.steps for s in stats])),
        deliveries=sum(sum(s.deliveries) for s in stats),
    )
