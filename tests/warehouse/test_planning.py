"""The classical baseline: routes are legal and collision-free, goals are reached, deliveries get done."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from warehouse.fleet import FleetSim
from warehouse.layout import (
    Layout,
    default_layout,
    generate_layout,
    parse_layout,
    with_robot_starts,
)
from warehouse.lifelong import DeliveryResult, run_deliveries
from warehouse.planning import (
    BaselineController,
    PrioritizedPlanner,
    ReservationTable,
    resolve_moves,
)

# A one-cell-wide corridor with two side pockets (the desk above, the goal below).
CORRIDOR = """
#####D#
R.....R
###G###
"""


def check_routes(layout: Layout, routes: list[list[int]], starts: list[int]) -> None:
    """Legal steps (a 4-neighbour or a wait, never a shelf), no shared cell, no swap."""
    assert len({len(r) for r in routes}) == 1, "routes must share one length"
    nbrs, shelf = layout.neighbours, layout.shelf_mask
    for i, route in enumerate(routes):
        assert route[0] == starts[i]
        for t, cell in enumerate(route):
            assert not shelf[cell], f"robot {i} on a shelf at tick {t}"
            if t:
                prev = route[t - 1]
                assert cell == prev or cell in nbrs[prev], f"robot {i} jumps {prev}->{cell} at tick {t}"
    for t in range(len(routes[0])):
        cells = [r[t] for r in routes]
        assert len(set(cells)) == len(cells), f"two robots share a cell at tick {t}: {cells}"
        if t:
            for i, ri in enumerate(routes):
                for j, rj in enumerate(routes):
                    if i < j and ri[t] != ri[t - 1]:
                        assert not (ri[t] == rj[t - 1] and rj[t] == ri[t - 1]), f"robots {i},{j} swap at tick {t}"


def test_corridor_head_on_is_resolved_by_waiting_or_sidestepping() -> None:
    layout = parse_layout(CORRIDOR)
    starts = [layout.index((1, 0)), layout.index((1, 6))]
    goals = starts[::-1]
    planner = PrioritizedPlanner(layout)
    routes = planner.plan(starts, goals)
    check_routes(layout, routes, starts)
    assert [r[-1] for r in routes] == goals
    assert planner.unreached == []
    pockets = {layout.index((0, 5)), layout.index((2, 3))}
    assert any(c in pockets for r in routes for c in r), "someone has to step into a pocket"
    assert len(routes[0]) - 1 > 6, "the head-on pair cannot both take the 6-step straight route"


def test_default_layout_robots_reach_goals() -> None:
    layout = default_layout()
    starts = [layout.index(c) for c in layout.robot_starts]
    for goals in ([layout.index(c) for c in layout.goals], [layout.index(c) for c in layout.desks][::-1]):
        planner = PrioritizedPlanner(layout)
        routes = planner.plan(starts, goals)
        check_routes(layout, routes, starts)
        assert [r[-1] for r in routes] == goals
        assert planner.unreached == []


def test_generated_32x32_ten_robots_reach_goals() -> None:
    layout = generate_layout(32, 32, robots=10, desks=5, goals=5, seed=1)
    starts = [layout.index(c) for c in layout.robot_starts]
    rng = np.random.default_rng(7)
    floor = [c for c in layout.free_cells if c not in set(starts)]
    for goals in (
        [layout.index(c) for c in layout.destinations],
        [floor[int(k)] for k in rng.choice(len(floor), size=10, replace=False)],
    ):
        planner = PrioritizedPlanner(layout)
        routes = planner.plan(starts, goals)
        check_routes(layout, routes, starts)
        assert [r[-1] for r in routes] == goals
        assert planner.unreached == []
        dist = [layout.distances_to(g)[s] for s, g in zip(starts, goals, strict=True)]
        assert len(routes[0]) - 1 >= max(dist)


def test_reserved_cells_and_moves_are_respected() -> None:
    layout = parse_layout(CORRIDOR)
    a, b = layout.index((1, 1)), layout.index((1, 2))
    reserved = ReservationTable()
    reserved.reserve_cell(b, 1, 99)  # someone else stands on b at tick 1
    routes = PrioritizedPlanner(layout).plan([a], [b], reserved)
    assert routes[0][1] != b and routes[0][-1] == b
    assert reserved.vertex == {(b, 1): 99}, "plan must not change the caller's table"
    swap = ReservationTable()
    swap.reserve_move(b, a, 0, 99)
    swap.reserve_cell(b, 0, 99)
    swap.reserve_cell(a, 1, 99)
    route = PrioritizedPlanner(layout).plan([b], [a], swap)[0]
    assert route[1] != a, "moving b->a while another robot moves a->b is a swap"


def test_impossible_problem_falls_back_to_waiting() -> None:
    layout = parse_layout("D.G\nR.R")
    starts = [layout.index((1, 0)), layout.index((1, 2))]
    planner = PrioritizedPlanner(layout, max_horizon=12)
    routes = planner.plan(starts, [layout.index((0, 1))] * 2)  # both want one cell
    check_routes(layout, routes, starts)
    assert len(planner.unreached) == 1
    stuck = planner.unreached[0]
    assert set(routes[stuck]) == {starts[stuck]}
    assert routes[1 - stuck][-1] == layout.index((0, 1))


def test_controller_moves_never_collide() -> None:
    layout = default_layout()
    controller = BaselineController(layout, window=12)
    rng = np.random.default_rng(0)
    floor = list(layout.free_cells)
    nbrs = layout.neighbours
    for _ in range(60):
        picks = [floor[int(k)] for k in rng.choice(len(floor), size=14, replace=False)]
        robots, humans = picks[:12], picks[12:]
        dest = [floor[int(k)] if k % 5 else -1 for k in rng.integers(len(floor), size=12)]
        acts = controller.actions(robots, dest, humans)
        nxt = [c if a is None else nbrs[c][a] for c, a in zip(robots, acts, strict=True)]
        assert all(c >= 0 and not layout.shelf_mask[c] for c in nxt)
        assert not set(nxt) & set(humans)
        assert len(set(nxt)) == len(nxt)
        for i in range(12):
            for j in range(12):
                assert not (i != j and nxt[i] == robots[j] and nxt[j] == robots[i] and nxt[i] != robots[i])


def test_resolve_moves_breaks_ties_and_chains() -> None:
    layout = parse_layout(CORRIDOR)
    nbrs, blocked = layout.neighbours, layout.shelf_mask.tolist()
    c = [layout.index((1, k)) for k in range(7)]
    # 0 and 1 head into one cell: the earlier robot wins.
    assert resolve_moves([c[1], c[3]], [c[2], c[2]], [], nbrs, blocked) == [c[2], c[3]]
    # A swap is refused to both.
    assert resolve_moves([c[1], c[2]], [c[2], c[1]], [], nbrs, blocked) == [c[1], c[2]]
    # A train may follow its leader, but stops when the leader is blocked by a human.
    assert resolve_moves([c[1], c[2]], [c[2], c[3]], [], nbrs, blocked) == [c[2], c[3]]
    assert resolve_moves([c[1], c[2]], [c[2], c[3]], [c[3]], nbrs, blocked) == [c[1], c[2]]


def test_controller_solves_the_corridor_online() -> None:
    layout = parse_layout(CORRIDOR)
    controller = BaselineController(layout)
    pos = [layout.index((1, 0)), layout.index((1, 6))]
    goals = pos[::-1]
    for _ in range(40):
        if pos == goals:
            break
        acts = controller.actions(pos, goals, [])
        pos = [c if a is None else layout.neighbours[c][a] for c, a in zip(pos, acts, strict=True)]
        assert pos[0] != pos[1]
    assert pos == goals


DELIVERIES = [(k % 3, (2 * k + 1) % 3) for k in range(10)]


def _baseline_deliveries(layout: Layout, robots: int, humans: int, deliveries: list[tuple[int, int]], seed: int,
                         max_ticks: int) -> DeliveryResult:
    """The baseline fleet doing `deliveries` among walking humans, in the one world loop."""
    sim = FleetSim.new(layout, None, robots, humans, seed=seed, planner="baseline")
    return run_deliveries(sim, deliveries, max_ticks)


@pytest.mark.parametrize("robots", range(2, 8))
def test_delivery_episode_default_layout(robots: int) -> None:
    result = _baseline_deliveries(with_robot_starts(default_layout(), robots), robots, 2, DELIVERIES, seed=robots,
                                  max_ticks=2000)
    assert result.finished
    assert result.deliveries == result.completed == 10
    assert result.collisions == 0
    assert 0 < result.ticks < 2000


def test_delivery_episode_is_reproducible() -> None:
    lay = with_robot_starts(default_layout(), 5)
    runs = [_baseline_deliveries(lay, 5, 2, DELIVERIES, seed=3, max_ticks=2000) for _ in range(2)]
    assert replace(runs[0], seconds=0.0) == replace(runs[1], seconds=0.0)


def test_delivery_episode_generated_32x32() -> None:
    layout = generate_layout(32, 32, robots=10, desks=5, goals=5, seed=1)
    result = _baseline_deliveries(layout, 10, 2, [(k % 5, k % 5) for k in range(10)], seed=0, max_ticks=2000)
    assert result.finished and result.deliveries == 10 and result.collisions == 0


def test_a_delivery_naming_no_desk_is_refused() -> None:
    sim = FleetSim.new(default_layout(), None, 2, 0, seed=0, planner="baseline")
    with pytest.raises(ValueError, match=r"deliveries\[1\]: \(0, 7\) names no desk/goal"):
        run_deliveries(sim, [(0, 0), (0, 7)], 100)
