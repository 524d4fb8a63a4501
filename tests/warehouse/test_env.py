"""The PettingZoo adapter: the stock test kits, reproducibility, and agreement with the core."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gymnasium.spaces import Discrete
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test, seed_test

from warehouse.encoding import StateEncoding
from warehouse.env import WarehouseEnv, env, parallel_env
from warehouse.layout import parse_layout
from warehouse.sim import OUTCOME_NAMES, Stage, WarehouseConfig, WarehouseSim

STAGES: tuple[Stage, ...] = (1, 2, 3, 4)
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def random_actions(e: WarehouseEnv, rng: np.random.Generator) -> dict[str, int]:
    return {agent: int(rng.integers(4)) for agent in e.agents}


def rollout(e: WarehouseEnv, seed: int, action_seed: int, episodes: int) -> list[Any]:
    """Everything the env returns over `episodes` episodes; only the first reset is seeded."""
    rng = np.random.default_rng(action_seed)
    history: list[Any] = []
    for episode in range(episodes):
        history.append(e.reset(seed=seed if episode == 0 else None))
        while e.agents:
            history.append(e.step(random_actions(e, rng)))
    return history


# ----------------------------------------------------------------- stock kits
@pytest.mark.parametrize("stage", STAGES)
def test_parallel_api(stage: Stage) -> None:
    parallel_api_test(parallel_env(config=WarehouseConfig(stage=stage)), num_cycles=300)


def test_parallel_api_with_many_robots_and_other_encoding() -> None:
    config = WarehouseConfig(stage=3, robots=4, max_steps=50)
    parallel_api_test(
        parallel_env(config=config, encoding="cell-dest", view_radius=3), num_cycles=100
    )


@pytest.mark.parametrize("stage", (1, 4))
def test_parallel_seed(stage: Stage) -> None:
    # The kit seeds only reset(); the factory passes no seed.
    parallel_seed_test(lambda: parallel_env(config=WarehouseConfig(stage=stage)), num_cycles=100)


def test_aec_seed() -> None:
    seed_test(env, num_cycles=50)


def test_render_through_aec() -> None:
    def ansi_ok(frame: str) -> bool:
        lines = frame.splitlines()
        return len(lines) == 22 and lines[-1].startswith("tick") and frame.count("#") == 20

    # The kit first builds the env with render_mode="human", which only warns.
    with pytest.warns(UserWarning, match="human"):
        render_test(env, custom_tests={"ansi": ansi_ok})


# ----------------------------------------------------------------- reproducibility
@pytest.mark.parametrize("stage", STAGES)
def test_same_seed_same_rollout(stage: Stage) -> None:
    config = WarehouseConfig(stage=stage)
    first = rollout(WarehouseEnv(config), seed=11, action_seed=5, episodes=4)
    second = rollout(WarehouseEnv(config), seed=11, action_seed=5, episodes=4)
    assert len(first) == len(second)
    for step, (a, b) in enumerate(zip(first, second, strict=True)):
        assert data_equivalence(a, b, exact=True), f"step {step} differs"


@pytest.mark.parametrize("stage", STAGES)
def test_different_seed_different_rollout(stage: Stage) -> None:
    config = WarehouseConfig(stage=stage)
    first = rollout(WarehouseEnv(config), seed=0, action_seed=5, episodes=4)
    second = rollout(WarehouseEnv(config), seed=1, action_seed=5, episodes=4)
    same_length = len(first) == len(second)
    assert not (
        same_length
        and all(data_equivalence(a, b, exact=True) for a, b in zip(first, second, strict=True))
    )


# ----------------------------------------------------------------- agreement with the core
@pytest.mark.parametrize("encoding", ("cell-dest-occ4", "cell-dest"))
@pytest.mark.parametrize("stage", STAGES)
def test_env_transitions_equal_the_core(stage: Stage, encoding: Any) -> None:
    config = WarehouseConfig(stage=stage, max_steps=60)
    e = WarehouseEnv(config, encoding=encoding)
    sim = WarehouseSim(config)
    code = StateEncoding.for_layout(encoding, config.layout)
    rng = np.random.default_rng(3)
    for episode in range(5):
        seed = 100 + episode
        obs, infos = e.reset(seed=seed)
        sim.reset(seed=seed)
        live = list(range(sim.n_robots))
        check_matches(e, sim, code, obs, infos, live)
        while e.agents:
            actions = [int(rng.integers(4)) for _ in range(sim.n_robots)]
            obs, rewards, terms, truncs, infos = e.step({f"robot_{i}": actions[i] for i in live})
            expected_rewards = sim.step(actions)
            assert rewards == {f"robot_{i}": expected_rewards[i] for i in live}
            assert terms == {f"robot_{i}": not sim.active[i] for i in live}
            assert truncs == {f"robot_{i}": sim.truncated and sim.active[i] for i in live}
            check_matches(e, sim, code, obs, infos, live)
            live = [i for i in live if sim.active[i] and not sim.truncated]
            assert e.agents == [f"robot_{i}" for i in live]
        assert sim.done


def check_matches(
    e: WarehouseEnv,
    sim: WarehouseSim,
    code: StateEncoding,
    obs: dict[str, Any],
    infos: dict[str, Any],
    live: list[int],
) -> None:
    assert (e.sim.pos, e.sim.active, e.sim.humans, e.sim.t) == (
        sim.pos,
        sim.active,
        sim.humans,
        sim.t,
    )
    assert set(obs) == set(infos) == {f"robot_{i}" for i in live}
    width = sim.layout.width
    for i in live:
        agent = f"robot_{i}"
        o, info = obs[agent], infos[agent]
        assert e.observation_space(agent).contains(o)
        assert o["state"] == code.encode(sim.pos[i], sim.destination(i), sim.occupancy_bits(i))
        assert o["action_mask"].tolist() == sim.static_mask(i)
        np.testing.assert_array_equal(o["local_view"], brute_force_view(sim, i, e.view_radius))
        m = sim.metrics[i]
        assert info == {
            "deliveries": m.deliveries,
            "collisions": m.collisions,
            "steps": m.steps,
            "outcome": "truncated" if sim.active[i] and sim.t >= sim.config.max_steps else OUTCOME_NAMES[m.outcome],
            "destination": sim.destination(i),
            "leg": sim.leg[i],
            "cell": list(divmod(sim.pos[i], width)),
        }


def brute_force_view(sim: WarehouseSim, i: int, radius: int) -> np.ndarray:
    """The local view, cell by cell, straight from the definition."""
    layout = sim.layout
    k = 2 * radius + 1
    row, col = divmod(sim.pos[i], layout.width)
    dest = layout.destinations[sim.destination(i)]
    robots = {divmod(p, layout.width) for j, p in enumerate(sim.pos) if j != i and sim.active[j]}
    humans = {divmod(h, layout.width) for h in sim.humans}
    view = np.zeros((4, k, k), dtype=np.int8)
    for y in range(k):
        for x in range(k):
            cell = (row + y - radius, col + x - radius)
            off_grid = not (0 <= cell[0] < layout.height and 0 <= cell[1] < layout.width)
            view[0, y, x] = off_grid or (sim.config.has_shelves and cell in layout.shelves)
            view[1, y, x] = cell in robots
            view[2, y, x] = cell in humans
            view[3, y, x] = cell == dest
    return view


@pytest.mark.parametrize("radius", (0, 1, 4))
def test_view_radius_sets_the_shape(radius: int) -> None:
    e = WarehouseEnv(view_radius=radius)
    obs, _ = e.reset(seed=0)
    k = 2 * radius + 1
    assert e.observation_space("robot_0")["local_view"].shape == (4, k, k)
    for i, agent in enumerate(e.agents):
        assert obs[agent]["local_view"].shape == (4, k, k)
        np.testing.assert_array_equal(obs[agent]["local_view"], brute_force_view(e.sim, i, radius))


# ----------------------------------------------------------------- masks, terminations, truncations
CORNER = parse_layout(
    """
    DR#G
    ....
    """.replace(" ", ""),
    name="corner",
)


def test_action_mask_at_wall_and_shelf() -> None:
    e = WarehouseEnv(WarehouseConfig(layout=CORNER, stage=4))
    obs, infos = e.reset(seed=0)
    assert infos["robot_0"]["cell"] == [0, 1]
    # Up leaves the grid, right is the shelf; down is floor, left is the desk.
    assert obs["robot_0"]["action_mask"].tolist() == [0, 1, 1, 0]
    assert obs["robot_0"]["action_mask"].dtype == np.int8
    view = obs["robot_0"]["local_view"]
    # Two rows above the grid, the robot's row (wall, desk, itself, shelf, goal), the floor row, one row below.
    assert view[0].tolist() == [
        [1, 1, 1, 1, 1],
        [1, 1, 1, 1, 1],
        [1, 0, 0, 1, 0],
        [1, 0, 0, 0, 0],
        [1, 1, 1, 1, 1],
    ]
    assert view[3].tolist()[2] == [0, 1, 0, 0, 0]  # heading for the desk on its left


def test_moving_into_a_masked_shelf_terminates_the_robot() -> None:
    e = WarehouseEnv(WarehouseConfig(layout=CORNER, stage=4))
    e.reset(seed=0)
    _, rewards, terms, truncs, infos = e.step({"robot_0": RIGHT})
    assert rewards == {"robot_0": -100.0}
    assert terms == {"robot_0": True} and truncs == {"robot_0": False}
    assert infos["robot_0"]["outcome"] == "hit shelf or wall"
    assert infos["robot_0"]["collisions"] == 1
    assert e.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        e.step({"robot_0": LEFT})


def test_stage_1_has_no_shelves_in_the_view_or_mask() -> None:
    e = WarehouseEnv(WarehouseConfig(layout=CORNER, stage=1))
    for seed in range(20):
        obs, infos = e.reset(seed=seed)
        if infos["robot_0"]["cell"] == [0, 1]:
            assert obs["robot_0"]["action_mask"].tolist() == [0, 1, 1, 1]
            assert obs["robot_0"]["local_view"][0, 2].tolist() == [1, 0, 0, 0, 0]
            return
    pytest.fail("no seed in 0-19 started the robot next to the shelf")


def test_truncation_is_not_termination() -> None:
    e = WarehouseEnv(WarehouseConfig(stage=4, max_steps=3))
    e.reset(seed=0)
    # All three robots start below their desks with open floor beneath; humans are far away.
    for tick in range(1, 4):
        _, rewards, terms, truncs, _ = e.step(dict.fromkeys(e.agents, DOWN))
        assert rewards == dict.fromkeys(["robot_0", "robot_1", "robot_2"], 0.0)
        assert not any(terms.values())
        assert all(truncs.values()) == (tick == 3)
    assert e.agents == []


def test_termination_on_the_last_tick_is_not_a_truncation() -> None:
    e = WarehouseEnv(WarehouseConfig(stage=4, max_steps=2))
    e.reset(seed=0)
    # robot_0 reaches its desk (no reward), then walks off the top of the grid on the last tick.
    _, rewards, terms, _, infos = e.step({"robot_0": UP, "robot_1": DOWN, "robot_2": DOWN})
    assert rewards["robot_0"] == 0.0 and infos["robot_0"]["leg"] == 1 and not terms["robot_0"]
    _, rewards, terms, truncs, _ = e.step({"robot_0": UP, "robot_1": DOWN, "robot_2": DOWN})
    assert rewards["robot_0"] == -100.0
    assert terms == {"robot_0": True, "robot_1": False, "robot_2": False}
    assert truncs == {"robot_0": False, "robot_1": True, "robot_2": True}
    assert e.agents == []


def test_terminated_robot_leaves_the_agents_and_dead_actions_are_ignored() -> None:
    e = WarehouseEnv(WarehouseConfig(stage=4))
    e.reset(seed=0)
    e.step({"robot_0": UP, "robot_1": DOWN, "robot_2": DOWN})
    obs, _, terms, _, _ = e.step({"robot_0": UP, "robot_1": DOWN, "robot_2": DOWN})
    assert terms["robot_0"] and "robot_0" in obs
    assert e.agents == ["robot_1", "robot_2"]
    obs, rewards, _, _, _ = e.step({"robot_0": UP, "robot_1": DOWN, "robot_2": DOWN})
    assert set(obs) == set(rewards) == {"robot_1", "robot_2"}


def test_bad_actions_and_agents_are_refused() -> None:
    e = WarehouseEnv()
    e.reset(seed=0)
    with pytest.raises(KeyError, match="robot_2"):
        e.step({"robot_0": UP, "robot_1": UP})
    with pytest.raises(ValueError, match="expected 0"):
        e.step({"robot_0": UP, "robot_1": UP, "robot_2": 4})
    with pytest.raises(KeyError, match="robot_9"):
        e.observation_space("robot_9")


def test_spaces_are_cached_per_agent() -> None:
    e = WarehouseEnv()
    assert e.observation_space("robot_0") is e.observation_space("robot_0")
    assert e.action_space("robot_1") is e.action_space("robot_1")
    assert e.action_space("robot_0") is not e.action_space("robot_1")
    assert e.action_space("robot_0").n == 4
    state_space = e.observation_space("robot_0")["state"]
    assert isinstance(state_space, Discrete)
    assert state_space.n == StateEncoding.for_layout("cell-dest-occ4", e.sim.layout).n_states
    assert e.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert e.metadata["name"] == "warehouse_v0"


# ----------------------------------------------------------------- rendering through the env
def test_render_modes() -> None:
    rgb = WarehouseEnv(render_mode="rgb_array")
    rgb.reset(seed=0)
    frame = rgb.render()
    assert (
        isinstance(frame, np.ndarray)
        and frame.shape == (21 * 16, 21 * 16, 3)
        and frame.dtype == np.uint8
    )
    ansi = WarehouseEnv(render_mode="ansi")
    ansi.reset(seed=0)
    text = ansi.render()
    assert isinstance(text, str) and text.splitlines()[1][4] == "0"
    silent = WarehouseEnv()
    silent.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert silent.render() is None
    silent.close()


# ----------------------------------------------------------------- the compiled observations
# All robots' observations come from `warehouse.core.observe_robots`; these hold them, on crowded
# floors, to the core and to the brute-force view.
CROWDED: tuple[WarehouseConfig, ...] = (
    WarehouseConfig(stage=1, robots=12, max_steps=40),
    WarehouseConfig(stage=2, robots=30, max_steps=40),
    WarehouseConfig(stage=3, robots=40, max_steps=60),
    WarehouseConfig(stage=4, robots=3, humans=2, max_steps=60),
    WarehouseConfig(stage=4, robots=25, humans=2, random_starts=True, max_steps=80),
)


@pytest.mark.parametrize("encoding", ("cell-dest-occ4", "cell-dest"))
@pytest.mark.parametrize("config", CROWDED, ids=lambda c: f"stage{c.stage}-{c.n_robots}r")
def test_observations_equal_the_core(config: WarehouseConfig, encoding: Any) -> None:
    for radius in (0, 2):
        e = WarehouseEnv(config, encoding=encoding, view_radius=radius)
        sim = WarehouseSim(config)
        code = StateEncoding.for_layout(encoding, config.layout)
        # Mostly legal moves, so that crowds stay on the floor for a while.
        rng = np.random.default_rng(7)
        for episode in range(3):
            obs, infos = e.reset(seed=episode)
            sim.reset(seed=episode)
            live = list(range(sim.n_robots))
            check_matches(e, sim, code, obs, infos, live)
            while e.agents:
                actions = []
                for i in range(sim.n_robots):
                    allowed = [a for a, ok in enumerate(sim.static_mask(i)) if ok]
                    actions.append(int(rng.choice(allowed)) if allowed else 0)
                obs, rewards, terms, truncs, infos = e.step(
                    {f"robot_{i}": actions[i] for i in live}
                )
                expected_rewards = sim.step(actions)
                assert rewards == {f"robot_{i}": expected_rewards[i] for i in live}
                assert terms == {f"robot_{i}": not sim.active[i] for i in live}
                assert truncs == {f"robot_{i}": sim.truncated and sim.active[i] for i in live}
                check_matches(e, sim, code, obs, infos, live)
                assert all(type(o["state"]) is int for o in obs.values())
                live = [i for i in live if sim.active[i] and not sim.truncated]


@pytest.mark.parametrize("config", CROWDED, ids=lambda c: f"stage{c.stage}-{c.n_robots}r")
def test_without_infos_the_rollout_is_the_same_and_infos_are_empty(config: WarehouseConfig) -> None:
    full = rollout(WarehouseEnv(config), seed=3, action_seed=4, episodes=3)
    bare = rollout(WarehouseEnv(config, infos=False), seed=3, action_seed=4, episodes=3)
    assert len(full) == len(bare)
    for step, (a, b) in enumerate(zip(full, bare, strict=True)):
        assert data_equivalence(a[:-1], b[:-1], exact=True), f"step {step} differs"
        assert set(a[-1]) == set(b[-1]) and all(info == {} for info in b[-1].values())
        assert all(info for info in a[-1].values())


@pytest.mark.parametrize("config", CROWDED, ids=lambda c: f"stage{c.stage}-{c.n_robots}r")
def test_flat_without_infos_is_the_flat_rollout_with_only_the_masks_in_infos(config: WarehouseConfig) -> None:
    # The flat form steps by its own compiled call (step, observe and flatten at once); with infos off
    # it must still give the flat form's observations, rewards and ends, and each robot's mask.
    full = rollout(WarehouseEnv(config, observation="flat"), seed=3, action_seed=4, episodes=3)
    bare = rollout(WarehouseEnv(config, observation="flat", infos=False), seed=3, action_seed=4, episodes=3)
    assert len(full) == len(bare)
    for step, (a, b) in enumerate(zip(full, bare, strict=True)):
        assert data_equivalence(a[:-1], b[:-1], exact=True), f"step {step} differs"
        assert set(a[-1]) == set(b[-1])
        for agent, info in b[-1].items():
            assert set(info) == {"action_mask"} and info["action_mask"].dtype == np.int8
            np.testing.assert_array_equal(info["action_mask"], a[-1][agent]["action_mask"])


TWO_ROBOTS = parse_layout(
    """
    D..G
    RR..
    ....
    """.replace(" ", ""),
    name="two-robots",
)


def test_a_robot_that_left_sees_the_robot_that_took_its_cell() -> None:
    e = WarehouseEnv(WarehouseConfig(layout=TWO_ROBOTS, stage=4))
    e.reset(seed=0)
    # robot_0 walks off the grid and stays on (1, 0); robot_1 steps onto that cell.
    obs, _, terms, _, infos = e.step({"robot_0": LEFT, "robot_1": LEFT})
    assert terms == {"robot_0": True, "robot_1": False}
    assert infos["robot_0"]["cell"] == infos["robot_1"]["cell"] == [1, 0]
    assert obs["robot_0"]["local_view"][1, 2, 2] == 1
    assert obs["robot_1"]["local_view"][1, 2, 2] == 0
    for i, agent in enumerate(("robot_0", "robot_1")):
        np.testing.assert_array_equal(obs[agent]["local_view"], brute_force_view(e.sim, i, 2))


def test_observations_are_fresh_arrays_every_tick() -> None:
    e = WarehouseEnv(WarehouseConfig(stage=4, max_steps=5))
    first, _ = e.reset(seed=0)
    kept = {a: {k: np.copy(v) for k, v in o.items()} for a, o in first.items()}
    second, *_ = e.step(dict.fromkeys(e.agents, DOWN))
    for agent, o in first.items():
        assert o["local_view"].flags.writeable
        assert not np.shares_memory(o["local_view"], second[agent]["local_view"])
        np.testing.assert_array_equal(o["local_view"], kept[agent]["local_view"])
        # The mask is its cell's read-only array: it never changes, so it can be kept as is, and
        # writing to it is refused (env.action_mask gives a writable copy).
        np.testing.assert_array_equal(o["action_mask"], kept[agent]["action_mask"])
        assert not o["action_mask"].flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            o["action_mask"][0] = 0
        assert e.action_mask(agent).flags.writeable


def test_int_like_actions_are_accepted_as_before() -> None:
    e = WarehouseEnv()
    e.reset(seed=0)
    _, rewards, *_ = e.step({"robot_0": np.int64(UP), "robot_1": 1.0, "robot_2": np.array(DOWN)})
    assert e.sim.metrics[0].steps == 1 and set(rewards) == {"robot_0", "robot_1", "robot_2"}
    with pytest.raises(ValueError, match="expected 0"):
        e.step({agent: -1 for agent in e.agents})


def test_more_destinations_than_an_int8_can_number() -> None:
    # 140 desks and goals: more destinations than an int8 numbers.
    rows = ["D" * 14 for _ in range(5)] + ["G" * 14 for _ in range(5)] + ["." * 14] * 4
    layout = parse_layout("\n".join(rows), name="many-destinations")
    config = WarehouseConfig(layout=layout, stage=3, robots=20, humans=0, max_steps=30)
    assert len(layout.destinations) == 140
    e = WarehouseEnv(config)
    sim = WarehouseSim(config)
    code = StateEncoding.for_layout("cell-dest-occ4", layout)
    rng = np.random.default_rng(0)
    obs, infos = e.reset(seed=1)
    sim.reset(seed=1)
    live = list(range(sim.n_robots))
    check_matches(e, sim, code, obs, infos, live)
    while e.agents:
        actions = [int(rng.integers(4)) for _ in range(sim.n_robots)]
        obs, _, _, _, infos = e.step({f"robot_{i}": actions[i] for i in live})
        sim.step(actions)
        check_matches(e, sim, code, obs, infos, live)
        assert all(o["local_view"].dtype == np.int8 for o in obs.values())
        live = [i for i in live if sim.active[i] and not sim.truncated]


def test_a_truncated_robot_reports_outcome_truncated() -> None:
    e = parallel_env(config=WarehouseConfig(stage=4, max_steps=3))
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    while e.agents:
        _, _, terms, truncs, infos = e.step(random_actions(e, rng))
        for agent in truncs:
            if truncs[agent]:
                assert infos[agent]["outcome"] == "truncated"
            elif not terms[agent]:
                assert infos[agent]["outcome"] == "running"
    assert any(truncs.values())


def test_pettingzoo_style_module_name() -> None:
    from warehouse import warehouse_v0

    e = warehouse_v0.parallel_env(render_mode="ansi")
    assert isinstance(e, WarehouseEnv)
    e.reset(seed=0)
    assert "tick 0" in e.render()
    aec = warehouse_v0.env()
    aec.reset(seed=0)
    assert aec.agents


def test_a_pickled_env_steps_on_as_the_original() -> None:
    import pickle

    e = WarehouseEnv(WarehouseConfig(stage=4, max_steps=60))
    e.reset(seed=5)
    twin = pickle.loads(pickle.dumps(e))
    rng = np.random.default_rng(3)
    steps = 0
    while e.agents:
        actions = random_actions(e, rng)
        a, b = e.step(actions), twin.step(actions)
        assert data_equivalence(a, b, exact=True)
        steps += 1
    assert steps > 0 and not twin.agents


# ----------------------------------------------------------------- the step's argument table
@pytest.mark.parametrize("observation", ("dict", "flat"))
@pytest.mark.parametrize("stage", (3, 4))
def test_the_table_kernel_steps_as_the_kernel_it_stands_for(
    monkeypatch: pytest.MonkeyPatch, observation: str, stage: Stage
) -> None:
    # The env's tick passes its ~45 arrays as one table (`core.step_table`) to `step_observe_at` /
    # `step_observe_flat_at`; with the tables off it calls `step_observe` / `step_observe_flat` with
    # the arrays themselves. Both must give the same run, over episodes of every length.
    from warehouse import core

    config = WarehouseConfig(stage=stage, robots=3, humans=2)
    tabled = parallel_env(config=config, observation=observation)
    table, scalars = tabled._step_call  # the table and the scalars, nothing else
    assert table.shape == (42 if observation == "flat" else 40, 3) and scalars.dtype == np.float64
    monkeypatch.setattr(core, "ARGUMENT_TABLES", False)
    plain = parallel_env(config=config, observation=observation)
    assert len(plain._step_call) > 10  # the arrays themselves
    want = rollout(plain, seed=5, action_seed=9, episodes=30)
    got = rollout(tabled, seed=5, action_seed=9, episodes=30)
    assert len(got) == len(want) > 300
    assert data_equivalence(got, want)


def test_a_step_table_refuses_arrays_of_another_dtype() -> None:
    from warehouse import core

    e = parallel_env(observation="flat")
    call = (*e.sim._step_args, *e._step_tail)
    core.step_table(call)  # as the env made it
    wrong = list(call)
    wrong[8] = np.zeros(3, np.int64)  # the moves: bytes expected
    with pytest.raises(TypeError, match="row 35"):
        core.step_table(tuple(wrong))
    with pytest.raises(TypeError, match="expected 40 arrays, got 41"):  # read as the Dict form's
        core.step_table(tuple(call[:-1]))


@pytest.mark.parametrize("observation", ("dict", "flat"))
@pytest.mark.parametrize("infos", (True, False))
def test_ticks_by_literal_displays_give_what_the_general_path_gives(
    monkeypatch: pytest.MonkeyPatch, observation: str, infos: bool
) -> None:
    # Ticks of up to `_LITERAL_TICKS` agents that nobody leaves, or that some leave before the step
    # limit, build their dicts by generated literal displays; with the limit at 0 every tick takes the
    # general path. Same runs, with ticks of every kind (short max_steps: some end by the limit).
    import warehouse.env as env_module

    config = WarehouseConfig(stage=4, robots=3, humans=2, max_steps=25)
    literal = parallel_env(config=config, observation=observation, infos=infos)
    want_general = parallel_env(config=config, observation=observation, infos=infos)
    got = rollout(literal, seed=2, action_seed=4, episodes=40)
    monkeypatch.setattr(env_module, "_LITERAL_TICKS", 0)
    want = rollout(want_general, seed=2, action_seed=4, episodes=40)
    steps = [step for step in want if len(step) == 5]
    left = [step for step in steps if any(step[2].values())]
    assert len(left) > 40 and any(any(step[3].values()) for step in steps)  # leaving and truncated ticks
    assert data_equivalence(got, want)
