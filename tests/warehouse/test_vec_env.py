"""WarehouseVecEnv: the core's rules for N warehouses at once, arrays in and out, auto-reset, seeded per env."""

import numpy as np
import pytest

from warehouse.sim import WarehouseConfig, WarehouseSim
from warehouse.vec_env import WarehouseVecEnv


def _random_masked(obs, rng):
    u = rng.random(obs["action_mask"].shape) * (obs["action_mask"] + 1e-9)
    return u.argmax(-1)


def test_shapes_and_dtypes():
    env = WarehouseVecEnv(4)
    obs, _ = env.reset(seed=3)
    assert obs["state"].shape == (4, 3) and obs["state"].dtype == np.int64
    assert obs["action_mask"].shape == (4, 3, 4) and obs["action_mask"].dtype == np.int8
    assert obs["active"].all()
    obs, rew, term, trunc, info = env.step(np.zeros((4, 3), np.int64))
    assert rew.shape == term.shape == trunc.shape == (4, 3)
    assert env.single_observation_space["state"].contains(int(obs["state"][0, 0]))


@pytest.mark.parametrize("stage", [2, 4])
def test_each_warehouse_follows_the_simulation_rules(stage):
    """Without humans a warehouse's generator is read exactly as WarehouseSim reads its own: same episodes."""
    cfg = WarehouseConfig(stage=stage, humans=0, robots=3 if stage == 4 else 2)
    env = WarehouseVecEnv(3, cfg)
    obs, _ = env.reset(seed=11)
    sims = [WarehouseSim(cfg) for _ in range(3)]
    for i, sim in enumerate(sims):
        sim.reset(seed=[11, i])
        assert obs["cell"][i].tolist() == sim.pos.tolist()
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(300):
        actions = _random_masked(obs, rng)
        obs, rew, term, trunc, info = env.step(actions)
        for i, sim in enumerate(sims):
            live = sim.active.copy()
            expected = np.where(live, sim.step(actions[i]), 0.0)
            assert rew[i].tolist() == expected.tolist()
            assert term[i].tolist() == (live & ~sim.active).tolist()
            if sim.done:
                assert info["_final"][i]
                assert info["final_obs"]["cell"][i].tolist() == sim.pos.tolist()
                sim.reset()
                resets += 1
            assert obs["cell"][i].tolist() == sim.pos.tolist()
            assert obs["active"][i].tolist() == sim.active.tolist()
            masks = obs["action_mask"][i]
            for k in range(cfg.n_robots):
                if sim.active[k]:
                    assert masks[k].tolist() == sim.static_mask(k)
                    assert obs["state"][i, k] // 16 == sim.pos[k] * len(cfg.layout.destinations) + sim.destination(k)
    assert resets > 0


def test_seeded_runs_repeat_and_warehouses_differ():
    def run(seed):
        env = WarehouseVecEnv(5)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(4)
        total = np.zeros((5, 3))
        for _ in range(120):
            obs, rew, *_ = env.step(_random_masked(obs, rng))
            total += rew
        return obs["cell"], total

    a, ra = run(9)
    b, rb = run(9)
    assert np.array_equal(a, b) and np.array_equal(ra, rb)
    assert len({tuple(row) for row in a.tolist()}) > 1


def test_bad_actions_are_refused():
    env = WarehouseVecEnv(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 3), np.int64))
    with pytest.raises(ValueError, match="warehouse 1 robot 2 got 7"):
        env.step(np.array([[0, 0, 0], [0, 0, 7]]))


def test_flat_observations_equal_the_pettingzoo_envs():
    """observation="flat": the same vectors as parallel_env(observation="flat") (no humans: same streams)."""
    from warehouse.env import WarehouseEnv

    cfg = WarehouseConfig(stage=2, robots=3, humans=0)  # stage 2: robots leave the floor often, one by one
    vec = WarehouseVecEnv(2, cfg, observation="flat")
    obs, _ = vec.reset(seed=5)
    envs = [WarehouseEnv(cfg, observation="flat") for _ in range(2)]
    outs = [e.reset(seed=[5, i]) for i, e in enumerate(envs)]
    rng = np.random.default_rng(2)
    checked = 0
    partial = 0
    for _ in range(80):
        for i, (o, _) in enumerate(outs):
            for agent, vector in o.items():
                k = envs[i].agent_index[agent]
                assert np.array_equal(obs["flat"][i, k], vector), (i, agent)
                checked += 1
        actions = _random_masked(obs, rng)
        obs, rew, term, trunc, info = vec.step(actions)
        partial += int((term.any(axis=1) & obs["active"].any(axis=1)).sum())
        new = []
        for i, e in enumerate(envs):
            if not e.agents:
                new.append(e.reset())
                continue
            o, *_rest, infos = e.step({a: int(actions[i, e.agent_index[a]]) for a in e.agents})
            if not e.agents:
                assert info["_final"][i]
                o, infos = e.reset()
            new.append((o, infos))
        outs = new
    assert checked > 100 and partial > 0
    assert vec.single_observation_space.shape == (vec.flat_layout.size,)


def test_a_pickled_vec_env_steps_on_as_the_original():
    import pickle

    env = WarehouseVecEnv(3)
    obs, _ = env.reset(seed=2)
    twin = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(1)
    for _ in range(50):
        actions = _random_masked(obs, rng)
        obs, rew, term, trunc, _ = env.step(actions)
        obs2, rew2, term2, trunc2, _ = twin.step(actions)
        assert np.array_equal(obs["state"], obs2["state"]) and np.array_equal(rew, rew2)
        assert np.array_equal(term, term2) and np.array_equal(trunc, trunc2)
