import numpy as np
import pytest

from warehouse.encoding import StateEncoding
from warehouse.layout import default_layout, parse_layout
from warehouse.qlearning import (
    FAITHFUL,
    QLearningConfig,
    greedy,
    initial_q_table,
    linear,
    q_update,
    run_episodes,
)
from warehouse.sim import WarehouseConfig


def test_updates_are_eqs_3_23_and_3_24():
    q = np.zeros((2, 4))
    q[0, 1] = 10.0
    q_update(q, 0, 1, 5.0, 20.0, alpha=0.5, gamma=0.9)
    assert q[0, 1] == pytest.approx(0.5 * 10 + 0.5 * (5 + 0.9 * 20))
    q_update(q, 1, 2, -100.0, None, alpha=0.2, gamma=0.9)
    assert q[1, 2] == pytest.approx(-20.0)


def test_greedy_breaks_ties_with_the_given_generator():
    row = [1.0, 3.0, 3.0, 0.0]
    picks = {greedy(row, None, np.random.default_rng(s)) for s in range(30)}
    assert picks == {1, 2}
    assert greedy(row, [1, 0, 1, 1], np.random.default_rng(0)) == 2
    a = [greedy([0.0] * 4, None, np.random.default_rng(7)) for _ in range(3)]
    b = [greedy([0.0] * 4, None, np.random.default_rng(7)) for _ in range(3)]
    assert a == b


def test_linear_epsilon_decay():
    assert linear(1.0, 0.1, 0, 10) == 1.0
    assert linear(1.0, 0.1, 9, 10) == pytest.approx(0.1)


@pytest.mark.parametrize("init", ["dijkstra", "heuristic"])
def test_initialisation_raises_one_action_per_state(init):
    lay = default_layout()
    enc = StateEncoding.for_layout("cell-dest", lay)
    q = initial_q_table(enc, lay, init, 50.0)
    assert ((q == 50.0).sum(axis=1) == 1).all()
    assert set(np.unique(q)) == {0.0, 50.0}


def test_dijkstra_initialisation_follows_shortest_paths_around_shelves():
    lay = parse_layout("D....\n.###.\n..G..\n")
    enc = StateEncoding.for_layout("cell-dest", lay)
    q = initial_q_table(enc, lay, "dijkstra", 5.0)
    goal = 1  # destinations: desk 0, goal 1
    # From (0,2) above the shelf row, the heuristic would go down into the shelf; Dijkstra goes sideways.
    s = enc.encode(lay.index((0, 2)), goal, 0)
    assert int(np.argmax(q[s])) in (2, 3)
    h = initial_q_table(enc, lay, "heuristic", 5.0)
    assert int(np.argmax(h[s])) == 1


def test_shortest_path_initialisation_is_bellman_consistent():
    lay = default_layout()
    enc = StateEncoding.for_layout("cell-dest-occ4", lay)
    q = initial_q_table(enc, lay, "shortest-path", 100.0, gamma=0.9)
    dest = 3
    cell = lay.index((10, 10))
    d = lay.distances_to(lay.index(lay.destinations[dest]))
    row = q[enc.encode(cell, dest, 0)]
    for a, nxt in enumerate(lay.neighbours[cell]):
        assert row[a] == pytest.approx(100.0 * 0.9 ** d[nxt])
    assert np.array_equal(row, q[enc.encode(cell, dest, 7)])


def test_greedy_evaluation_changes_nothing():
    env = WarehouseConfig(stage=4)
    enc = StateEncoding.for_layout("cell-dest-occ4", env.layout)
    hp = QLearningConfig()
    tables = np.stack([initial_q_table(enc, env.layout, hp.init, hp.init_value, hp.gamma)] * 3)
    before = tables.copy()
    stats = run_episodes(tables, [0, 1, 2], env, hp, 5, np.random.default_rng(0), learn=False)
    assert np.array_equal(before, tables)
    assert len(stats) == 5


def test_learning_on_stage_1_improves_a_zero_table():
    env = WarehouseConfig(stage=1, max_steps=100)
    hp = FAITHFUL
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    tables = np.zeros((1, enc.n_states, 4))
    stats = run_episodes(tables, [0], env, hp, 1500, np.random.default_rng(1))
    early = np.mean([s.success_rate for s in stats[:200]])
    late = np.mean([s.success_rate for s in stats[-200:]])
    assert late > early + 0.2
    assert np.abs(tables).sum() > 0


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="alpha"):
        QLearningConfig(alpha=1.5)
    with pytest.raises(ValueError, match="init"):
        QLearningConfig(init="random")  # type: ignore[arg-type]
