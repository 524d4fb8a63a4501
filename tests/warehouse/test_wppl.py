"""The ``wppl`` planner (windowed PIBT with LNS repair): the planner protocol's conflict rules, conflict-free
windowed solutions, the corridor case, plan reuse, space-time A*, LNS never raising the cost, determinism by
iteration count, and its option checks."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse import gpibt_kernels, wppl_kernels
from warehouse.planners import PLANNERS, make_planner


def _instance(seed: int, n: int, shape: tuple[int, int] = (12, 15)) -> tuple[np.ndarray, list, list]:
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > 0.2
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free)]
    picks = rng.choice(len(cells), 2 * n, replace=False)
    return free, [cells[i] for i in picks[:n]], [cells[i] for i in picks[n:]]


def _run(planner, free, positions, goals, ticks, blocked=None):
    """`ticks` steps, each checked against the protocol (and the planner's whole windowed solution checked too);
    a robot on its goal gets the next robot's cell as its new goal."""
    trail = []
    for _ in range(ticks):
        nxt = planner.step(positions, goals, blocked)
        assert len(nxt) == len(positions) and len(set(nxt)) == len(nxt)  # no vertex conflict
        for i, (a, b) in enumerate(zip(positions, nxt, strict=True)):
            assert abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 and free[b]  # a stay or a 4-neighbour on the floor
            assert blocked is None or b == a or b not in blocked
            j = positions.index(b) if b in positions else -1
            assert j < 0 or j == i or nxt[j] != a  # no swap conflict
        assert wppl_kernels.conflicts(planner.nbrs, planner.plan) == 0  # the whole window, not just its first step
        assert [planner.layout.cell(c) for c in planner.plan[:, 1]] == nxt
        trail.append(nxt)
        positions = nxt
        goals = [g if g != p else positions[(k + 1) % len(positions)]
                 for k, (g, p) in enumerate(zip(goals, positions, strict=True))]
    return trail


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_steps_and_windows_are_conflict_free_4_connected_moves(seed):
    free, positions, goals = _instance(seed, 30)
    planner = make_planner("wppl", free, seed=seed, budget_ms=None, iters=15, window=6)
    trail = _run(planner, free, positions, goals, 25)
    assert sum(a != b for a, b in zip(positions, trail[0], strict=True)) > 0
    assert planner.stats[1] > 0  # some LNS iterations were accepted


def test_blocked_cells_are_never_entered():
    free, positions, goals = _instance(4, 20)
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free) if tuple(int(x) for x in c) not in positions]
    _run(make_planner("wppl", free, seed=4, budget_ms=None, iters=10), free, positions, goals, 15, blocked=cells[:6])


def test_with_a_time_budget_steps_stay_conflict_free():
    free, positions, goals = _instance(6, 30)
    _run(make_planner("wppl", free, seed=6, budget_ms=5.0), free, positions, goals, 10)


def test_by_iteration_count_a_seed_gives_one_run():
    free, positions, goals = _instance(5, 40)
    runs = [_run(make_planner("wppl", free, seed=9, budget_ms=None, iters=10), free, positions, goals, 20)
            for _ in range(2)]
    assert runs[0] == runs[1]
    other = _run(make_planner("wppl", free, seed=10, budget_ms=None, iters=10), free, positions, goals, 20)
    assert other != runs[0]


def test_one_tick_window_without_search_is_gpibt_with_the_swap_rule():
    free, positions, goals = _instance(7, 30)
    ours = _run(make_planner("wppl", free, seed=3, budget_ms=None, window=1, iters=0, reuse=False, sparse=None),
                free, positions, goals, 25)
    theirs = []
    gpibt = make_planner("gpibt", free, seed=3, budget_ms=None, swap=True)
    pos, goal = positions, goals
    for _ in range(25):
        pos = gpibt.step(pos, goal)
        theirs.append(pos)
        goal = [g if g != p else pos[(k + 1) % len(pos)] for k, (g, p) in enumerate(zip(goal, pos, strict=True))]
    assert ours == theirs


def test_lns_passes_two_robots_head_on_in_a_corridor_through_its_one_side_cell():
    free = np.zeros((2, 7), bool)
    free[1, :] = True
    free[0, 2] = True  # a corridor with one side cell, off its middle
    goals = [(1, 6), (1, 0)]  # the robots start at each other's goal
    reached = {}
    for iters in (0, 20):
        for seed in range(5):
            planner = make_planner("wppl", free, seed=seed, budget_ms=None, swap=False, long_stall=None,
                                   iters=iters, reuse=False)
            pos, done = [(1, 0), (1, 6)], None
            for t in range(40):
                pos = planner.step(pos, goals)
                if pos == goals:
                    done = t + 1
                    break
            reached[iters, seed] = done
    assert None in [reached[0, seed] for seed in range(5)]  # the rollout alone (plain PIBT) jams on some seeds
    # space-time A* sends one robot into the side cell while the other passes: 6 steps plus 3 of waiting
    assert [reached[20, seed] for seed in range(5)] == [9] * 5


def _nbrs(free: np.ndarray) -> np.ndarray:
    return gpibt_kernels.neighbour_table(free.reshape(-1), free.shape[0], free.shape[1])


def _rows(nbrs: np.ndarray, goals: list[int]) -> np.ndarray:
    table = np.zeros((len(goals), nbrs.shape[0]))
    unit = gpibt_kernels.edge_weights(nbrs, np.zeros((nbrs.shape[0], 4)), np.zeros(nbrs.shape[0]), 0.0, 0.0)
    gpibt_kernels.cost_rows(nbrs, unit, np.array(goals, np.int64), np.arange(len(goals)), table)
    return table


def _astar(nbrs, res, robot, start, goal, row, window):
    size = (window + 1) * nbrs.shape[0]
    out = np.full(window + 1, -1, np.int64)
    found = wppl_kernels.st_astar(nbrs, res, robot, start, goal, row, np.zeros(nbrs.shape[0], np.bool_), window,
                                  out, np.zeros(size, np.int64), np.empty(size, np.int64), 1, np.empty(size + 1),
                                  np.empty(size + 1, np.int64))
    return found, out


def test_space_time_astar_waits_for_a_crossing_robot_and_stops_at_its_goal():
    free = np.ones((1, 5), bool)
    nbrs = _nbrs(free)
    window = 6
    res = np.full((window + 1, 5), -1, np.int64)
    other = np.array([4, 4, 3, 3, 3, 3, 3], np.int64)  # robot 1 comes to cell 3 and stays there
    wppl_kernels.reserve(res, other, 1)
    row = _rows(nbrs, [2])[0]
    found, path = _astar(nbrs, res, 0, 0, 2, row, window)
    assert found and path.tolist() == [0, 1, 2, 2, 2, 2, 2]
    assert wppl_kernels.path_cost(path, 2, row, window) == 2.0
    row = _rows(nbrs, [4])[0]  # robot 1 holds cell 3 for good: the goal beyond it cannot be reached in the window
    found, path = _astar(nbrs, res, 0, 0, 4, row, window)
    assert found and path[-1] == 2 and wppl_kernels.path_cost(path, 4, row, window) == window + 2.0
    paths = np.stack([path, other])
    assert wppl_kernels.conflicts(nbrs, paths) == 0


def test_space_time_astar_reports_a_boxed_in_robot():
    free = np.ones((1, 3), bool)
    nbrs = _nbrs(free)
    res = np.full((3, 3), -1, np.int64)
    wppl_kernels.reserve(res, np.array([0, 1, 1], np.int64), 1)  # robot 1 walks into the middle and stays
    wppl_kernels.reserve(res, np.array([2, 2, 2], np.int64), 2)
    found, path = _astar(nbrs, res, 0, 1, 2, _rows(nbrs, [2])[0], 2)
    assert not found and path.tolist() == [-1, -1, -1]


def test_plan_reuse_shifts_the_solution_and_replans_a_robot_with_a_new_goal():
    free = np.ones((4, 4), bool)
    nbrs = _nbrs(free)
    window = 3
    prev = np.array([[0, 1, 2, 3], [12, 8, 4, 0], [15, 15, 15, 15]], np.int64)
    assert wppl_kernels.conflicts(nbrs, prev) == 0
    pos = prev[:, 1].copy()
    goals = np.array([3, 0, 5], np.int64)  # robot 2 has a new goal
    table = _rows(nbrs, goals.tolist())
    paths = np.empty_like(prev)
    res = np.empty((window + 1, 16), np.int64)
    ok = wppl_kernels.reuse_plan(nbrs, prev, pos, goals, np.array([False, False, True]), np.arange(3), table,
                                 table, np.zeros((3, 5)), np.zeros(16, np.bool_), True, True, window, paths, res)
    assert ok
    assert paths[0].tolist() == [1, 2, 3, 3] and paths[1].tolist() == [8, 4, 0, 0]  # at their goals: they stay
    # robot 2 walks 3 of the 4 steps to its goal: the window plus the one step left
    assert paths[2, 0] == 15 and wppl_kernels.path_cost(paths[2], 5, table[2], window) == 4.0
    assert wppl_kernels.conflicts(nbrs, paths) == 0
    # a robot that is not where the previous solution put it: no reuse
    moved = pos.copy()
    moved[0] = 5
    assert not wppl_kernels.reuse_plan(nbrs, prev, moved, goals, np.zeros(3, np.bool_), np.arange(3), table,
                                       table, np.zeros((3, 5)), np.zeros(16, np.bool_), True, True, window, paths,
                                       res)


def test_the_planner_reuses_its_plan_between_ticks():
    free, positions, goals = _instance(8, 25)
    planner = make_planner("wppl", free, seed=8, budget_ms=None, iters=10)
    _run(planner, free, positions, goals, 15)
    assert planner.reused > 0
    off = make_planner("wppl", free, seed=8, budget_ms=None, iters=10, reuse=False)
    _run(off, free, positions, goals, 15)
    assert off.reused == 0


@pytest.mark.parametrize("seed", [0, 1])
def test_lns_never_raises_the_cost_and_keeps_the_solution_conflict_free(seed):
    free, positions, goals = _instance(seed, 35)
    planner = make_planner("wppl", free, seed=seed, budget_ms=None, iters=0, reuse=False, window=6)
    planner.step(positions, goals)  # builds the maps
    layout = planner.layout
    pos = np.array([r * layout.width + c for r, c in positions], np.int64)
    goal = np.array([r * layout.width + c for r, c in goals], np.int64)
    paths = planner.plan.copy()
    res = np.empty((7, layout.n_cells), np.int64)
    wppl_kernels.fill_reservations(paths, res)
    before = wppl_kernels.solution_cost(paths, goal, planner.table, 6)
    stats = np.zeros(4)
    wppl_kernels.lns(planner.nbrs, planner.degree, planner.junctions, goal, planner.table, planner.dist,
                     np.zeros(layout.n_cells, np.bool_), 6, 6, 60, seed, paths, res, np.ones(3), np.zeros(35, np.bool_),
                     stats)
    after = wppl_kernels.solution_cost(paths, goal, planner.table, 6)
    assert after <= before and stats[0] == 60 and stats[1] > 0
    assert np.isclose(before - after, stats[3])
    assert wppl_kernels.conflicts(planner.nbrs, paths) == 0
    assert (paths[:, 0] == pos).all()
    check = np.empty_like(res)
    wppl_kernels.fill_reservations(paths, check)
    assert (check == res).all()  # the reservation table kept in step with the paths


def test_it_is_registered_without_a_policy():
    assert "wppl" in PLANNERS and not PLANNERS["wppl"].needs_policy
    assert {"window", "neighbourhood", "iters", "reuse", "budget_ms", "swap"} <= set(PLANNERS["wppl"].options())
    docs = PLANNERS["wppl"].option_docs()
    assert all(docs.get(name) for name in PLANNERS["wppl"].options())  # every option documented


@pytest.mark.parametrize(("option", "value"), [("window", 0), ("window", 2.5), ("neighbourhood", 1), ("iters", -1),
                                               ("iters", True), ("reuse", "yes"), ("budget_ms", 0), ("decay", 1.0)])
def test_bad_options_are_named(option, value):
    free = np.ones((4, 4), bool)
    with pytest.raises(ValueError, match=f"^{option}: "):
        make_planner("wppl", free, **{option: value})
