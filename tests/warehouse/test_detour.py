"""Keeping away from people within a leg's time budget (`Priorities.human_detour`, `warehouse.planners.detour`)."""

import itertools
import math

import numpy as np
import pytest

from warehouse.layout import parse_layout
from warehouse.planners import make_planner
from warehouse.planners.detour import Detour, human_field, leg_values, wait_moves
from warehouse.route import Priorities, RouteError, parse_priorities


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


@pytest.mark.parametrize(("name", "takes"), [("pibt", True), ("gpibt", True), ("wppl", False), ("baseline", False)])
def test_which_planners_take_the_detour_budget(name, takes):
    lay = parse_layout("D....\n....G\n")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    planner = make_planner(name, free, seed=0, priorities=Priorities(length=0.5, energy=0.0, human_detour=1.25))
    assert (getattr(planner, "detour", None) is not None) == takes
