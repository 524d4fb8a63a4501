"""Lifelong throughput of the served fleet (`warehouse.lifelong`): the task rule, determinism, refusals."""

import numpy as np
import pytest

from warehouse.layout import default_layout, parse_layout
from warehouse.lifelong import TaskStream, run_lifelong
from warehouse.policy import load_policy_bytes

TIMINGS = ("ms_per_tick", "ms_per_tick_p95", "ms_per_tick_max", "ms_per_tick_median", "first_tick_ms")


@pytest.fixture(scope="module")
def policy():
    from curricula.train import train_policy

    trained, _ = train_policy(default_layout(), episodes=(20, 20, 20, 40), seed=0)
    return load_policy_bytes(trained.to_bytes())


def _outcome(result):
    return {k: v for k, v in result.as_dict().items() if k not in TIMINGS}


def test_task_stream_is_the_documented_rule():
    lay = default_layout()
    stream = TaskStream(lay, 7)
    rng = np.random.default_rng([5, 7])
    for k in range(20):
        task = stream.next()
        assert (task.id, task.desk, task.goal, task.attempts, task.max_attempts) == (
            k, int(rng.integers(len(lay.desks))), int(rng.integers(len(lay.goals))), 0, 3)
    again = stream.again(4, 2)
    assert (again.id, again.desk, again.goal, again.attempts) == (4, stream.issued[4].desk, stream.issued[4].goal, 2)


@pytest.mark.parametrize("planner", ["qtable", "pibt", "baseline", "qtable-greedy"])
def test_every_planner_delivers_and_same_seed_gives_the_same_result(policy, planner):
    pol = policy if planner.startswith("qtable") else None
    first = run_lifelong(default_layout(), pol, planner, ticks=150, seed=1)
    again = run_lifelong(default_layout(), pol, planner, ticks=150, seed=1)
    assert _outcome(first) == _outcome(again)
    assert (first.robots, first.humans, first.ticks, first.planner) == (3, 2, 150, planner)
    assert first.deliveries > 0 and first.completed > 0
    assert first.deliveries_per_100 == pytest.approx(100 * first.deliveries / 150)
    assert first.completed <= first.deliveries <= first.completed + first.robots
    assert first.ms_per_tick > 0 and first.ms_per_tick_max >= first.ms_per_tick_p95 > 0
    if planner != "qtable-greedy":
        assert first.collisions == 0


def test_seeds_draw_other_tasks():
    runs = {tuple(_outcome(run_lifelong(default_layout(), None, "pibt", ticks=200, seed=s)).items()) for s in range(3)}
    assert len(runs) > 1


def test_a_task_given_up_is_queued_again_with_its_desk_and_goal():
    # One robot whose only way to the goal passes a human who never moves: the stall rule gives
    # the task up; a task fails only on its third try, so a failure means it came back twice.
    lay = parse_layout("D.#.G\nR##..\nH....\n")
    res = run_lifelong(lay, None, "pibt", ticks=40, seed=0, stuck_after=5, human_move_prob=0.0)
    assert res.deliveries == 0 and res.failed >= 1 and res.requeued >= 2 * res.failed


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"planner": "qtable"}, "policy: the qtable planner needs a policy"),
    ({"planner": "astar"}, "planner: expected one of"),
    ({"planner": "pibt", "ticks": 0}, "ticks: must be at least 1, got 0"),
    ({"planner": "pibt", "robots": 4}, "robots: 4 robots but"),
    ({"planner": "pibt", "humans": 3}, "humans: 3 humans but"),
    ({"planner": "pibt", "humans": -1}, "humans: must be 0 or more"),
])
def test_bad_arguments_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_lifelong(default_layout(), None, **kwargs)
