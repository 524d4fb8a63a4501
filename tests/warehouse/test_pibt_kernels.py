"""Compiled PIBT (`warehouse.pibt_kernels`) against the pure-Python one (`warehouse.pibt`).

Every case runs the Python function and the compiled one on the same inputs, with generators in
the same state, and asserts the same next cells, the same preference lists, the same priority
updates and the same generator state afterwards (the same number of draws).
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pytest

from warehouse import pibt
from warehouse import pibt_kernels as pk
from warehouse.fleet import FleetSim, QueuedTask
from warehouse.layout import Layout, default_layout, parse_layout, with_robot_starts


def _layout(free: np.ndarray) -> Layout:
    h, w = free.shape
    text = "\n".join("".join("." if free[r, c] else "#" for c in range(w)) for r in range(h))
    shelves = frozenset((r, c) for r in range(h) for c in range(w) if not free[r, c])
    return Layout(text=text, height=h, width=w, shelves=shelves, desks=(), goals=(), robot_starts=(), human_starts=())


def _random_grid(rng: np.random.Generator, h: int, w: int, density: float) -> pibt.PibtGrid:
    return pibt.PibtGrid(_layout(rng.random((h, w)) >= density))


def _twin(rng: np.random.Generator) -> np.random.Generator:
    """A generator in the same state as `rng` (its draws from now on are the same)."""
    other = np.random.default_rng()
    other.bit_generator.state = rng.bit_generator.state
    return other


def _same(python, compiled, rng_py, rng_c):
    assert compiled == python
    if rng_py is not None:
        assert rng_c.bit_generator.state == rng_py.bit_generator.state, "a different number of draws"


def _case(seed: int):
    """A random grid (small or medium, sparse or dense shelves), robots, goals, humans."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(3, 30)), int(rng.integers(3, 40))
    grid = _random_grid(rng, h, w, float(rng.choice([0.0, 0.1, 0.25, 0.4])))
    free = [i for i, b in enumerate(grid.blocked) if not b]
    if len(free) < 3:
        return None
    n = int(rng.integers(2, min(200, len(free) - 1) + 1))
    cells = rng.permutation(free)
    pos = [int(c) for c in cells[:n]]
    humans = [int(c) for c in cells[n:n + int(rng.integers(0, 4))]]
    goals = [int(c) for c in rng.choice(free, size=n)]
    return rng, grid, free, pos, humans, goals


@pytest.mark.parametrize("seed", range(60))
def test_the_same_preferences_and_moves_on_random_grids(seed):
    case = _case(seed)
    if case is None:
        pytest.skip("grid with fewer than 3 floor cells")
    rng, grid, free, pos, humans, goals = case
    n = len(pos)
    compared = 0
    for tick in range(6):
        # distance preferences: action-order ties, random ties, route costs with extra charges
        r_py = rng if tick % 2 else None
        r_c = None if r_py is None else _twin(r_py)
        prefs = pibt.distance_preferences(grid, pos, goals, r_py)
        _same(prefs, pk.distance_preferences(grid, pos, goals, r_c), r_py, r_c)
        extra = rng.integers(0, 3, len(grid.blocked))
        costs = grid.costs(sorted(set(goals)), extra)
        dists = [costs[sorted(set(goals)).index(g)] for g in goals]
        r_c = _twin(rng)
        by_cost = pibt.distance_preferences(grid, pos, goals, rng, dists)
        _same(by_cost, pk.distance_preferences(grid, pos, goals, r_c, dists), rng, r_c)
        halves = [[c / 2 if c >= 0 else -1.0 for c in row.tolist()] for row in dists]  # fractional costs, as lists
        assert pk.distance_preferences(grid, pos, goals, None, halves) == pibt.distance_preferences(
            grid, pos, goals, None, halves)
        # arbitrary orders: partial lists, repeats
        arbitrary = []
        for c in pos:
            cand = grid.candidates(c)
            k = int(rng.integers(0, len(cand) + 2))
            arbitrary.append([int(v) for v in rng.choice(cand, size=k)])
        # priorities: distinct, or many ties (small integers)
        prio = rng.random(n).tolist() if tick % 3 else rng.integers(0, 3, n).astype(float).tolist()
        for p in (prefs, by_cost, arbitrary):
            for hum in ((), humans):
                _same(pibt.pibt_step(grid, pos, p, prio, hum), pk.pibt_step(grid, pos, p, prio, hum), None, None)
                compared += 1
        pos = pibt.pibt_step(grid, pos, prefs, prio, humans)
    assert compared == 36


@pytest.mark.parametrize("seed", range(40))
def test_the_same_q_value_preferences_with_every_option(seed):
    case = _case(1000 + seed)
    if case is None:
        pytest.skip("grid with fewer than 3 floor cells")
    rng, grid, free, pos, humans, goals = case
    n = len(pos)
    for cols in (4, 5):
        q = rng.normal(size=(n, cols))
        q[rng.random((n, cols)) < 0.15] = np.nan
        q[rng.random((n, cols)) < 0.2] = 0.0  # ties
        q[rng.random(n) < 0.1] = 1.0  # whole rows equal
        masks = rng.random((n, cols)) < 0.8
        extra = rng.integers(0, 4, len(grid.blocked))
        targets = sorted(set(goals))
        rows = grid.costs(targets, extra)
        dists = [rows[targets.index(g)] for g in goals]
        for options in (
            {},
            {"masks": masks},
            {"masks": masks.tolist(), "goals": goals},
            {"goals": goals, "near_tie": 0.9},
            {"masks": masks, "goals": goals, "wait_discount": 0.95, "near_tie": 0.81},
            {"goals": goals, "wait_discount": 0.9, "distances": dists},
            {"masks": masks, "goals": goals, "near_tie": 0.5, "distances": dists},
        ):
            for use_rng in (False, True):
                r_py = _twin(rng) if use_rng else None
                r_c = _twin(rng) if use_rng else None
                expected = pibt.q_preferences(grid, pos, q, rng=r_py, **options)
                got = pk.q_preferences(grid, pos, q, rng=r_c, **options)
                _same(expected, got, r_py, r_c)
        # rows given by a function, as the callable form of `QSource`
        expected = pibt.q_preferences(grid, pos, lambda i, q=q: q[i].tolist(), goals=goals)
        assert pk.q_preferences(grid, pos, lambda i, q=q: q[i].tolist(), goals=goals) == expected
        prio = rng.random(n).tolist()
        assert pk.pibt_step(grid, pos, expected, prio, humans) == pibt.pibt_step(grid, pos, expected, prio, humans)


@pytest.mark.parametrize("seed", range(12))
def test_the_same_lifelong_runs_and_priority_updates(seed):
    case = _case(2000 + seed)
    if case is None:
        pytest.skip("grid with fewer than 3 floor cells")
    rng, grid, free, pos, humans, goals = case
    n = len(pos)
    kernels = pk.PibtKernels.for_grid(grid)
    prio = pibt.Priorities(n)
    waiting = np.zeros(n, np.int64)
    tie = np.array(prio.tie)
    r_c = _twin(rng)
    cur = np.array(pos, np.int64)
    for _ in range(40):
        prefs = pibt.distance_preferences(grid, pos, goals, rng)
        pos = pibt.pibt_step(grid, pos, prefs, prio.values(), humans)
        prio.update([p == g for p, g in zip(pos, goals, strict=True)])
        cur, waiting = kernels.step(cur, np.array(goals, np.int64), waiting, tie, r_c, humans)
        assert cur.tolist() == pos
        assert waiting.tolist() == prio.waiting
        assert r_c.bit_generator.state == rng.bit_generator.state
        goals = [int(rng.choice(free)) if p == g else g for p, g in zip(pos, goals, strict=True)]
        r_c = _twin(rng)

    def next_goal(i: int, cell: int, free=free) -> int:
        return free[(cell * 7 + i * 13 + 5) % len(free)]

    starts = list(pos)
    expected = _python_lifelong(grid, starts, next_goal, 60, np.random.default_rng(seed), humans)
    got = kernel_lifelong(grid, starts, next_goal, 60, np.random.default_rng(seed), humans)
    assert got == expected
    assert sum(expected.reached) > 0


def test_a_full_floor_and_the_builtin_layouts():
    # every floor cell holds a robot: only rotations are possible
    grid = pibt.PibtGrid(_layout(np.ones((4, 5), bool)))
    pos = list(range(20))
    goals = [(c + 7) % 20 for c in pos]
    prefs = pibt.distance_preferences(grid, pos, goals)
    for prio in ([1.0] * 20, [float(i % 4) for i in range(20)]):
        assert pk.pibt_step(grid, pos, prefs, prio) == pibt.pibt_step(grid, pos, prefs, prio)
    for name in ("pockets_21", "aisles_31", "big_64"):
        from importlib import resources

        lay = parse_layout(resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text())
        grid = pibt.PibtGrid(lay)
        free = list(lay.free_cells)
        starts = free[:: max(1, len(free) // 150)][:150]

        def next_goal(i: int, cell: int, free=free) -> int:
            return free[(cell * 31 + i) % len(free)]

        expected = _python_lifelong(grid, starts, next_goal, 40, np.random.default_rng(1))
        assert kernel_lifelong(grid, starts, next_goal, 40, np.random.default_rng(1)) == expected


def _python_lifelong(grid, starts, next_goal, ticks, rng=None, humans=()):
    """The reference of `pk.run_lifelong`: the same loop on the pure-Python functions of `warehouse.pibt`."""
    pos = list(starts)
    goals = [next_goal(i, c) for i, c in enumerate(pos)]
    prio = pibt.Priorities(len(pos))
    reached, since, max_wait = [0] * len(pos), [0] * len(pos), [0] * len(pos)
    for _ in range(ticks):
        prefs = pibt.distance_preferences(grid, pos, goals, rng)
        pos = pibt.pibt_step(grid, pos, prefs, prio.values(), humans)
        arrived = [p == g for p, g in zip(pos, goals, strict=True)]
        for i, hit in enumerate(arrived):
            since[i] += 1
            max_wait[i] = max(max_wait[i], since[i])
            if hit:
                reached[i] += 1
                since[i] = 0
                goals[i] = next_goal(i, pos[i])
        prio.update(arrived)
    return KernelRun(reached=reached, ticks=ticks, max_wait=max_wait)


def _shadow(monkeypatch):
    """Run the compiled functions beside the Python ones that a fleet on the Python reference
    (``compiled_pibt=False``) calls, on the same inputs and generator state, and record how many calls agreed."""
    calls = {"pibt_step": 0, "distance_preferences": 0, "q_preferences": 0}

    def twin_call(name):
        py, compiled = getattr(pibt, name), getattr(pk, name)

        def both(*args, **kwargs):
            r_py = kwargs.get("rng", args[3] if name == "distance_preferences" and len(args) > 3 else None)
            r_c = None if r_py is None else _twin(r_py)
            expected = py(*args, **kwargs)
            c_args = list(args)
            if r_c is not None:
                if "rng" in kwargs:
                    kwargs = {**kwargs, "rng": r_c}
                else:
                    c_args[3] = r_c
            _same(expected, compiled(*c_args, **kwargs), r_py, r_c)
            calls[name] += 1
            return expected

        return both

    for name in calls:
        monkeypatch.setattr(pibt, name, twin_call(name))
    return calls


def _drive(sim: FleetSim, ticks: int, n_tasks: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    lay = sim.layout
    pending = [QueuedTask(i, int(rng.integers(len(lay.desks))), int(rng.integers(len(lay.goals))), 0, 3)
               for i in range(n_tasks)]
    for _ in range(ticks):
        changes = sim.tick(pending[: sim.idle_robots()])
        assigned = {c.task_id for c in changes if c.status == "assigned"}
        pending = [p for p in pending if p.id not in assigned]


def test_a_lifelong_fleet_under_plain_pibt_step_by_step(monkeypatch):
    calls = _shadow(monkeypatch)
    lay = with_robot_starts(parse_layout(_builtin("big_64")), 40)
    sim = FleetSim.new(lay, None, 40, len(lay.human_starts), seed=4, planner="pibt", compiled_pibt=False)
    _drive(sim, 300, 400, seed=4)
    assert calls["pibt_step"] == 300 and calls["distance_preferences"] == 300
    jam = FleetSim.new(default_layout(), None, 3, 2, seed=2, planner="pibt", jam_cost=3, compiled_pibt=False)
    _drive(jam, 200, 80, seed=2)
    assert calls["pibt_step"] == 500


def test_a_fleet_under_the_q_table_planner_step_by_step(monkeypatch):
    from curricula.train import train_policy
    from warehouse.policy import load_policy_bytes

    trained, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=0)
    policy = load_policy_bytes(trained.to_bytes())
    calls = _shadow(monkeypatch)
    sim = FleetSim.new(default_layout(), policy, 3, 2, seed=3, planner="qtable", compiled_pibt=False)
    _drive(sim, 300, 80, seed=3)
    assert calls["pibt_step"] == 300 and calls["q_preferences"] > 0


def _builtin(name: str) -> str:
    from importlib import resources

    return resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text()


def test_the_distance_cache_stays_bounded_and_exact():
    lay = parse_layout(_builtin("big_64"))
    grid = pibt.PibtGrid(lay)
    kernels = pk.PibtKernels(grid, max_tables=8)
    free = np.array(lay.free_cells)
    rng = np.random.default_rng(0)
    for _ in range(30):
        goals = rng.choice(free, size=5)
        pos = rng.choice(free, size=5, replace=False)
        order, count = kernels.distance_order(pos, goals)
        expected = pibt.distance_preferences(grid, pos.tolist(), goals.tolist())
        assert [o[:c] for o, c in zip(order.tolist(), count.tolist(), strict=True)] == expected
        assert kernels.table.shape[0] <= 8
    # one call needing more distinct goals than the bound grows the cache to fit that call
    goals = free[:20]
    order, _ = kernels.distance_order(free[20:40], goals)
    assert kernels.table.shape[0] >= 20
    for g in (int(free[0]), int(free[-1])):
        assert kernels.distances(g).tolist() == lay.distances_to(g).tolist()
    with pytest.raises(ValueError, match="max_tables: need at least 1"):
        pk.PibtKernels(grid, max_tables=0)


def test_bad_input_gets_the_same_errors():
    grid = pibt.PibtGrid(default_layout())
    lay = grid.layout
    free = list(lay.free_cells)
    shelf = next(iter(lay.index(c) for c in lay.shelves))
    a, b = free[0], free[1]
    far = next(c for c in free if c not in grid.candidates(b))
    cases = [
        ("pibt_step", (grid, [a, shelf], [[a], [a]], [1.0, 0.0]), r"positions\[1\]: cell \d+ is not a floor cell"),
        ("pibt_step", (grid, [a, a], [[a], [a]], [1.0, 0.0]), r"positions\[1\]: cell \d+ already holds robot 0"),
        ("pibt_step", (grid, [a, b], [[a], [far]], [1.0, 0.0]), r"preferences\[1\]: cell \d+ is neither robot 1's cell"),
        ("pibt_step", (grid, [a, b], [[a]], [1.0, 0.0]), "preferences and priorities: need one entry per robot"),
        ("distance_preferences", (grid, [a, b], [a, shelf]), r"goals\[1\]: cell \d+ is not a floor cell"),
        ("distance_preferences", (grid, [a, b], [a]), "goals: need one per robot"),
        ("q_preferences", (grid, [a], np.zeros((1, 3))), r"q_values\[0\]: expected 4 or 5 values"),
        ("q_preferences", (grid, [a], np.zeros((1, 5)), [[True] * 4]), r"masks\[0\]: expected shape \(5,\)"),
    ]
    for name, args, message in cases:
        for module in (pibt, pk):
            with pytest.raises(ValueError, match=message):
                getattr(module, name)(*args)
    for module in (pibt, pk):  # no robots
        assert module.pibt_step(grid, [], [], []) == []
        assert module.distance_preferences(grid, [], []) == []
        assert module.q_preferences(grid, [], np.zeros((0, 5)), goals=[]) == []
    with pytest.raises(ValueError, match=r"goals\[0\]: cell -1 is not a floor cell"):
        pk.PibtKernels.for_grid(grid).distance_rows(np.array([-1]))
    with pytest.raises(ValueError, match=r"priorities\[0\]: NaN"):
        pk.pibt_step(grid, [a], [[a]], [float("nan")])
    kernels = pk.PibtKernels.for_grid(grid)
    with pytest.raises(ValueError, match=r"positions\[1\]: cell \d+ already holds robot 0"):
        kernels.step(np.array([a, a]), np.array([a, b]), np.zeros(2, np.int64), np.array([0.5, 0.25]))
    with pytest.raises(ValueError, match="goals, waiting and tie: need one entry per robot"):
        kernels.step(np.array([a, b]), np.array([a, b]), np.zeros(3, np.int64), np.array([0.5, 0.25]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_plan_on_arrays_matches_the_python_calls(seed):
    lay = parse_layout(_builtin("big_64"))
    grid = pibt.PibtGrid(lay)
    kernels = pk.PibtKernels(grid)
    free = np.array(lay.free_cells)
    rng = np.random.default_rng(seed)
    pos = rng.choice(free, size=60, replace=False)
    goals = rng.choice(free, size=60)
    humans = [int(c) for c in rng.choice(np.setdiff1d(free, pos), size=5, replace=False)]
    prio = rng.random(60)
    stay_last = rng.random(60) < 0.3
    extra = np.zeros(lay.n_cells, np.int64)
    extra[humans] = 4
    for costs in (None, list(grid.costs(goals.tolist(), extra))):
        r_py = np.random.default_rng(seed + 10)
        r_c = np.random.default_rng(seed + 10)
        prefs = pibt.distance_preferences(grid, pos.tolist(), goals.tolist(), r_py, costs)
        for i in np.flatnonzero(stay_last).tolist():
            prefs[i] = [c for c in prefs[i] if c != pos[i]] + [int(pos[i])]
        expected = pibt.pibt_step(grid, pos.tolist(), prefs, prio.tolist(), humans)
        got = kernels.plan(pos, goals, prio, r_c, humans, costs, stay_last)
        assert got.tolist() == expected
        assert r_c.bit_generator.state == r_py.bit_generator.state
        assert got.tolist() != pos.tolist()  # robots moved
    with pytest.raises(ValueError, match="goals and priorities: need one entry per robot"):
        kernels.plan(pos, goals, prio[:3])


@dataclass(frozen=True)
class KernelRun:
    """What `kernel_lifelong` returns."""

    reached: list[int]
    """Goals reached per robot."""
    ticks: int
    max_wait: list[int]
    """Per robot, the longest stretch of ticks between two goals (or since the start)."""


def kernel_lifelong(
    grid: pibt.PibtGrid,
    starts: Sequence[int],
    next_goal: Callable[[int, int], int],
    ticks: int,
    rng: np.random.Generator | None = None,
    humans: Sequence[int] = (),
) -> KernelRun:
    """Plain PIBT in lifelong operation on `PibtKernels.step` (a goal loop for comparing the kernels only): a robot on its goal gets its next one from
    `next_goal(robot, cell)`; priorities are `warehouse.pibt.Priorities` (robot 0 first on ties), ties
    between equal distances at random from `rng`; `humans` stand still. The same moves as a loop of
    `warehouse.pibt.distance_preferences`, `pibt_step` and `Priorities.update` on the same inputs."""
    k = pk.PibtKernels.for_grid(grid)
    n = len(starts)
    pos = np.asarray(starts, dtype=np.int64)
    goals = np.array([next_goal(i, int(c)) for i, c in enumerate(pos)], np.int64)
    waiting = np.zeros(n, np.int64)
    tie = np.array([(n - i) / (n + 1) for i in range(n)], np.float64)
    reached = [0] * n
    since = [0] * n
    max_wait = [0] * n
    for _ in range(ticks):
        pos, waiting = k.step(pos, goals, waiting, tie, rng, humans)
        for i in range(n):
            since[i] += 1
            max_wait[i] = max(max_wait[i], since[i])
            if pos[i] == goals[i]:
                reached[i] += 1
                since[i] = 0
                goals[i] = next_goal(i, int(pos[i]))
    return KernelRun(reached=reached, ticks=ticks, max_wait=max_wait)
