"""The ``gpibt`` planner (guided PIBT): the planner protocol's conflict rules, determinism by iteration
count, its traffic costs, and its option checks."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse import gpibt_kernels
from warehouse.planners import PLANNERS, make_planner


def _instance(seed: int, n: int, shape: tuple[int, int] = (12, 15)) -> tuple[np.ndarray, list, list]:
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > 0.2
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free)]
    picks = rng.choice(len(cells), 2 * n, replace=False)
    return free, [cells[i] for i in picks[:n]], [cells[i] for i in picks[n:]]


def _run(planner, free, positions, goals, ticks, blocked=None):
    trail = []
    for _ in range(ticks):
        nxt = planner.step(positions, goals, blocked)
        assert len(nxt) == len(positions) and len(set(nxt)) == len(nxt)  # no vertex conflict
        for i, (a, b) in enumerate(zip(positions, nxt, strict=True)):
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 and free[b]  # a stay or a 4-neighbour on the floor
            assert blocked is None or b == a or b not in blocked
            j = positions.index(b) if b in positions else -1
            assert j < 0 or j == i or nxt[j] != a  # no swap conflict
        trail.append(nxt)
        positions = nxt
        goals = [g if g != p else positions[(k + 1) % len(positions)] for k, (g, p) in enumerate(zip(goals, positions, strict=True))]
    return trail


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_steps_are_conflict_free_4_connected_moves(seed):
    free, positions, goals = _instance(seed, 30)
    planner = make_planner("gpibt", free, seed=seed, budget_ms=None)
    trail = _run(planner, free, positions, goals, 40)
    assert sum(a != b for a, b in zip(positions, trail[0], strict=True)) > 0


def test_blocked_cells_are_never_entered():
    free, positions, goals = _instance(4, 20)
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free) if tuple(int(x) for x in c) not in positions]
    _run(make_planner("gpibt", free, seed=4, budget_ms=None), free, positions, goals, 20, blocked=cells[:6])


def test_by_iteration_count_a_seed_gives_one_run():
    free, positions, goals = _instance(5, 40)
    runs = [_run(make_planner("gpibt", free, seed=9, budget_ms=None, refresh=4), free, positions, goals, 30)
            for _ in range(2)]
    assert runs[0] == runs[1]
    other = _run(make_planner("gpibt", free, seed=10, budget_ms=None, refresh=4), free, positions, goals, 30)
    assert other != runs[0]  # the seed breaks ties


def test_a_lone_robot_walks_a_shortest_path():
    free = np.ones((5, 7), dtype=bool)
    free[1:4, 3] = False
    planner = make_planner("gpibt", free, budget_ms=None)
    pos, steps = [(2, 0)], 0
    while pos != [(2, 6)]:
        pos = planner.step(pos, [(2, 6)])
        steps += 1
        assert steps <= 10
    assert steps == 10  # around the wall: 2 up, 6 right, 2 down


def test_head_on_traffic_makes_an_edge_dearer():
    free = np.ones((1, 4), dtype=bool)
    nbrs = gpibt_kernels.neighbour_table(free.reshape(-1), 1, 4)
    flow, waits = np.zeros((4, 4)), np.zeros(4)
    gpibt_kernels.decay_flow(nbrs, flow, waits, np.array([2, 0]), np.array([1, 0]), np.array([0, 3]), 0.5)
    assert flow[2, 2] == 1.0 and waits[0] == 1.0  # robot 0 went left from 2 to 1; robot 1 waited on 0
    w = gpibt_kernels.edge_weights(nbrs, flow, waits, 2.0, 3.0)
    assert w[1, 3] == 1.0 + 2.0  # 1 -> 2 runs against that move
    assert w[1, 2] == 1.0 + 3.0  # 1 -> 0 enters the queue
    assert w[2, 3] == 1.0
    table = np.zeros((1, 4))
    gpibt_kernels.cost_rows(nbrs, w, np.array([3]), np.array([0]), table)
    assert table[0].tolist() == [1.0 + 3.0 + 1.0, 3.0 + 1.0, 1.0, 0.0]  # 0 -> 1 costs 1: nobody went 1 -> 0


def test_bad_options_are_named():
    free = np.ones((3, 3), dtype=bool)
    for options, message in [({"contra": -1}, "contra: must be a number >= 0"),
                             ({"decay": 1.0}, r"decay: must be a number in \[0, 1\)"),
                             ({"refresh": 1.5}, "refresh: must be a whole number >= 0"),
                             ({"budget_ms": 0}, "budget_ms: must be a number > 0 or None"),
                             ({"occupied_last": 1}, "occupied_last: must be True or False"),
                             ({"swap": "yes"}, "swap: must be True or False"),
                             ({"window": 3}, "window: not an option of planner 'gpibt'")]:
        with pytest.raises(ValueError, match=message):
            make_planner("gpibt", free, **options)
    assert "gpibt" in PLANNERS and not PLANNERS["gpibt"].needs_policy


@pytest.mark.parametrize("seed", [0, 3])
def test_shared_maps_mode_steps_are_conflict_free(seed):
    free, positions, goals = _instance(seed, 30)
    planner = make_planner("gpibt", free, seed=seed, budget_ms=None, maps="shared")
    trail = _run(planner, free, positions, goals, 40)
    assert planner.shared and planner.table.size == 0  # no per-robot map kept
    assert sum(a != b for a, b in zip(positions, trail[0], strict=True)) > 0


def test_shared_maps_mode_lone_robot_walks_a_shortest_path_and_keeps_blocked_cells_free():
    free = np.ones((5, 7), dtype=bool)
    free[1:4, 3] = False
    planner = make_planner("gpibt", free, budget_ms=None, maps="shared")
    pos, steps = [(2, 0)], 0
    while pos != [(2, 6)]:
        pos = planner.step(pos, [(2, 6)])
        steps += 1
        assert steps <= 10
    assert steps == 10
    f2, positions, goals = _instance(4, 20)
    cells = [tuple(int(x) for x in c) for c in np.argwhere(f2) if tuple(int(x) for x in c) not in positions]
    _run(make_planner("gpibt", f2, seed=4, budget_ms=None, maps="shared"), f2, positions, goals, 20, blocked=cells[:6])


def test_auto_maps_are_per_robot_until_they_outgrow_the_byte_bound():
    from warehouse.planners.gpibt import MAP_BYTES

    free = np.ones((33, 46), dtype=bool)  # POGEMA's warehouse size: its fleets keep per-robot maps
    planner = make_planner("gpibt", free, budget_ms=None)
    assert not planner.uses_shared_maps(192) and not planner.uses_shared_maps(2000)
    cells = free.size
    assert planner.uses_shared_maps(MAP_BYTES // (16 * cells) + 1)
    assert make_planner("gpibt", free, maps="shared").uses_shared_maps(1)
    assert not make_planner("gpibt", free, maps="robot").uses_shared_maps(10**6)
    with pytest.raises(ValueError, match="maps: expected one of auto, robot, shared"):
        make_planner("gpibt", free, maps="goal")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_swap_steps_are_conflict_free_4_connected_moves(seed):
    free, positions, goals = _instance(seed, 40)
    trail = _run(make_planner("gpibt", free, seed=seed, budget_ms=None, swap=True), free, positions, goals, 60)
    assert sum(a != b for a, b in zip(positions, trail[0], strict=True)) > 0


def _corridor() -> np.ndarray:
    """A corridor of 6 cells, a dead end on the left and a junction (one cell up, one down) at the right end."""
    free = np.zeros((3, 6), dtype=bool)
    free[1, :] = True
    free[0, 5] = free[2, 5] = True
    return free


def test_swap_lets_two_robots_pass_in_a_dead_end_corridor():
    free = _corridor()
    goals = [(1, 4), (1, 0)]  # robot 0 must go right past robot 1, which must reach the dead end
    reached = {}
    for swap in (False, True):
        planner = make_planner("gpibt", free, seed=0, budget_ms=None, swap=swap, long_stall=None)
        pos, done = [(1, 0), (1, 3)], None
        for t in range(30):
            pos = planner.step(pos, goals)
            if pos == goals:
                done = t + 1
                break
        reached[swap] = done
    assert reached[False] is None  # plain PIBT: robot 0 is pushed back into the dead end for good
    assert reached[True] is not None and reached[True] <= 15  # rotate through the junction, then both walk on


def test_swap_rule_kernel_pulls_the_partner_into_the_vacated_cell():
    free = _corridor().reshape(-1)
    nbrs = gpibt_kernels.neighbour_table(free, 3, 6)
    # robot 0 on cell 6+4 wants to go left, robot 1 on 6+3 wants to go right, both through each other;
    # the junction at cell 6+5 is behind robot 0, so robot 0 must retreat into it and pull robot 1 along.
    positions = np.array([10, 9], np.int64)
    goals = np.array([6, 11], np.int64)
    dist = np.full((2, 18), gpibt_kernels.UNREACHABLE)
    unit = gpibt_kernels.edge_weights(nbrs, np.zeros((18, 4)), np.zeros(18), 0.0, 0.0)
    gpibt_kernels.cost_rows(nbrs, unit, goals, np.arange(2), dist)
    nxt = gpibt_kernels.plan_step_swap(nbrs, positions, dist.copy(), np.zeros((2, 5)), np.zeros(18, np.bool_),
                                       np.array([0, 1]), True, np.zeros(2, np.bool_), goals, dist)
    assert nxt[1] == 10  # pulled into robot 0's cell
    assert nxt[0] == 11  # robot 0 stepped back onto the junction (its reversed first choice)
    plain = gpibt_kernels.plan_step(nbrs, positions, dist.copy(), np.zeros((2, 5)), np.zeros(18, np.bool_),
                                    np.array([0, 1]), True, np.zeros(2, np.bool_))
    assert plain.tolist() == [9, 8]  # without the rule robot 0 pushes robot 1 back towards the dead end
