"""Priority shaping of the training rewards (warehouse.core.shaping): the distances, the merge with humans,
the per-tick costs, and priorities off leaving training exactly as it was."""

import math

import numpy as np
import pytest

from warehouse import core
from warehouse.layout import parse_layout
from warehouse.qlearning import QLearningConfig, run_episodes
from warehouse.route import Priorities, RouteError, parse_priorities
from warehouse.sim import WarehouseConfig

LAYOUT = parse_layout("D....\n.#...\n...#.\nR...G\n..H..\n")


def _brute_static(blocked, walls, n, min_dist):
    h, w = blocked.shape
    obstacles = [(r, c) for r in range(h) for c in range(w) if blocked[r, c]]
    if walls:
        obstacles += [(r, c) for r in range(-1, h + 1) for c in range(-1, w + 1) if not (0 <= r < h and 0 <= c < w)]
    out = np.full((h * w, n), np.inf)
    for r in range(h):
        for c in range(w):
            ds = sorted(d for (orow, ocol) in obstacles if 0 < (d := math.hypot(orow - r, ocol - c)) < min_dist)
            out[r * w + c, :len(ds[:n])] = ds[:n]
    return out


@pytest.mark.parametrize(("walls", "n", "min_dist"), [(False, 3, 2.5), (True, 10, 3.0), (True, 2, 1.5)])
def test_static_distances_match_a_brute_force_search(walls, n, min_dist):
    blocked = LAYOUT.shelf_mask.reshape(LAYOUT.height, LAYOUT.width).astype(bool)
    got = core.static_distances(blocked, walls, n, min_dist)
    want = _brute_static(blocked, walls, n, min_dist)
    np.testing.assert_allclose(np.sort(got, axis=1), want)


def _brute_safety(p, static_row, cell, humans, width):
    r0, c0 = divmod(cell, width)
    items = [(d, 1, 1.0) for d in static_row if np.isfinite(d)]
    for h in humans:
        hr, hc = divmod(int(h), width)
        d = math.hypot(hr - r0, hc - c0)
        if d < p.min_dist:
            items.append((d, 0, p.human_weight))
    items.sort(key=lambda x: (x[0], x[1]))  # at equal distance a human comes before a static obstacle
    return p.safety * sum(w * (p.min_dist - d) for d, _, w in items[:p.obstacles])


@pytest.mark.parametrize("obstacles", [1, 2, 4, 10])
def test_safety_cost_takes_the_n_closest_of_shelves_walls_and_humans(obstacles):
    p = Priorities(length=1, safety=0.7, energy=0, min_dist=2.5, obstacles=obstacles, human_weight=3.0)
    sh = core.new_shaping(LAYOUT.height, LAYOUT.width, LAYOUT.shelf_mask, True, length=1, energy=0, safety=0.7,
                          min_dist=2.5, obstacles=obstacles, human_weight=3.0)
    humans = np.array([LAYOUT.index((4, 2)), LAYOUT.index((2, 2)), LAYOUT.index((0, 4))], np.int64)
    for cell in range(LAYOUT.n_cells):
        if LAYOUT.shelf_mask[cell]:
            continue
        want = _brute_safety(p, sh.static_near[cell], cell, humans, LAYOUT.width)
        assert core.safety_cost(sh, cell, humans) == pytest.approx(want), cell
    assert core.safety_cost(sh, LAYOUT.index((2, 1)), humans[:0]) > 0  # the shelf at (1, 1) alone costs


def _steps(priorities, stage=2, episodes=3, seed=4):
    env = WarehouseConfig(layout=LAYOUT, stage=stage, max_steps=30)
    hp = QLearningConfig(encoding="cell-dest", action_mask=True, dynamic_mask=False, no_reversal=False, wait=False)
    from warehouse.encoding import StateEncoding

    n_states = StateEncoding.for_layout(hp.encoding, LAYOUT).n_states
    tables = np.zeros((1, n_states, 4))
    seen = []

    def on_step(sim, actions, rewards):
        seen.append((list(sim.pos), list(actions), list(rewards), list(sim.state.outcome), list(sim.state.active)))

    run_episodes(tables, [0], env, hp, episodes, np.random.default_rng(seed), on_step=on_step, priorities=priorities)
    return seen, tables


def test_length_costs_k_d_per_move_and_energy_by_the_turn_angle():
    seen, _ = _steps(Priorities(length=2.0, safety=0.0, energy=3.0))
    heading = -1
    checked = 0
    for _pos, actions, rewards, outcome, active in seen:
        a, r = actions[0], rewards[0]
        if outcome[0] == core.CRASH_STATIC:
            assert r == -100.0
            heading = -1
            continue
        if not active[0]:  # arrival: +K plus the move's costs
            heading = -1
            continue
        if heading < 0 or heading == a:
            turn = 0.0
        elif heading // 2 == a // 2:
            turn = 3.0
        else:
            turn = 1.5
        assert r == pytest.approx(-2.0 - turn)
        heading = a
        checked += 1
    assert checked > 10


def test_priorities_off_or_all_zero_train_exactly_as_without():
    _, plain = _steps(None, stage=3, episodes=20)
    _, zero = _steps(Priorities(0.0, 0.0, 0.0), stage=3, episodes=20)
    _, shaped = _steps(Priorities(1.0, 0.5, 1.0), stage=3, episodes=20)
    assert np.array_equal(plain, zero)
    assert not np.array_equal(plain, shaped)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"length": -1.0}, "length must be >= 0"),
        ({"safety": float("nan")}, "safety must be a finite number"),
        ({"energy": float("inf")}, "energy must be a finite number"),
        ({"human_weight": -2.0}, "human_weight must be >= 0"),
        ({"min_dist": 0.0}, "min_dist must be a finite number > 0"),
        ({"obstacles": 0}, "obstacles must be an integer >= 1"),
    ],
)
def test_bad_priorities_name_the_field(kwargs, message):
    with pytest.raises(RouteError, match=message):
        Priorities(**kwargs)


def test_parse_and_dict_round_trip():
    p = parse_priorities("length=1, safety=0.5", min_dist=2.0, obstacles=4, human_weight=5.0)
    assert p == Priorities(1.0, 0.5, 0.0, 2.0, 4, 5.0)
    assert Priorities.from_dict(p.as_dict()) == p
    with pytest.raises(RouteError, match="unknown field 'speed'"):
        Priorities.from_dict({"speed": 1})
