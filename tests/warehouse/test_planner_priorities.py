"""The served planners with priorities: the safety and energy priorities as route costs (pibt, gpibt, qtable,
baseline), valid steps, and the time budget for keeping away from people."""

import itertools
import math

import numpy as np
import pytest

from warehouse.layout import parse_layout, resolve_layout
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


# ---------------------------------------------------------------- energy and safety in the ranking
OPEN = "R.........\n..........\n..........\n..........\n..........\n..........\n.........G\nD.........\n"
ENERGY = Priorities(length=1.0, safety=0.0, energy=1.0)  # a quarter turn: half a tick


def _free(text):
    from warehouse.layout import parse_layout

    lay = parse_layout(text)
    return lay, ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)


def _walk(planner, start, goal, humans=(), ticks=40):
    pos, path = [start], [start]
    for _ in range(ticks):
        pos = planner.step(pos, [goal], list(humans))
        path.append(pos[0])
        if pos[0] == goal:
            break
    return path


def _turns(path):
    moves = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:], strict=False) if a != b]
    return sum(1 for m, n in zip(moves, moves[1:], strict=False) if m != n)


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_the_energy_priority_takes_a_shortest_route_with_one_turn(name):
    lay, free = _free(OPEN)
    start, goal = (0, 0), (6, 9)
    turns = []
    for seed in range(4):
        path = _walk(make_planner(name, free, seed=seed, priorities=ENERGY), start, goal)
        assert path[-1] == goal and len(path) - 1 == 15  # still a shortest route
        turns.append(_turns(path))
    assert turns == [1, 1, 1, 1]
    plain = [_turns(_walk(make_planner(name, free, seed=seed), start, goal)) for seed in range(4)]
    assert min(plain) > 1  # random ties among the shortest routes turn more


CORRIDOR = "R........G\n.########.\nD.........\n"
SAFE_PEOPLE = Priorities(length=1.0, safety=1.0, energy=0.0, min_dist=3.0, obstacles=10, human_weight=10.0)


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_the_safety_priority_keeps_clear_of_a_person_and_goes_on_once_the_person_has_gone(name):
    import math

    lay, free = _free(CORRIDOR)
    human = (0, 6)
    planner = make_planner(name, free, seed=0, priorities=SAFE_PEOPLE)
    safe = _walk(planner, (0, 0), (0, 9), [human], ticks=12)
    plain = _walk(make_planner(name, free, seed=0), (0, 0), (0, 9), [human], ticks=12)
    assert min(math.dist(c, human) for c in safe) > 2.5  # round by the lower corridor, short of the person
    assert min(math.dist(c, human) for c in plain) == 1  # without priorities it walks past the person
    assert safe[-1] != (0, 9)
    rest = _walk(planner, safe[-1], (0, 9), [], ticks=12)  # the person has gone
    assert rest[-1] == (0, 9)


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_an_idle_robot_steps_out_of_a_persons_way(name):
    lay, free = _free("..........\n..........\n..........\nD........G\n")
    planner = make_planner(name, free, seed=0, priorities=SAFE_PEOPLE)
    robot, human = (1, 5), (1, 6)
    nxt = planner.step([robot], [robot], [human])[0]
    assert nxt != robot and abs(nxt[1] - human[1]) + abs(nxt[0] - human[0]) >= 2
    assert make_planner(name, free, seed=0).step([robot], [robot], [human])[0] == robot  # off: it stays


def test_q_rows_are_charged_the_turn_and_the_humans_in_reward_units():
    from warehouse.planners.route_costs import RouteCosts

    lay, _ = _free(OPEN)
    p = Priorities(length=0.5, safety=0.5, energy=1.0, min_dist=3.0, obstacles=10, human_weight=10.0)
    route = RouteCosts(lay, p, SafetyCosts(lay, p))
    cell = lay.index((3, 3))
    quiet = route.human_reward(route.human_ticks([]))
    assert not quiet.any()  # no human: the Q-values already hold the static part
    adj = route.q_adjustment(cell, 3, 5, quiet)  # heading right: straight free, up/down a quarter, left a half turn
    assert adj.tolist() == [0.5, 0.5, 1.0, 0.0, 0.0]
    human = route.human_reward(route.human_ticks([lay.index((3, 5))]))
    adj = route.q_adjustment(cell, -1, 5, human)
    right, left = adj[3], adj[2]  # the move toward the person costs 0.5 * 10 * (3 - 1) = 10
    assert right == pytest.approx(10.0) and left == 0.0 and adj[4] == pytest.approx(0.5 * 10 * 1.0)


def test_bad_gpibt_priorities_are_refused():
    lay, free = _free(OPEN)
    with pytest.raises(ValueError, match="priorities: expected a warehouse.route.Priorities"):
        make_planner("gpibt", free, priorities={"energy": 1})


# ---------------------------------------------------------------- turn costs in space-time A* (baseline)
NOTCH = "R....#....\n..........\n..........\n..........\n..........\n..........\n.........G\nD.........\n"
"""Row 0 blocked at column 5: the plain search's tie-breaking (lower cell first) goes right, down a row, right and
down (3 turns); down column 0 and along row 6 is as short with 1 turn."""


def test_space_time_astar_with_turn_costs_takes_an_equally_short_route_with_fewer_turns():
    from warehouse.layout import StaticGrid
    from warehouse.planning import ReservationTable, space_time_astar

    lay, _ = _free(NOTCH)
    g = StaticGrid(lay)
    start, goal = lay.index((0, 0)), lay.index((6, 9))

    def route(**kw):
        out = space_time_astar(start, goal, g.heuristic(goal), g.nbrs, g.blocked, ReservationTable(), 40, **kw)
        assert out is not None and out[0] == start and out[-1] == goal
        return [lay.cell(c) for c in out]

    plain = route()
    assert route(turn=0.0) == plain and route(turn=0.0, heading=1) == plain  # no turn cost: the plain search
    assert len(plain) - 1 == 15 and _turns(plain) == 3
    for turn in (0.25, 0.5, 2.0):
        costed = route(turn=turn)
        assert len(costed) - 1 == 15 and _turns(costed) == 1


@pytest.mark.parametrize("turn, heading, match", [(-0.5, -1, "turn must be"), (float("nan"), -1, "turn must be"),
                                                  (0.5, 4, "heading must be"), (0.5, -2, "heading must be")])
def test_space_time_astar_refuses_bad_turn_costs(turn, heading, match):
    from warehouse.layout import StaticGrid
    from warehouse.planning import ReservationTable, space_time_astar

    lay, _ = _free(NOTCH)
    g = StaticGrid(lay)
    goal = lay.index((6, 9))
    with pytest.raises(ValueError, match=match):
        space_time_astar(0, goal, g.heuristic(goal), g.nbrs, g.blocked, ReservationTable(), 40, turn=turn,
                         heading=heading)


def test_the_baseline_with_the_energy_priority_turns_less_on_a_route_of_equal_length():
    lay, free = _free(NOTCH)
    plain = _walk(make_planner("baseline", free, seed=0), (0, 0), (6, 9))
    costed = _walk(make_planner("baseline", free, seed=0, priorities=ENERGY), (0, 0), (6, 9))
    assert plain[-1] == costed[-1] == (6, 9) and len(plain) == len(costed) == 16
    assert (_turns(plain), _turns(costed)) == (3, 1)
    safe_only = make_planner("baseline", free, seed=0, priorities=SAFE)
    assert safe_only.route is None  # no energy weight: the plain search, state (tick, cell)


def test_a_baseline_fleet_with_the_energy_priority_runs_without_collisions():
    from warehouse.route import RouteError

    lay = resolve_layout("default")
    plain = run_lifelong(lay, None, "baseline", ticks=120, seed=2)
    costed = run_lifelong(lay, None, "baseline", ticks=120, seed=2, priorities=ENERGY)
    assert costed.collisions == 0 and costed.deliveries > 0
    assert (plain.deliveries, plain.waits) != (costed.deliveries, costed.waits)
    for bad in ({"energy": -1.0}, {"energy": float("nan")}, {"min_dist": 0.0}):
        with pytest.raises(RouteError, match=next(iter(bad))):
            Priorities(**{"length": 1.0, **bad})
    with pytest.raises(ValueError, match="priorities: expected a warehouse.route.Priorities"):
        make_planner("baseline", _free(NOTCH)[1], priorities={"energy": 1})


# ---------------------------------------------------------------- the humans' reach (clearance field)
def test_the_humans_reach_adds_a_field_that_falls_off_to_zero_and_is_off_by_default():
    lay = resolve_layout("default")
    p = dict(length=0.5, safety=0.5, energy=0.0, min_dist=3.0, obstacles=10, human_weight=10.0)
    plain, same, wide = (SafetyCosts(lay, Priorities(**p, human_reach=r)) for r in (None, 3.0, 6.0))
    human = lay.index((10, 10))
    assert np.array_equal(plain.extra([human]), same.extra([human]))  # reach = MinDist: nothing added
    assert not same.clearance([human]).any() and not wide.clearance([]).any()  # no reach or no human: no field
    assert np.array_equal(plain.extra([]), wide.extra([]))
    assert np.array_equal(plain.ticks([human]), wide.ticks([human]))  # eq. 3.2 itself is unchanged
    added = wide.clearance([human]).reshape(lay.height, lay.width)
    assert np.array_equal(wide.extra([human]), np.rint(wide.ticks([human]) + added.reshape(-1)))
    # 0.5 x 10 x (6 - max(d, 3)) / 0.5 per human: 30 ticks within MinDist, 10 per cell less beyond, 0 from 6 on
    assert added[10, 10] == pytest.approx(30.0) and added[10, 12] == pytest.approx(30.0)
    assert added[10, 14] == pytest.approx(20.0) and added[10, 15] == pytest.approx(10.0)
    assert added[10, 16] == 0.0 and added[10, 4] == 0.0
    assert (added[lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)] == 0).all()


def test_the_humans_reach_is_validated_and_kept_out_of_the_json_when_unset():
    from warehouse.route import RouteError, parse_priorities

    for bad in (2.0, float("nan"), float("inf"), True, "6"):
        with pytest.raises(RouteError, match="priorities: human_reach must be"):
            Priorities(length=1.0, safety=1.0, min_dist=3.0, human_reach=bad)
    assert "human_reach" not in Priorities(length=1.0).as_dict()
    wide = Priorities(length=1.0, safety=1.0, human_reach=6.0)
    assert wide.as_dict()["human_reach"] == 6.0 and Priorities.from_dict(wide.as_dict()) == wide
    assert Priorities.from_dict({"length": 1.0}).reach == 3.0 and wide.reach == 6.0
    assert parse_priorities("safety=1", human_reach=5.0).human_reach == 5.0


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_a_robot_with_the_humans_reach_keeps_farther_from_a_person_and_goes_on_once_the_person_has_gone(name):
    import math

    lay, free = _free("..........\n" * 6 + "D........G\n")
    human = (3, 5)
    gaps = []
    for reach in (None, 4.0):
        p = Priorities(length=1.0, safety=1.0, energy=0.0, min_dist=2.0, obstacles=10, human_weight=10.0,
                       human_reach=reach)
        planner = make_planner(name, free, seed=0, priorities=p)
        path = _walk(planner, (3, 0), (3, 9), [human], ticks=40)
        gaps.append(min(math.dist(c, human) for c in path))
        assert _walk(planner, path[-1], (3, 9), [], ticks=20)[-1] == (3, 9)
    assert gaps[0] == 2.0 and gaps[1] >= 3.0  # MinDist 2 alone lets it pass at 2 cells; the reach keeps it farther
    base = Priorities(length=1.0, safety=1.0, min_dist=2.0, human_weight=10.0, human_reach=4.0)
    assert make_planner("baseline", free, seed=0, priorities=base).step([(3, 0)], [(3, 9)], [human]) == [(3, 1)]


def test_the_baseline_with_the_safety_priority_still_delivers_into_costly_pockets():
    # The A* heuristic is the cheapest cost to go over the safety costs: a route cut off by the window is scored on
    # what is left to pay, so entering a pocket lined with shelves never looks worse than waiting outside it.
    lay = resolve_layout("pockets_21")
    safe = Priorities(length=0.5, safety=0.5, energy=0.0, min_dist=3.0, obstacles=10, human_weight=10.0)
    result = run_lifelong(lay, None, "baseline", ticks=300, seed=0, priorities=safe)
    assert result.collisions == 0 and result.deliveries >= 10


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_a_robot_with_time_to_spare_takes_the_route_farthest_from_a_person_and_arrives_within_its_budget(name):
    lay = parse_layout("..........\n" * 7 + "D........G\n")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    person, start, goal = (2, 5), (0, 0), (7, 9)
    paths = {}
    for budget in (None, 1.25):
        planner = make_planner(name, free, seed=0, priorities=Priorities(length=0.5, energy=0.0, human_detour=budget))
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


@pytest.mark.parametrize("name", ["pibt", "gpibt"])
def test_without_people_the_detour_changes_no_move(name):
    lay = resolve_layout("default")
    free = ~lay.shelf_mask.reshape(lay.height, lay.width).astype(bool)
    rng = np.random.default_rng(0)
    cells = [tuple(int(v) for v in c) for c in np.argwhere(free)]
    picks = rng.choice(len(cells), size=8, replace=False)
    starts, goals = [cells[i] for i in picks[:4]], [cells[i] for i in picks[4:]]
    runs = []
    for budget in (None, 1.25):
        planner = make_planner(name, free, seed=1, priorities=Priorities(length=0.5, energy=0.0, human_detour=budget))
        assert (planner.detour is None) == (budget is None)
        pos, seen = starts, []
        for _ in range(30):
            pos = planner.step(pos, goals, [])
            seen.append(pos)
        runs.append(seen)
    assert runs[0] == runs[1]
