"""The trainer and the PettingZoo env drive one simulation core: same seed, same transitions."""

import numpy as np
import pytest

from curricula.train import train_policy
from warehouse.env import WarehouseEnv
from warehouse.qlearning import QLearningConfig, run_episodes
from warehouse.sim import WarehouseConfig


@pytest.mark.parametrize("stage,learn", [(4, False), (4, True), (3, True), (2, True)])
def test_trainer_and_env_give_the_same_transitions(stage, learn):
    policy, _ = train_policy(episodes=(30, 30, 30, 60), seed=3)
    cfg = WarehouseConfig(layout=policy.layout, stage=stage, wait=policy.wait)  # the tuned default: 5 actions
    hp = QLearningConfig()
    played: list[tuple[list[int], list[float], list[int], list[int], list[bool]]] = []
    start: list[tuple[list[int], list[int]]] = []

    def record(sim, actions, rewards):
        played.append((list(actions), list(rewards), list(sim.pos), list(sim.humans), list(sim.active)))

    tables = policy.q_tables[: cfg.n_robots].copy()
    run_episodes(tables, list(range(cfg.n_robots)), cfg, hp, 1, np.random.default_rng(11), learn=learn,
                 on_step=record, on_tick=lambda sim: start.append((list(sim.pos), list(sim.humans))) if sim.t == 0 else None)
    assert played, "the episode made no step"

    env = WarehouseEnv(cfg)
    env.reset(seed=11)
    assert (list(env.sim.pos), list(env.sim.humans)) == start[0]
    for actions, rewards, pos, humans, active in played:
        live = list(env.agents)
        _, env_rewards, terms, truncs, _ = env.step({a: actions[int(a.split("_")[1])] for a in live})
        for a in live:
            i = int(a.split("_")[1])
            assert env_rewards[a] == rewards[i]
            assert terms[a] == (not active[i])
        assert list(env.sim.pos) == pos and list(env.sim.humans) == humans
    assert env.sim.done and env.agents == []


def test_on_step_sees_the_tick_it_follows_before_on_tick_sees_the_next():
    """`run_episodes` calls `on_tick` after the reset and after every step, and `on_step` after every
    step before that step's `on_tick`: what `on_tick` saw last is the state the step started from."""
    from warehouse.layout import default_layout

    cfg = WarehouseConfig(layout=default_layout(), stage=4, wait=True)
    hp = QLearningConfig()
    tables = np.zeros((cfg.n_robots, 42336, 5))
    seen: list[tuple[str, list[int]]] = []
    run_episodes(tables, list(range(cfg.n_robots)), cfg, hp, 1, np.random.default_rng(3), learn=True,
                 on_tick=lambda sim: seen.append(("tick", list(sim.pos))),
                 on_step=lambda sim, acts, rew: seen.append(("step", list(sim.pos))))
    kinds = [k for k, _ in seen]
    assert kinds[0] == "tick" and kinds[1:] == ["step", "tick"] * (len(kinds[1:]) // 2)
    assert len(kinds) > 3
    moved = [i for i in range(0, len(seen) - 2, 2) if seen[i][1] != seen[i + 2][1]]
    assert moved, "no robot moved in the episode"
    for i in moved[:5]:  # the step's callback sees the state after it, which the previous tick did not
        assert seen[i + 1][1] == seen[i + 2][1] != seen[i][1]
