"""The PIBT planners on the compiled kernels move every robot exactly as on the pure-Python reference.

Whole fleets (`FleetSim` fed by a never-empty task queue, humans walking, the jam rule, the stall
rules) run side by side with ``compiled_pibt=True`` and ``False`` for a few hundred ticks; after
every tick the robots' cells, the humans' cells, the tasks and the random generator's state must
be the same.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from warehouse.fleet import FleetSim
from warehouse.layout import Layout, default_layout, parse_layout, with_robot_starts
from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, run_goals, world_tick
from warehouse.planners import make_planner
from warehouse.planners.pibt import PibtPlanner
from warehouse.policy import Policy


def _builtin(name: str) -> Layout:
    return parse_layout(resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text())


@pytest.fixture(scope="module")
def policy() -> Policy:
    from curricula.train import train_policy
    from warehouse.policy import load_policy_bytes

    trained, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=0)
    return load_policy_bytes(trained.to_bytes())


def _trajectory(layout: Layout, policy: Policy | None, planner: str, robots: int, seed: int, ticks: int,
                compiled: bool, **options: object) -> list[tuple[object, ...]]:
    sim = FleetSim.new(layout, policy, robots, len(layout.human_starts), seed=seed, planner=planner,
                       compiled_pibt=compiled, **options)
    assert isinstance(sim.planner_object, PibtPlanner)
    assert (sim.planner_object.kernels is not None) == compiled
    world = TaskWorld(sim, TaskQueue(stream=TaskStream(layout, seed)))
    out: list[tuple[object, ...]] = []
    for _ in range(ticks):
        world_tick(world, sim.planner_object)
        out.append((tuple(r.cell for r in sim.robots), tuple(sim.humans), tuple(r.deliveries for r in sim.robots),
                    sim.rng.bit_generator.state["state"]["state"]))
    return out


CASES = [
    ("default", "pibt", 3, 0, {}),
    ("default", "pibt", 3, 5, {"jam_cost": 3}),
    ("default", "qtable", 3, 1, {}),
    ("default", "qtable", 3, 2, {"q_row": "observed", "q_mask": "training", "q_wait": "discounted"}),
    ("big_64", "pibt", 40, 4, {}),
    ("big_64", "pibt", 40, 7, {"jam_cost": 10, "fallback_after": 2}),
    ("pockets_21", "pibt", 12, 3, {}),
    ("cross_41", "pibt", 0, 9, {"jam_cost": 5}),  # 0: the layout's own robots
    ("movingai_warehouse", "pibt", 0, 1, {}),
]


@pytest.mark.parametrize(("name", "planner", "robots", "seed", "options"), CASES)
def test_a_fleet_moves_the_same_on_compiled_and_python_pibt(name, planner, robots, seed, options, policy):
    layout = _builtin(name) if name != "default" else default_layout()
    if planner == "qtable" and name != "default":
        pytest.skip("the policy is trained on the default layout")
    robots = robots or len(layout.robot_starts)
    layout = with_robot_starts(layout, robots) if len(layout.robot_starts) < robots else layout
    pol = policy if planner == "qtable" else None
    compiled = _trajectory(layout, pol, planner, robots, seed, 300, True, **options)
    python = _trajectory(layout, pol, planner, robots, seed, 300, False, **options)
    assert len(compiled) == 300
    for t, (c, p) in enumerate(zip(compiled, python, strict=True)):
        assert c == p, f"tick {t + 1}: the compiled and Python fleets differ"
    assert sum(compiled[-1][2]) > 0  # robots delivered: the trajectories are not all standing still
    assert len({c[0] for c in compiled}) > 10


@pytest.mark.parametrize("ties", ["random", "fixed"])
def test_goal_runs_and_the_protocol_match_too(ties):
    lay = _builtin("aisles_31")
    free = list(lay.free_cells)
    starts = free[:: len(free) // 30][:30]

    def next_goal(i: int, cell: int) -> int:
        return free[(cell * 31 + i * 7) % len(free)]

    rng = (lambda: np.random.default_rng(2)) if ties == "random" else (lambda: None)
    a = run_goals(lay, starts, next_goal, 200, rng(), planner="pibt", ties=ties)
    b = run_goals(lay, starts, next_goal, 200, rng(), planner="pibt", ties=ties, compiled=False)
    assert (a.reached, a.max_wait, a.conflicts) == (b.reached, b.max_wait, b.conflicts)
    assert sum(a.reached) > 0
    cells = [lay.cell(c) for c in starts]
    goals = [lay.cell(next_goal(i, c)) for i, c in enumerate(starts)]
    free_mask = ~lay.shelf_mask.reshape(lay.height, lay.width)
    p_c = make_planner("pibt", free_mask, seed=3, ties=ties)
    p_p = make_planner("pibt", free_mask, seed=3, ties=ties, compiled=False)
    for _ in range(50):
        step = p_c.step(cells, goals)
        assert step == p_p.step(cells, goals)
        cells = step


def test_compiled_must_be_a_flag():
    with pytest.raises(ValueError, match="compiled: must be True or False"):
        make_planner("pibt", np.ones((3, 3), bool), compiled="yes")
