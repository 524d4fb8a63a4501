"""Keeping away from people within a leg's time budget (`Priorities.human_detour`, `warehouse.planners.detour`)."""

import itertools
import math

import numpy as np
import pytest

from warehouse.layout import parse_layout, resolve_layout
from warehouse.planners import make_planner
from warehouse.planners.detour import Detour, human_field, leg_values, wait_moves
from warehouse.route import Priorities, RouteError, parse_priorities

LENGTH = Priorities(length=0.5, safety=0.0, energy=0.0, min_dist=3.0, obstacles=10, human_weight=10.0)


def _brute(moves: np.ndarray, reward: np.ndarray, end: int, steps: int, stop: bool) -> np.ndarray:
    """Every sequence of `steps` choices from every cell: the best sum of rewards of a path to `end`."""
    n = reward.shape[0]
    out = np.full(n + 1, -np.inf)
    for start in range(n):
        for picks in itertools.product(range(moves.shape[1]), repeat=steps):
            cell, total, ok = start, 0.0, True
            if stop and cell == end:
                out[start] = max(out[start], 0.0)
                continue
            for k in picks:
                nxt = moves[cell, k]
                if nxt >= n:
                    ok = False
                    break
                cell, total = nxt, total + reward[nxt]
                if stop and cell == end:
                    break
            if ok and cell == end:
                out[start] = max(out[start], total)
    return out


@pytest.mark.parametrize("stop", [True, False])
def test_the_leg_values_are_the_best_paths(stop):
    lay = parse_layout("D..\n.#.\n..G\n")
    moves = wait_moves(lay)
    reward = np.random.default_rng(3).normal(size=lay.n_cells)
    for steps in (2, 4):
        want = _brute(moves, reward, 8, steps, stop)
        assert np.allclose(leg_values(moves, reward, 8, steps, stop), want), steps
    # the shelf has no moves, and a cell out of reach in time has none either
    assert leg_values(moves, reward, 8, 4, stop)[4] == -np.inf
    assert leg_values(moves, reward, 8, 1, stop)[0] == -np.inf


def test_the_human_field_is_the_distance_to_the_nearest_person():
    lay = parse_layout("D....\n....G\n")
    field = human_field(lay, [lay.index((0, 0)), lay.index((1, 4))])
    assert field[lay.index((0, 0))] == 0.0 and field[lay.index((1, 3))] == 1.0
    assert field[lay.index((0, 2))] == 2.0 and field[lay.index((1, 1))] == pytest.approx(math.sqrt(2))


def test_the_detour_budget_is_validated_and_kept_out_of_the_json_when_unset():
    for bad in (0.99, 0.0, -1.0, float("nan"), float("inf"), True, "1.5"):
        with pytest.raises(RouteError, match="priorities: human_detour must be a finite number >= 1"):
            Priorities(length=1.0, human_detour=bad)
    assert "human_detour" not in Priorities(length=1.0).as_dict()
    budget = Priorities(length=1.0, human_detour=1.25)
    assert budget.as_dict()["human_detour"] == 1.25 and Priorities.from_dict(budget.as_dict()) == budget
    assert parse_priorities("length=1", human_detour=1.5).human_detour == 1.5


def _walk(planner, start, goal, humans, ticks=40):
    pos, path = [start], [start]
    for _ in range(ticks):
        pos = planner.step(pos, [goal], list(humans))
        path.append(pos[0])
        if pos[0] == goal:
            break
    return path


def test_a_robot_with_time_to_spare_takes_the_route_farthest_from_a_person_and_arrives_within_its_budget():
    lay = parse_layout("..........\n" * 7 + "D........G\n")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    person, start, goal = (2, 5), (0, 0), (7, 9)
    paths = {}
    for budget in (None, 1.25):
        planner = make_planner("pibt", free, seed=0, priorities=Priorities(length=0.5, energy=0.0, human_detour=budget))
        paths[budget] = _walk(planner, start, goal, [person])
        assert paths[budget][-1] == goal and len(paths[budget]) - 1 <= math.ceil(1.25 * 16)
    total = {k: sum(math.dist(c, person) for c in p[1:]) for k, p in paths.items()}
    # every shortest route (7 moves down, 9 right in some order): the detour takes the one farthest from the person
    best = max(sum(math.dist(c, person) for c in _route(start, order)) for order in itertools.combinations(range(16), 7))
    assert len(paths[1.25]) - 1 == 16 and total[1.25] == pytest.approx(best)
    assert total[None] < best


def _route(start, downs):
    cells, (r, c) = [], start
    for k in range(16):
        r, c = (r + 1, c) if k in downs else (r, c + 1)
        cells.append((r, c))
    return cells


def test_without_people_the_detour_changes_no_move():
    lay = resolve_layout("default")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    rng = np.random.default_rng(0)
    cells = [tuple(int(v) for v in c) for c in np.argwhere(free)]
    picks = rng.choice(len(cells), size=8, replace=False)
    starts, goals = [cells[i] for i in picks[:4]], [cells[i] for i in picks[4:]]
    runs = []
    for budget in (None, 1.25):
        planner = make_planner("pibt", free, seed=1, priorities=Priorities(length=0.5, energy=0.0, human_detour=budget))
        assert (planner.detour is None) == (budget is None)
        pos, seen = starts, []
        for _ in range(30):
            pos = planner.step(pos, goals, [])
            seen.append(pos)
        runs.append(seen)
    assert runs[0] == runs[1]


def test_a_robot_held_up_past_its_budget_keeps_its_planners_order():
    lay = parse_layout("D....G\n")
    detour = Detour(lay, 1.5)
    dist = np.array([5, 4, 3, 2, 1, 0], np.float64)
    prefs = [[2, 0, 1]]  # not the order the detour would give
    detour.rank(prefs, [1], [5], [0], [0], lambda g: dist, lambda i: False)
    assert prefs == [[2, 1, 0]]  # its first tick: 6 ticks for 4 moves, each tick dearer than any cell is far
    detour.rank(prefs, [1], [5], [0], [0], lambda g: dist, lambda i: False)
    prefs = [[2, 0, 1]]
    detour.rank(prefs, [1], [5], [0], [0], lambda g: dist, lambda i: False)
    assert prefs == [[2, 0, 1]]  # held up two ticks: 4 left for 4 moves, no time to spare, the order is its own
