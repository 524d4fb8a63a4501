"""The served simulation without a database: safety layer, fallback, step-aside, failures in flight, dispatch."""

import numpy as np
import pytest

from warehouse.fleet import COMPLETED, FAILED, QUEUED, FleetSim, QueuedTask, TaskState
from warehouse.layout import default_layout, parse_layout
from warehouse.policy import load_policy_bytes


@pytest.fixture(scope="module")
def policy():
    from curricula.train import train_policy

    trained, _ = train_policy(default_layout(), episodes=(5, 5, 5, 5), seed=0)
    return load_policy_bytes(trained.to_bytes())


def _run(sim, tasks, max_ticks=20000, check=None):
    pending = list(tasks)
    done, requeued = {}, 0
    while len(done) < len(tasks) and sim.tick_count < max_ticks:
        before = {r.index: r.cell for r in sim.robots}
        changes = sim.tick(pending[: sim.idle_robots()])
        if check:
            check(sim, before)
        for c in changes:
            if c.status == "assigned":
                pending = [p for p in pending if p.id != c.task_id]
            elif c.status in (COMPLETED, FAILED):
                done[c.task_id] = c.status
            elif c.status == QUEUED:
                requeued += 1
                old = next(t for t in tasks if t.id == c.task_id)
                pending.insert(0, QueuedTask(old.id, old.desk, old.goal, c.attempts, old.max_attempts))
    return done, requeued


def _safety_check(sim, before):
    cells = [r.cell for r in sim.robots]
    assert len(set(cells)) == len(cells), "two robots on one cell"
    humans = set(sim.humans)
    lay = sim.layout
    for r in sim.robots:
        assert r.cell not in humans, "a robot on a human"
        assert lay.cell(r.cell) not in lay.shelves, "a robot on a shelf"
        moved = abs(lay.cell(r.cell)[0] - lay.cell(before[r.index])[0]) + abs(lay.cell(r.cell)[1] - lay.cell(before[r.index])[1])
        assert moved <= 1


def test_many_deliveries_without_a_collision(policy):
    rng = np.random.default_rng(3)
    sim = FleetSim.new(default_layout(), policy, 3, 2, seed=3)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(3)), 0, 3) for i in range(60)]
    done, requeued = _run(sim, tasks, check=_safety_check)
    assert len(done) == 60 and set(done.values()) == {COMPLETED}
    assert sim.collisions == 0 and requeued == 0
    assert sum(r.deliveries for r in sim.robots) == 60


def test_a_policy_that_knows_nothing_still_delivers_through_the_fallback(policy):
    blank = type(policy)(q_tables=np.zeros_like(policy.q_tables), metadata=policy.metadata, layout=policy.layout)
    sim = FleetSim.new(default_layout(), blank, 3, 2, seed=0, fallback_after=4)
    done, _ = _run(sim, [QueuedTask(i, i % 3, (i + 1) % 3, 0, 3) for i in range(6)], check=_safety_check)
    assert set(done.values()) == {COMPLETED}
    assert sum(r.fallbacks for r in sim.robots) > 0 and sim.collisions == 0


def test_a_robot_waits_rather_than_enter_a_human_and_gives_up_after_max_attempts():
    from curricula.train import train_policy

    lay = parse_layout("D...\nR...\n....\n.G.H")
    pol, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    sim = FleetSim.new(lay, pol, 1, 1, seed=0, human_move_prob=0.0, stuck_after=30)
    sim.humans = [lay.index(lay.goals[0])]  # a human who never leaves the goal
    done, requeued = _run(sim, [QueuedTask(1, 0, 0, 0, 2)], check=_safety_check)
    assert done == {1: FAILED} and requeued == 1
    assert sim.robots[0].waits > 0 and sim.collisions == 0


def test_an_idle_robot_steps_aside_from_a_desk_another_robot_needs(policy):
    sim = FleetSim.new(default_layout(), policy, 3, 0, seed=0)
    lay = sim.layout
    sim.robots[1].cell = lay.index(lay.desks[1])  # robot 1 parked on desk 1, idle
    done, _ = _run(sim, [QueuedTask(1, 1, 0, 0, 3)], check=_safety_check)  # robot 1 is nearest and takes it
    assert done == {1: COMPLETED}
    sim2 = FleetSim.new(default_layout(), policy, 2, 0, seed=0)
    sim2.robots[0].cell = lay.index((5, 4))
    sim2.robots[0].task = TaskState(8, 1, 1, "picking", 1, 3)  # robot 0 picks at desk 1 and comes home to desk 0
    sim2.robots[1].cell = lay.index(lay.desks[0])  # robot 1 idle, parked on robot 0's home desk
    for _ in range(400):
        sim2.tick()
        if sim2.robots[0].task is None:
            break
    assert sim2.robots[0].task is None and sim2.robots[0].deliveries == 1
    assert sim2.robots[0].cell == lay.index(lay.desks[0]) and sim2.robots[1].step_asides >= 1


def test_dispatch_takes_the_nearest_idle_robot(policy):
    lay = default_layout()
    sim = FleetSim.new(lay, policy, 3, 0, seed=0)
    changes = sim.tick([QueuedTask(1, 2, 0, 0, 3), QueuedTask(2, 0, 0, 0, 3)])
    assigned = {c.task_id: c.robot for c in changes if c.status == "assigned"}
    assert assigned == {1: 2, 2: 0}  # robot i starts under desk i


def test_one_cell_aisles_with_humans_do_not_deadlock():
    """Robots in a one-cell aisle step aside for each other and for a human boxed in between them."""
    from curricula.train import train_policy

    lay = parse_layout("D.D.D.\nR.R.R.\n.##.#.\n.#..#.\n.#G.#H\n.##.#.\nG....H")
    pol, _ = train_policy(lay, episodes=(5, 5, 5, 5), seed=0)
    rng = np.random.default_rng(0)
    sim = FleetSim.new(lay, pol, 3, 2, seed=0, stuck_after=400)
    tasks = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(2)), 0, 3) for i in range(40)]
    done, _ = _run(sim, tasks, check=_safety_check)
    assert len(done) == 40 and set(done.values()) == {COMPLETED}
    assert sim.collisions == 0


def test_baseline_planner_fleet_needs_no_policy_and_never_collides():
    from warehouse.fleet import COMPLETED, FleetSim, QueuedTask
    from warehouse.layout import default_layout

    lay = default_layout()
    sim = FleetSim.new(lay, None, 3, 2, seed=4, planner="baseline")
    queue = [QueuedTask(id=k, desk=k % 3, goal=(k * 2) % 3, attempts=0, max_attempts=3) for k in range(10)]
    done: set[int] = set()
    for _ in range(3000):
        changes = sim.tick(queue)
        assigned = {c.task_id for c in changes if c.status == "assigned"}
        queue = [q for q in queue if q.id not in assigned]
        done |= {c.task_id for c in changes if c.status == COMPLETED}
        assert sim.collisions == 0
        if len(done) == 10:
            break
    assert len(done) == 10
    assert sum(r.deliveries for r in sim.robots) == 10


def test_qtable_planner_needs_a_policy():
    import pytest

    from warehouse.fleet import FleetSim
    from warehouse.layout import default_layout

    with pytest.raises(ValueError, match="policy"):
        FleetSim.new(default_layout(), None, 3, 2, seed=0)
