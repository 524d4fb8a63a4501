"""The served planners with priorities: the safety priority as route costs (pibt, qtable), valid steps."""

import numpy as np
import pytest

from warehouse.layout import resolve_layout
from warehouse.lifelong import run_lifelong
from warehouse.planners import make_planner
from warehouse.planners.pibt import SafetyCosts
from warehouse.route import Priorities

SAFE = Priorities(length=1.0, safety=1.0, energy=0.0, min_dist=3.0, obstacles=10, human_weight=3.0)


def test_safety_costs_rise_near_humans_and_shelves():
    lay = resolve_layout("default")
    costs = SafetyCosts(lay, SAFE)
    alone = costs.extra([])
    human = lay.index((10, 10))
    near = costs.extra([human])
    assert near[human] > alone[human] and near[lay.index((10, 11))] > alone[lay.index((10, 11))]
    assert near[lay.index((0, 20))] == alone[lay.index((0, 20))]  # far from the human: only walls count
    assert alone[lay.index((5, 5))] > alone[lay.index((10, 10))]  # beside a shelf row vs the open floor
    assert (near >= 0).all() and near.dtype == np.int64


def test_pibt_with_priorities_steps_are_moves_or_stays():
    lay = resolve_layout("default")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    planner = make_planner("pibt", free, seed=0, priorities=SAFE)
    pos = [lay.robot_starts[i] for i in range(3)]
    goals = [lay.goals[i] for i in range(3)]
    for _ in range(10):
        nxt = planner.step(pos, goals)
        assert len(set(nxt)) == 3
        for a, b in zip(pos, nxt, strict=True):
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 and free[b]
        pos = nxt


def test_bad_priorities_option_is_refused():
    lay = resolve_layout("default")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    with pytest.raises(ValueError, match="priorities: expected a warehouse.route.Priorities"):
        make_planner("pibt", free, priorities={"safety": 1})


def test_a_pibt_fleet_with_the_safety_priority_runs_without_collisions():
    lay = resolve_layout("default")
    plain = run_lifelong(lay, None, "pibt", ticks=150, seed=1)
    safe = run_lifelong(lay, None, "pibt", ticks=150, seed=1, priorities=SAFE)
    assert safe.collisions == 0 and safe.deliveries > 0
    assert (plain.deliveries, plain.waits) != (safe.deliveries, safe.waits)  # the costs changed the routes


def test_weighted_space_time_astar_is_the_shortest_with_zero_costs_and_goes_round_a_costly_cell():
    from warehouse.layout import StaticGrid, parse_layout
    from warehouse.planning import ReservationTable, space_time_astar

    lay = parse_layout("R....\n.....\n....G\nD....\n")
    g = StaticGrid(lay)
    start, goal = lay.index((0, 0)), lay.index((2, 4))
    plain = space_time_astar(start, goal, g.heuristic(goal), g.nbrs, g.blocked, ReservationTable(), 40)
    zero = space_time_astar(start, goal, g.heuristic(goal), g.nbrs, g.blocked, ReservationTable(), 40,
                            cell_cost=[0] * lay.n_cells)
    assert plain is not None and zero is not None and len(zero) == len(plain) == 7
    cost = [0] * lay.n_cells
    for c in range(5):  # row 1 is costly: the cheapest route keeps to row 0 and crosses row 1 once
        cost[lay.index((1, c))] = 5
    route = space_time_astar(start, goal, g.heuristic(goal), g.nbrs, g.blocked, ReservationTable(), 40,
                             cell_cost=cost)
    assert route is not None and route[-1] == goal
    assert sum(1 for c in route if lay.cell(c)[0] == 1) == 1


def test_a_baseline_fleet_with_the_safety_priority_runs_without_collisions():
    lay = resolve_layout("default")
    plain = run_lifelong(lay, None, "baseline", ticks=120, seed=2)
    safe = run_lifelong(lay, None, "baseline", ticks=120, seed=2, priorities=SAFE)
    assert safe.collisions == 0 and safe.deliveries > 0
    assert (plain.deliveries, plain.waits) != (safe.deliveries, safe.waits)
