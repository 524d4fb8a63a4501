"""PettingZoo's SuperSuit pipeline over the flat env reports what `parallel_env` does, seed for seed."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import supersuit as ss
from gymnasium.utils.env_checker import data_equivalence

from warehouse.env import WarehouseEnv, parallel_env
from warehouse.pipeline import black_death_v3, supersuit_vec_env
from warehouse.sim import WarehouseConfig

COPIES, STEPS, SEED = 8, 1000, 7
CONFIG = WarehouseConfig(stage=4)


def masked_random(infos: list[dict[str, Any]], rng: np.random.Generator) -> np.ndarray:
    """A random allowed move per slot (any move for a robot off the floor: it is ignored)."""
    return np.array(
        [
            rng.choice(np.flatnonzero(info["action_mask"])) if "action_mask" in info
            else rng.integers(4)
            for info in infos
        ]
    )


def test_supersuit_chain_equals_parallel_env() -> None:
    vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(
            black_death_v3(parallel_env(config=CONFIG, observation="flat"))
        ),
        COPIES,
        num_cpus=0,
        base_class="gymnasium",
    )
    # The same seeds straight through parallel_env: copy c is reset with SEED + c, and
    # unseeded (continuing its generator) whenever its episode is over.
    direct = [WarehouseEnv(CONFIG, observation="flat") for _ in range(COPIES)]
    agents = direct[0].possible_agents
    robots = len(agents)
    assert vec.num_envs == COPIES * robots
    zeros = np.zeros(direct[0].flat_layout.size, dtype=np.float32)

    def expected_observations(obs: list[dict[str, Any]]) -> np.ndarray:
        # Slot c·robots + i; robots off the floor observe zeros (black death).
        return np.stack([o.get(a, zeros) for o in obs for a in agents])

    obs, infos = vec.reset(seed=SEED)
    reset = [e.reset(seed=SEED + c) for c, e in enumerate(direct)]
    # Each copy has its own seed: the goals drawn differ.
    assert len({str(e.sim.legs) for e in direct}) > 1
    np.testing.assert_array_equal(obs, expected_observations([o for o, _ in reset]))
    assert data_equivalence(infos, [i.get(a, {}) for _, i in reset for a in agents], exact=True)

    rng = np.random.default_rng(0)
    ended = robots_out = 0
    seen_rewards: set[float] = set()
    for step in range(STEPS):
        actions = masked_random(infos, rng)
        obs, rewards, terminations, truncations, infos = vec.step(actions)
        want_rewards, want_done, want_obs, want_infos = [], [], [], []
        for c, e in enumerate(direct):
            live = list(e.agents)
            o, r, term, trunc, inf = e.step(
                {a: int(actions[c * robots + k]) for k, a in enumerate(agents) if a in live}
            )
            robots_out += sum(term.values()) + sum(trunc.values())
            over = not e.agents
            want_rewards += [r.get(a, 0.0) for a in agents]
            want_done += [over] * robots
            slot_infos = [dict(inf.get(a, {})) for a in agents]
            if over:
                for k, a in enumerate(agents):
                    if a in o:
                        np.testing.assert_array_equal(
                            infos[c * robots + k]["terminal_observation"], o[a]
                        )
                o, reset_infos = e.reset()
                # The vector env merges the new episode's first info into the last one.
                slot_infos = [
                    {**s, **reset_infos.get(a, {})}
                    for s, a in zip(slot_infos, agents, strict=True)
                ]
                ended += 1
            want_obs.append(o)
            want_infos += slot_infos
        assert rewards.tolist() == want_rewards, f"step {step}: rewards differ"
        assert terminations.astype(bool).tolist() == want_done, f"step {step}: terminations differ"
        assert truncations.astype(bool).tolist() == want_done, f"step {step}: truncations differ"
        np.testing.assert_array_equal(obs, expected_observations(want_obs), f"step {step}")
        got_infos = [{k: v for k, v in i.items() if k != "terminal_observation"} for i in infos]
        assert data_equivalence(got_infos, want_infos, exact=True), f"step {step}: infos differ"
        seen_rewards.update(rewards.tolist())
    # Not a vacuous run: many episodes ended and restarted, robots earned and lost K.
    assert ended >= 3 * COPIES
    assert robots_out >= ended
    assert {100.0, -100.0} <= seen_rewards


def test_helper_builds_the_same_chain() -> None:
    vec = supersuit_vec_env(2, config=CONFIG)
    obs, _ = vec.reset(seed=3)
    e = parallel_env(config=CONFIG, observation="flat")
    first, _ = e.reset(seed=4)  # copy 1 is seeded 3 + 1
    np.testing.assert_array_equal(obs[3:6], np.stack([first[a] for a in e.possible_agents]))
    with pytest.raises(ValueError, match="copies: must be at least 1, got 0"):
        supersuit_vec_env(0)


def test_dict_observations_are_refused_by_black_death() -> None:
    # Why the flat form exists: SuperSuit's black death takes Box observations only.
    with pytest.raises(AssertionError, match="must be Box spaces"):
        black_death_v3(parallel_env(config=CONFIG)).reset(seed=0)
