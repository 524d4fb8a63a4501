"""The flat observation: the stock kits, and every field against the Dict form and the core."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gymnasium.spaces import Box
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test

from warehouse.env import WarehouseEnv, env, parallel_env
from warehouse.layout import default_layout
from warehouse.observation import field_table, flat_layout, flatten
from warehouse.sim import Stage, WarehouseConfig

STAGES: tuple[Stage, ...] = (1, 2, 3, 4)


@pytest.mark.parametrize("stage", STAGES)
def test_parallel_api_flat(stage: Stage) -> None:
    parallel_api_test(
        parallel_env(config=WarehouseConfig(stage=stage), observation="flat"), num_cycles=300
    )


def test_parallel_api_flat_many_robots_other_encoding() -> None:
    config = WarehouseConfig(stage=3, robots=20, max_steps=50)
    parallel_api_test(
        parallel_env(config=config, encoding="cell-dest", view_radius=3, observation="flat"),
        num_cycles=100,
    )


@pytest.mark.parametrize("stage", (1, 4))
def test_parallel_seed_flat(stage: Stage) -> None:
    parallel_seed_test(
        lambda: parallel_env(config=WarehouseConfig(stage=stage), observation="flat"),
        num_cycles=100,
    )


def test_render_through_aec_flat() -> None:
    with pytest.warns(UserWarning, match="human"):
        render_test(lambda **kw: env(observation="flat", **kw))


def test_space_is_one_box_of_the_documented_size() -> None:
    e = parallel_env(observation="flat")
    space = e.observation_space("robot_0")
    assert isinstance(space, Box) and space.dtype == np.float32
    # 4·5·5 view + mask 4 + contested 4 + position 2 + offset 2 + 6 destinations + 3 legs + time.
    assert space.shape == (122,)
    spec = e.flat_layout
    assert spec.names == (
        "local_view", "action_mask", "contested", "position",
        "destination_offset", "destination", "leg", "time",
    )
    assert spec.field("destination_offset").low == -1.0
    assert "destination_offset" in field_table(spec)
    with pytest.raises(KeyError, match="no field 'speed'"):
        spec.field("speed")


def test_bad_observation_form_is_refused() -> None:
    with pytest.raises(ValueError, match="observation: expected 'dict' or 'flat', got 'pixels'"):
        parallel_env(observation="pixels")


def fields(e: WarehouseEnv, vector: np.ndarray) -> dict[str, np.ndarray]:
    return {f.name: vector[f.slice] for f in e.flat_layout.fields}


@pytest.mark.parametrize("encoding", ("cell-dest-occ4", "cell-dest"))
@pytest.mark.parametrize("stage", (3, 4))
def test_flat_fields_equal_the_dict_form_and_the_core(stage: Stage, encoding: Any) -> None:
    config = WarehouseConfig(stage=stage, max_steps=60)
    flat = WarehouseEnv(config, encoding=encoding, observation="flat")
    as_dict = WarehouseEnv(config, encoding=encoding)
    layout = config.layout
    rng = np.random.default_rng(4)
    checked = 0
    for episode in range(10):
        f_obs, f_infos = flat.reset(seed=episode)
        d_obs, d_infos = as_dict.reset(seed=episode)
        while True:
            assert set(f_obs) == set(d_obs)
            sim = flat.sim
            for agent, vector in f_obs.items():
                i = flat.agent_index[agent]
                part = fields(flat, vector)
                d, info = d_obs[agent], d_infos[agent]
                np.testing.assert_array_equal(part["local_view"], d["local_view"].reshape(-1))
                np.testing.assert_array_equal(part["action_mask"], d["action_mask"])
                np.testing.assert_array_equal(f_infos[agent]["action_mask"], d["action_mask"])
                assert f_infos[agent]["action_mask"].dtype == np.int8
                np.testing.assert_array_equal(flat.action_mask(agent), d["action_mask"])
                bits = sim.occupancy_bits(i)
                assert part["contested"].tolist() == [(bits >> k) & 1 for k in range(4)]
                row, col = info["cell"]
                assert part["position"].tolist() == pytest.approx([row / 20, col / 20])
                dr, dc = layout.destinations[info["destination"]]
                assert part["destination_offset"].tolist() == pytest.approx(
                    [(dr - row) / 20, (dc - col) / 20]
                )
                assert part["destination"].argmax() == info["destination"] == sim.destination(i)
                assert part["destination"].sum() == 1
                assert part["leg"].tolist() == [float(k == info["leg"]) for k in range(3)]
                assert part["time"][0] == pytest.approx(sim.t / 60)
                assert flat.observation_space(agent).contains(vector)
                # Apart from the mask, the infos are the Dict form's.
                assert {k: v for k, v in f_infos[agent].items() if k != "action_mask"} == info
                checked += 1
            if not flat.agents:
                break
            # Masked random moves keep robots on the floor longer (humans and robots still hit).
            actions = {a: int(rng.choice(np.flatnonzero(flat.action_mask(a)))) for a in flat.agents}
            f_obs, f_rew, f_term, f_trunc, f_infos = flat.step(actions)
            d_obs, d_rew, d_term, d_trunc, d_infos = as_dict.step(actions)
            assert (f_rew, f_term, f_trunc) == (d_rew, d_term, d_trunc)
    assert checked > 300


def test_flatten_is_one_call_for_any_batch() -> None:
    # What a batched simulator calls: arrays of many robots in, one block out.
    spec = flat_layout(default_layout(), 1)
    n = 5
    rng = np.random.default_rng(0)
    views = rng.integers(0, 2, size=(n, 4, 3, 3)).astype(np.int8)
    masks = rng.integers(0, 2, size=(n, 4)).astype(np.int8)
    out = np.full((n, spec.size), 7.0, dtype=np.float32)
    cells = [0, 20 * 21 + 20, 3 * 21 + 7, 4 * 21 + 8, 5 * 21 + 9]
    got = flatten(spec, views, masks, [0, 1, 2, 4, 15], cells, [0, 1, 2, 3, 5], [0, 1, 2, 0, 1],
                  0.5, out=out)
    assert got is out
    assert got.dtype == np.float32 and got.shape == (n, spec.size)
    assert spec.space().contains(got[0]) and spec.space().contains(got[1])
    c = spec.field("contested").slice
    assert got[4, c].tolist() == [1, 1, 1, 1] and got[3, c].tolist() == [0, 0, 1, 0]
    assert got[1, spec.field("position").slice].tolist() == [1.0, 1.0]
    assert (got[:, spec.field("time").slice] == 0.5).all()
    np.testing.assert_array_equal(got[:, spec.field("local_view").slice], views.reshape(n, -1))
