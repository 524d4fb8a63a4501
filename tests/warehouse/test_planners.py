"""The planner protocol (`warehouse.planners`): every registered planner's steps are legal and
conflict-free on random instances, its options are documented, and bad input is refused by name."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from warehouse.fleet import SIM_PLANNERS, FleetSim, QueuedTask
from warehouse.layout import Layout, default_layout, parse_layout, with_robot_starts
from warehouse.planners import DEFAULT, PLANNERS, Planner, make_planner
from warehouse.policy import Policy, make_policy
from warehouse.qlearning import QLearningConfig

Cell = tuple[int, int]

SMALL_MAPS = ("D....G\n.#.#..\n......\n.##.#.\nG....D", "D.#..\n..#G.\n.....\n.#.#.\nG...D",
              "D.....\n.####.\n......\nG....G")


def _random_free(rng: np.random.Generator) -> np.ndarray:
    h, w = int(rng.integers(3, 8)), int(rng.integers(3, 9))
    free = rng.random((h, w)) > 0.25
    if free.sum() < 3:
        free[:] = True
    return free


def _policy(layout: Layout, rng: np.random.Generator, wait: bool) -> Policy:
    hp = QLearningConfig(wait=wait)
    from warehouse.encoding import StateEncoding

    n_states = StateEncoding.for_layout(hp.encoding, layout).n_states
    q = rng.normal(size=(2, n_states, 5 if wait else 4))
    return make_policy(q, layout, hp, strategy="test", schedule=(1,), seed=0, robots=2, humans=0, max_steps=10,
                       stage_success=[0.0], training_seconds=0.0)


def _instance(name: str, seed: int) -> tuple[Planner, np.ndarray, list[Cell], np.random.Generator]:
    """A planner on a random small map, and the cells a goal may be drawn from."""
    rng = np.random.default_rng([17, seed])
    if PLANNERS[name].needs_policy:
        layout = parse_layout(SMALL_MAPS[seed % len(SMALL_MAPS)])
        free = ~layout.shelf_mask.reshape(layout.height, layout.width)
        planner = make_planner(name, free, seed=seed, policy=_policy(layout, rng, wait=seed % 2 == 1))
        targets = [*layout.destinations]  # Q-rows exist for these; other goals take the distance order
    else:
        free = _random_free(rng)
        planner = make_planner(name, free, seed=seed)
        targets = []
    return planner, free, targets, rng


def _check_step(free: np.ndarray, before: list[Cell], after: list[Cell], blocked: list[Cell]) -> None:
    assert len(after) == len(before), "one next cell per robot"
    h, w = free.shape
    for i, ((r0, c0), cell) in enumerate(zip(before, after, strict=True)):
        r1, c1 = cell
        assert isinstance(r1, int) and isinstance(c1, int), f"robot {i}: {cell!r} is not a pair of ints"
        assert 0 <= r1 < h and 0 <= c1 < w and free[r1, c1], f"robot {i} left the floor: {cell}"
        assert abs(r1 - r0) + abs(c1 - c0) <= 1, f"robot {i} jumped from {(r0, c0)} to {cell}"
        if cell != (r0, c0):
            assert cell not in blocked, f"robot {i} entered the blocked cell {cell}"
    assert len(set(after)) == len(after), f"vertex conflict: {after}"
    at = {c: i for i, c in enumerate(before)}
    for i, (a, b) in enumerate(zip(before, after, strict=True)):
        j = at.get(b)
        assert j is None or j == i or after[j] != a, f"robots {i} and {j} swapped cells"


def test_the_registry_has_every_planner_the_fleet_runs_and_a_default() -> None:
    assert set(PLANNERS) == set(SIM_PLANNERS)
    assert DEFAULT in PLANNERS and not PLANNERS[DEFAULT].needs_policy
    free = np.ones((3, 4), bool)
    assert isinstance(make_planner(DEFAULT, free), Planner)


def test_the_fleets_planner_lists_match_their_literals_and_the_registry() -> None:
    from typing import get_args

    from warehouse import fleet

    assert get_args(fleet.Planner) == fleet.PLANNERS  # one list: the API's enum and the dashboard follow it
    assert get_args(fleet.SimPlanner) == fleet.SIM_PLANNERS
    assert tuple(p for p in fleet.PLANNERS if not PLANNERS[p].needs_policy) == fleet.POLICY_FREE
    assert set(fleet.NEEDS_POLICY) == {p for p in fleet.SIM_PLANNERS if PLANNERS[p].needs_policy}


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_every_option_is_a_documented_field_of_a_frozen_config(name: str) -> None:
    spec = PLANNERS[name]
    assert dataclasses.is_dataclass(spec.config) and spec.config.__dataclass_params__.frozen  # type: ignore[attr-defined]
    docs = spec.option_docs()
    assert spec.options() and set(docs) == set(spec.options()), f"undocumented options of {name}"
    assert all(docs.values())


@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("seed", range(12))
def test_steps_on_random_instances_are_legal_and_conflict_free(name: str, seed: int) -> None:
    planner, free, targets, rng = _instance(name, seed)
    floor = [(int(r), int(c)) for r, c in np.argwhere(free)]
    n = int(rng.integers(1, min(7, len(floor)) + 1))
    picks = rng.choice(len(floor), size=n, replace=False)
    positions = [floor[int(k)] for k in picks]
    pool = targets + floor if targets else floor

    def draw() -> Cell:
        return pool[int(rng.integers(len(pool)))]

    goals = [draw() for _ in range(n)]
    for _ in range(15):
        empty = [c for c in floor if c not in positions]
        blocked = [empty[int(k)] for k in rng.choice(len(empty), size=min(len(empty), int(rng.integers(0, 3))),
                                                     replace=False)] if empty else []
        after = planner.step(positions, goals, blocked)
        _check_step(free, positions, after, blocked)
        positions = after
        goals = [draw() if p == g else g for p, g in zip(positions, goals, strict=True)]
    routes = planner.last.routes
    assert len(routes) == n and all(isinstance(r, list) for r in routes)


def test_pibt_brings_a_lone_robot_to_its_goal_by_a_shortest_route() -> None:
    free = np.ones((4, 6), bool)
    free[1, 1:5] = False
    planner = make_planner("pibt", free)
    pos, goal = [(0, 0)], [(3, 5)]
    for _ in range(8):
        pos = planner.step(pos, goal)
    assert pos == goal


def test_the_baseline_reports_its_planned_route() -> None:
    free = np.ones((1, 6), bool)
    planner = make_planner("baseline", free)
    assert planner.step([(0, 0)], [(0, 4)]) == [(0, 1)]
    assert planner.last.routes == [[1, 2, 3, 4]]


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_bad_input_is_refused_with_the_entry_at_fault(name: str) -> None:
    planner, free, _, _ = _instance(name, 0)
    floor = [(int(r), int(c)) for r, c in np.argwhere(free)]
    wall = next((int(r), int(c)) for r, c in np.argwhere(~free))
    a, b = floor[0], floor[1]
    h, w = free.shape
    cases: list[tuple[list[Cell], list[Cell], list[Cell], str]] = [
        ([a, b], [a], [], r"goals: need one per robot \(2\), got 1"),
        ([a, wall], [a, b], [], rf"positions\[1\]: \({wall[0]}, {wall[1]}\) is not a free cell"),
        ([a, (h, 0)], [a, b], [], rf"positions\[1\]: \({h}, 0\) is outside the {h} x {w} grid"),
        ([a, a], [a, b], [], r"positions\[1\]: .* already holds robot 0"),
        ([a], [wall], [], r"goals\[0\]: .* is not a free cell"),
        ([a], [b], [a], r"blocked\[0\]: .* holds robot 0"),
    ]
    for positions, goals, blocked, message in cases:
        with pytest.raises(ValueError, match=message):
            planner.step(positions, goals, blocked)
    with pytest.raises(ValueError, match=r"positions\[0\]: expected a \(row, col\) pair"):
        planner.step([(1, 2, 3)], [a])  # type: ignore[list-item]


def test_bad_names_options_and_grids_are_refused_with_the_valid_choices() -> None:
    free = np.ones((3, 3), bool)
    with pytest.raises(ValueError, match="planner: unknown name 'astar'; expected one of qtable, pibt, baseline"):
        make_planner("astar", free)
    with pytest.raises(ValueError, match="horizon: not an option of planner 'pibt'; its options are ties, jam_cost"):
        make_planner("pibt", free, horizon=3)
    with pytest.raises(ValueError, match="ties: expected one of 'random', 'fixed', got 'best'"):
        make_planner("pibt", free, ties="best")
    with pytest.raises(ValueError, match=r"window: must be a whole number >= 1, got 0"):
        make_planner("baseline", free, window=0)
    with pytest.raises(ValueError, match="policy: the qtable planners need a trained policy"):
        make_planner("qtable", free)
    with pytest.raises(ValueError, match=r"free: need a 2-D boolean array"):
        make_planner("pibt", np.ones(4, bool))
    with pytest.raises(ValueError, match=r"free: need a boolean array \(True = traversable\), got dtype int64"):
        make_planner("pibt", np.ones((2, 2), np.int64))
    layout = parse_layout(SMALL_MAPS[0])
    policy = _policy(layout, np.random.default_rng(0), wait=False)
    with pytest.raises(ValueError, match=r"free: shape \(3, 3\) but the policy was trained on a 5 x 6 grid"):
        make_planner("qtable", free, policy=policy)
    other = ~layout.shelf_mask.reshape(layout.height, layout.width)
    other[0, 1] = False
    with pytest.raises(ValueError, match=r"free: cell \(0, 1\) differs from the layout the policy was trained on"):
        make_planner("qtable-greedy", other, policy=policy)


def test_the_same_seed_gives_the_same_steps() -> None:
    free = np.ones((5, 5), bool)
    runs = []
    for _ in range(2):
        planner = make_planner("pibt", free, seed=4)
        pos = [(0, 0), (0, 4), (4, 0), (4, 4)]
        goals = [(4, 4), (4, 0), (0, 4), (0, 0)]
        trace = []
        for _ in range(6):
            pos = planner.step(pos, goals)
            trace.append(pos)
        runs.append(trace)
    assert runs[0] == runs[1]


@pytest.mark.parametrize("planner", ["baseline", "pibt"])
def test_the_fleet_exposes_each_robots_planned_route(planner: str) -> None:
    lay = default_layout()
    sim = FleetSim.new(lay, None, 2, 0, seed=0, planner=planner)
    sim.tick([QueuedTask(1, 0, 0, 0, 3)])
    for _ in range(3):
        sim.tick()
    busy = next(r for r in sim.robots if r.task is not None)
    before = busy.cell
    sim.tick()
    route = sim.route(busy.index)
    assert route, "a busy robot that moved has a route"
    assert route[0] == busy.cell != before
    assert all(b in lay.neighbours[a] or a == b for a, b in zip(route, route[1:], strict=False))
    if planner == "pibt":
        assert len(route) == 1
    with pytest.raises(ValueError, match="robot: expected 0 to 1, got 5"):
        sim.route(5)


class _Recorder:
    """A planner that passes every call on and keeps the calls (to replay them through the protocol)."""

    def __init__(self, inner: Planner) -> None:
        self.inner = inner
        self.name = inner.name
        self.calls: list[tuple[list[int], list[int], list[int]]] = []
        self.answers: list[list[int]] = []

    @property
    def last(self):  # type: ignore[no-untyped-def]
        return self.inner.last

    def step_cells(self, positions, goals, blocked=(), progress=None):  # type: ignore[no-untyped-def]
        self.calls.append((list(positions), list(goals), list(blocked)))
        self.answers.append(self.inner.step_cells(positions, goals, blocked, progress))
        return self.answers[-1]


@pytest.mark.parametrize("name", ["pibt", "qtable"])
def test_a_planner_counting_progress_itself_moves_as_the_fleet_that_counts_it(name: str) -> None:
    """The fleet passes its robots' stall and leg counts; a planner called through `step` alone counts them
    itself (`Tracker`) and, drawing from a generator seeded alike, makes the same moves."""
    from curricula.train import train_policy

    lay = with_robot_starts(default_layout(), 7)
    policy = train_policy(lay, episodes=(20, 20, 20, 40), seed=0, robots=7)[0] if name == "qtable" else None
    # No humans: the fleet's generator is then the planner's alone.
    sim = FleetSim.new(lay, policy, 7, 0, seed=5, planner=name, fallback_after=1)
    recorder = _Recorder(sim.planner_object)
    sim._planner = recorder  # type: ignore[assignment]
    tasks = [QueuedTask(k, k % 3, (k + 1) % 3, 0, 3) for k in range(30)]
    for _ in range(150):
        sim.tick(tasks[: sim.idle_robots()])
        taken = {c.task_id for c in sim.changes if c.status == "assigned"}
        tasks = [t for t in tasks if t.id not in taken]
    assert sum(r.deliveries for r in sim.robots) >= 3
    # Robots stalled long enough to change their order (staying last; qtable: the distance order too),
    # so the replay depends on the stall counts.
    assert max(r.stall for r in sim.robots) >= 3 or sum(r.fallbacks for r in sim.robots) > 0
    free = ~lay.shelf_mask.reshape(lay.height, lay.width)
    options = {"long_stall": 3} if name == "pibt" else {"policy": policy, "fallback_after": 1, "long_stall": 3}
    planner = make_planner(name, free, seed=5, **options)
    for (positions, goals, blocked), answer in zip(recorder.calls, recorder.answers, strict=True):
        cells = planner.step([lay.cell(c) for c in positions], [lay.cell(c) for c in goals],
                             [lay.cell(c) for c in blocked])
        assert [lay.index(c) for c in cells] == answer
