"""PIBT (`warehouse.pibt`): collision-free steps, inheritance, waiting, humans, lifelong progress."""

import numpy as np
import pytest

from warehouse.layout import default_layout, parse_layout
from warehouse.lifelong import run_goals as run_lifelong
from warehouse.pibt import (
    STAY,
    PibtGrid,
    Priorities,
    distance_preferences,
    pibt_step,
    q_preferences,
)


def _grid(text: str) -> PibtGrid:
    return PibtGrid(parse_layout(text))


def _assert_valid(grid: PibtGrid, before: list[int], after: list[int], humans=()) -> None:
    assert len(after) == len(before)
    assert len(set(after)) == len(after), f"vertex conflict: {after}"
    for i, (a, b) in enumerate(zip(before, after, strict=True)):
        assert b in grid.candidates(a), f"robot {i} jumped from {a} to {b}"
        if b != a:
            assert b not in humans, f"robot {i} entered a human's cell {b}"
        for j in range(len(before)):
            if j != i and before[j] == b and after[j] == a:
                pytest.fail(f"robots {i} and {j} swap cells {a} <-> {b}")


@pytest.mark.parametrize("seed", range(40))
def test_no_vertex_or_swap_conflicts_on_random_instances(seed):
    rng = np.random.default_rng(seed)
    text = "\n".join("".join("#" if rng.random() < 0.2 else "." for _ in range(9)) for _ in range(7))
    text = "D" + text[1:-1] + "G"
    # clear row 0 and the last column so that the desk and the goal are connected
    rows = [list(r) for r in text.split("\n")]
    for c in range(9):
        rows[0][c] = "." if rows[0][c] == "#" else rows[0][c]
    for r in range(7):
        rows[r][8] = "." if rows[r][8] == "#" else rows[r][8]
    lay = parse_layout("\n".join("".join(r) for r in rows))
    grid = PibtGrid(lay)
    free = list(lay.free_cells)
    n = int(rng.integers(2, min(20, len(free) - 1)))
    pos = [int(c) for c in rng.choice(free, size=n, replace=False)]
    others = [c for c in free if c not in pos]
    humans = [int(c) for c in rng.choice(others, size=min(3, len(others)), replace=False)]
    for _ in range(30):
        goals = [int(c) for c in rng.choice(free, size=n)]
        if rng.random() < 0.5:
            prefs = distance_preferences(grid, pos, goals, rng)
        else:  # arbitrary preference orders: collision-freedom must not depend on them
            prefs = [list(rng.permutation(grid.candidates(c))) for c in pos]
            prefs = [[int(v) for v in p] for p in prefs]
        prio = rng.random(n).tolist()
        nxt = pibt_step(grid, pos, prefs, prio, humans)
        _assert_valid(grid, pos, nxt, humans)
        pos = nxt


def test_priority_inheritance_pushes_a_lower_priority_robot_out_of_the_way():
    # Corridor with a side cell: robot 1 (low priority) sits on robot 0's way and is idle (wants to stay).
    grid = _grid("D...G\n##.##")
    lay = grid.layout
    a, b = lay.index((0, 0)), lay.index((0, 1))
    target = lay.index((0, 4))
    prefs = [distance_preferences(grid, [a], [target])[0], [b]]  # robot 1 prefers to stay
    nxt = pibt_step(grid, [a, b], prefs, [2.0, 1.0])
    assert nxt[0] == b, "the high-priority robot advances into the cell robot 1 held"
    assert nxt[1] == lay.index((0, 2)), "robot 1 is pushed forward (it may not swap back)"


def test_backtracking_lets_the_pusher_try_its_next_cell():
    # Robot 1 is stuck in a dead end behind robot 0's preferred cell; robot 0 must take its second choice.
    grid = _grid("#D#\n...\n#G#")
    lay = grid.layout
    up, centre, left = lay.index((0, 1)), lay.index((1, 1)), lay.index((1, 0))
    # robot 1 on the desk cell (a dead end: its only neighbour is the centre, where robot 0 stands)
    nxt = pibt_step(grid, [centre, up], [[up, left], [up]], [2.0, 1.0])
    # robot 0 cannot have `up` (robot 1 cannot leave: its only way out is robot 0's cell, a swap)
    assert nxt == [left, up]


def test_a_surrounded_robot_waits():
    grid = _grid("#D#\n...\n#G#")
    lay = grid.layout
    centre = lay.index((1, 1))
    ring = [lay.index(c) for c in ((0, 1), (1, 0), (1, 2), (2, 1))]
    # every neighbour holds a robot of higher priority that wants to stay: the centre robot cannot move
    prefs = [[c] for c in ring] + [[ring[0], ring[1], ring[2], ring[3], centre]]
    nxt = pibt_step(grid, ring + [centre], prefs, [5.0, 5.0, 5.0, 5.0, 1.0])
    assert nxt == ring + [centre]


def test_humans_are_blocked_cells_this_tick():
    grid = _grid("D...G")
    lay = grid.layout
    robot, human = lay.index((0, 1)), lay.index((0, 2))
    prefs = distance_preferences(grid, [robot], [lay.index((0, 4))])
    assert prefs[0][0] == human
    # the human's cell is out; staying (3 steps to go) beats backing off (4)
    assert pibt_step(grid, [robot], prefs, [1.0], humans=[human]) == [robot]
    assert pibt_step(grid, [robot], prefs, [1.0]) == [human]
    # robot 0 pushes robot 1 toward a human: robot 1 must go the other way, or both stay
    a, b = lay.index((0, 1)), lay.index((0, 2))
    hum = lay.index((0, 3))
    nxt = pibt_step(grid, [a, b], [[b], [b]], [2.0, 1.0], humans=[hum])
    assert nxt == [a, b], "robot 1 has nowhere to go (a human ahead, robot 0 behind), so robot 0 waits"
    _assert_valid(grid, [a, b], nxt, [hum])


def test_q_preferences_order_and_masks():
    grid = _grid("...\n.D.\n..G")
    lay = grid.layout
    c = lay.index((1, 1))
    up, down, left, right = (lay.index(x) for x in ((0, 1), (2, 1), (1, 0), (1, 2)))
    q = np.array([[1.0, 4.0, 3.0, 2.0]])
    assert q_preferences(grid, [c], q) == [[down, left, right, up, c]]
    mask = np.array([[True, False, True, True]])
    assert q_preferences(grid, [c], q, mask) == [[left, right, up, c, down]]
    q5 = np.array([[1.0, 4.0, 3.0, 2.0, 3.5]])
    assert q_preferences(grid, [c], q5) == [[down, c, left, right, up]]
    assert q_preferences(grid, [c], lambda i: [0.0, np.nan, 1.0, 0.0]) == [[left, up, right, down, c]]
    # moves into shelves or off the grid are never candidates
    corner = lay.index((0, 0))
    assert sorted(q_preferences(grid, [corner], np.ones((1, 4)))[0]) == sorted([corner, lay.index((0, 1)),
                                                                               lay.index((1, 0))])
    with pytest.raises(ValueError, match="4 or 5 values"):
        q_preferences(grid, [c], np.ones((1, 3)))
    assert STAY == 4


def test_q_preferences_break_equal_values_by_distance_to_the_goal():
    grid = _grid("...\n.D.\n..G")
    lay = grid.layout
    c = lay.index((1, 1))
    up, down, left, right = (lay.index(x) for x in ((0, 1), (2, 1), (1, 0), (1, 2)))
    goal = lay.index((2, 2))
    q = np.array([[0.0, 0.0, 0.0, 0.0]])
    # down and right are one step from (2, 2), up and left three: the nearer go first, action order within.
    assert q_preferences(grid, [c], q, goals=[goal]) == [[down, right, up, left, c]]
    # a higher value still wins over distance
    assert q_preferences(grid, [c], np.array([[0.0, 0.0, 1.0, 0.0]]), goals=[goal]) == [[left, down, right, up, c]]
    with pytest.raises(ValueError, match="goals: need one per robot"):
        q_preferences(grid, [c], q, goals=[])


def test_q_planner_follows_the_values_when_free_and_stays_safe_when_not():
    grid = _grid(".....\n..D..\n....G")
    lay = grid.layout
    a, b = lay.index((1, 1)), lay.index((1, 2))
    # both want to move right: robot 1 (higher priority) goes first, robot 0 follows into its cell
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    nxt = pibt_step(grid, [a, b], q_preferences(grid, [a, b], q), [1.0, 2.0])
    assert nxt == [b, lay.index((1, 3))]
    # head-on: each wants the other's cell; no swap happens
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]])
    nxt = pibt_step(grid, [a, b], q_preferences(grid, [a, b], q), [1.0, 2.0])
    _assert_valid(grid, [a, b], nxt)
    assert not (nxt[0] == b and nxt[1] == a)


def test_bad_input_is_named():
    grid = _grid("D.G\n.#.")
    lay = grid.layout
    with pytest.raises(ValueError, match=r"positions\[0\]: cell 4 is not a floor cell"):
        pibt_step(grid, [lay.index((1, 1))], [[]], [1.0])
    with pytest.raises(ValueError, match=r"positions\[1\]: cell 0 already holds robot 0"):
        pibt_step(_grid("D..G"), [0, 0], [[], []], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"preferences\[0\]: cell 3"):
        pibt_step(_grid("D..G"), [0], [[3]], [1.0])
    with pytest.raises(ValueError, match="one entry per robot"):
        pibt_step(_grid("D..G"), [0], [[], []], [1.0])


def test_priorities_rise_while_waiting_and_reset_on_a_goal():
    p = Priorities(3)
    assert p.values()[0] > p.values()[1] > p.values()[2]
    p.update([False, False, True])
    p.update([False, True, False])
    assert p.waiting == [2, 0, 1]
    assert p.values()[0] > p.values()[2] > p.values()[1]
    s = Priorities.shuffled(4, np.random.default_rng(0))
    assert len(set(s.values())) == 4


def _biconnected_map() -> PibtGrid:
    # Open floor with pillar shelves: every pair of adjacent floor cells lies on a cycle.
    return _grid("D......\n.#.#.#.\n.......\n.#.#.#.\n......G")


@pytest.mark.parametrize("seed", range(20))
def test_highest_priority_robot_always_gets_closer_on_a_biconnected_map(seed):
    # The core of PIBT's reachability theorem: with distance preferences, the top robot advances every tick.
    grid = _biconnected_map()
    free = list(grid.layout.free_cells)
    rng = np.random.default_rng(seed)
    n = 12
    pos = [int(c) for c in rng.choice(free, size=n, replace=False)]
    goals = [int(c) for c in rng.choice(free, size=n)]
    prio = rng.random(n).tolist()
    top = int(np.argmax(prio))
    if pos[top] == goals[top]:
        goals[top] = next(c for c in free if c != pos[top])
    nxt = pibt_step(grid, pos, distance_preferences(grid, pos, goals), prio)
    dist = grid.distances(goals[top])
    assert dist[nxt[top]] == dist[pos[top]] - 1


def test_lifelong_every_robot_keeps_reaching_goals_on_a_biconnected_map():
    grid = _biconnected_map()
    free = list(grid.layout.free_cells)
    rng = np.random.default_rng(3)
    starts = [int(c) for c in rng.choice(free, size=8, replace=False)]

    def next_goal(robot: int, cell: int) -> int:
        while True:
            g = int(free[int(rng.integers(len(free)))])
            if g != cell:
                return g

    res = run_lifelong(grid, starts, next_goal, ticks=600)
    assert min(res.reached) >= 10, res.reached
    assert max(res.max_wait) < 150, res.max_wait


def test_lifelong_default_layout_with_still_humans():
    lay = default_layout()
    grid = PibtGrid(lay)
    desks = [lay.index(d) for d in lay.desks]
    goals = [lay.index(g) for g in lay.goals]
    starts = [lay.index(s) for s in lay.robot_starts]
    humans = [lay.index(h) for h in lay.human_starts]
    rng = np.random.default_rng(0)
    on_goal_leg = [False] * len(starts)

    def next_goal(robot: int, cell: int) -> int:
        on_goal_leg[robot] = not on_goal_leg[robot]
        return goals[int(rng.integers(len(goals)))] if on_goal_leg[robot] else desks[robot % len(desks)]

    res = run_lifelong(grid, starts, next_goal, ticks=400, humans=humans)
    assert min(res.reached) >= 8, res.reached


def test_dead_end_corridor_can_livelock_as_documented():
    # Two robots that must pass each other in a 1-wide corridor with no side cell: they cannot.
    grid = _grid("D....G")
    lay = grid.layout
    a, b = lay.index((0, 1)), lay.index((0, 4))
    targets = {0: lay.index((0, 5)), 1: lay.index((0, 0))}
    res = run_lifelong(grid, [a, b], lambda i, c: targets[i], ticks=50)
    assert res.reached == [0, 0]


def test_robots_in_a_dead_end_pocket_deadlock_as_documented():
    # Robot 1 stands at the closed end of a pocket and must leave; robots 0 and 2 are in the pocket heading in.
    grid = _grid("D...\n##.#\n##.#\n##G#")
    lay = grid.layout
    goal, desk = lay.index((3, 2)), lay.index((0, 0))
    starts = [lay.index((1, 2)), goal, lay.index((2, 2))]
    res = run_lifelong(grid, starts, lambda i, c: desk if i == 1 else goal, ticks=50)
    assert res.reached == [0, 0, 0]
    assert res.max_wait == [50, 50, 50]


def test_a_discounted_wait_ranks_staying_between_closer_and_farther_moves():
    """4-column rows with wait_discount: staying is worth gamma x the best allowed Q-value, so it ranks after a
    move as good as the best and before one a discount step or more worse; without it staying comes last."""
    lay = parse_layout("....D\n.....\n..R..\n.....\n....G")
    grid = PibtGrid(lay)
    c = lay.index((2, 2))
    up, down, left, right = (grid.nbrs[c][a] for a in range(4))
    g = 0.95
    row = np.array([[1.0, g * g, g * g * g, g - 0.01]])  # up best; right just under gamma x best
    assert q_preferences(grid, [c], row, wait_discount=g) == [[up, c, right, down, left]]
    assert q_preferences(grid, [c], row) == [[up, right, down, left, c]]


def test_near_ties_go_to_the_move_nearest_the_goal():
    """With near_tie, a move within that fraction of the best Q-value counts as equal to it; equal values go by
    distance to the goal. A move below the fraction keeps its place by Q-value."""
    lay = parse_layout("....D\n.....\n..R..\n.....\n....G")
    grid = PibtGrid(lay)
    c = lay.index((2, 2))
    goal = lay.index((4, 4))
    up, down, left, right = (grid.nbrs[c][a] for a in range(4))
    row = np.array([[1.0, 0.95, 0.5, 0.2]])  # up best, but down (closer to the goal) is within 0.9 of it
    assert q_preferences(grid, [c], row, goals=[goal]) == [[up, down, left, right, c]]
    assert q_preferences(grid, [c], row, goals=[goal], near_tie=0.9) == [[down, up, left, right, c]]
    far = np.array([[1.0, 0.85, 0.5, 0.2]])  # down below 0.9 x best: the Q-order stands
    assert q_preferences(grid, [c], far, goals=[goal], near_tie=0.9) == [[up, down, left, right, c]]
    # a row with no positive value has nothing to be near: only exact ties go by distance
    neg = np.array([[-1.0, -1.05, -2.0, -3.0]])
    assert q_preferences(grid, [c], neg, goals=[goal], near_tie=0.9) == [[up, down, left, right, c]]


def test_costs_charge_the_extra_of_entered_cells_and_equal_distances_without_any():
    """`PibtGrid.costs`: Dijkstra with entering cell c costing 1 + extra[c]; a charged cell makes the route go round."""
    grid = _grid("D..G\n.##.\n....")
    lay = grid.layout
    goal = lay.index((0, 3))
    zero = np.zeros(lay.n_cells, np.int64)
    assert grid.costs([goal], zero)[0].tolist() == grid.distances(goal)
    extra = zero.copy()
    extra[lay.index((0, 2))] = 10  # the short route's cell
    costs = grid.costs([goal, lay.index((0, 0))], extra)
    desk = lay.index((0, 0))
    assert costs[0][desk] == 7  # round the bottom: 7 steps, cheaper than 3 steps + 10
    assert costs[0][lay.index((0, 1))] == 8  # next to the charged cell: back to the desk and round
    assert costs[0][lay.index((1, 1))] == -1  # a shelf
    assert costs[1][goal] == 7 and costs[1][lay.index((0, 2))] == 2  # charged only when entered
    with pytest.raises(ValueError, match="extra"):
        grid.costs([goal], -zero - 1)
    costs = costs[0]
    prefs = distance_preferences(grid, [desk], [goal], distances=[costs])
    assert prefs[0][0] == lay.index((1, 0))  # the first choice is the way round, not the shortest step


def _dijkstra(grid, goal, extra):
    import heapq

    dist = {goal: 0}
    heap = [(0, goal)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for _, v in grid.moves(u):
            nd = d + 1 + int(extra[u])
            if nd < dist.get(v, 1 << 60):
                dist[v] = nd
                heapq.heappush(heap, (nd, v))
    return [dist.get(c, -1) for c in range(grid.layout.n_cells)]


@pytest.mark.parametrize("seed", range(20))
def test_cost_preferences_stay_collision_free_on_random_instances(seed):
    """Preferences from `PibtGrid.costs` with random charged cells: still no vertex or swap conflict."""
    rng = np.random.default_rng(100 + seed)
    rows = [["#" if rng.random() < 0.2 else "." for _ in range(9)] for _ in range(7)]
    rows[0] = ["." for _ in range(9)]
    for r in rows:
        r[8] = "."
    rows[0][0], rows[6][8] = "D", "G"
    lay = parse_layout("\n".join("".join(r) for r in rows))
    grid = PibtGrid(lay)
    free = list(lay.free_cells)
    n = int(rng.integers(2, min(20, len(free) - 1)))
    pos = [int(c) for c in rng.choice(free, size=n, replace=False)]
    humans = [int(c) for c in rng.choice([c for c in free if c not in pos], size=3, replace=False)]
    for _ in range(30):
        goals = [int(c) for c in rng.choice(free, size=n)]
        extra = np.zeros(lay.n_cells, np.int64)
        extra[rng.choice(free, size=5)] = rng.integers(1, 20, size=5)
        rows = grid.costs(goals, extra)
        costs = [rows[k] for k in range(n)]
        for k in range(2):  # the bucket queue agrees with a plain Dijkstra
            assert rows[k].tolist() == _dijkstra(grid, goals[k], extra)
        prefs = distance_preferences(grid, pos, goals, rng, distances=costs)
        nxt = pibt_step(grid, pos, prefs, rng.random(n).tolist(), humans)
        _assert_valid(grid, pos, nxt, humans)
        pos = nxt
