"""The route metrics in the one world loop, greedy evaluation and the scalability study."""

from __future__ import annotations

import dataclasses

import pytest

from curricula import scalability
from curricula.train import train_policy
from warehouse.evaluation import evaluate
from warehouse.fleet import FleetSim
from warehouse.layout import default_layout
from warehouse.lifelong import (
    TaskQueue,
    TaskStream,
    TaskWorld,
    route_metrics,
    run_deliveries,
    run_lifelong,
    run_world,
)
from warehouse.path_metrics import METRIC_KEYS

TIMINGS = ("ms_per_tick", "ms_per_tick_p95", "ms_per_tick_max", "ms_per_tick_median", "first_tick_ms")


def _fleet(measured: bool, ticks: int = 120) -> tuple[FleetSim, TaskWorld]:
    lay = default_layout()
    sim = FleetSim.new(lay, None, 3, 2, seed=1, planner="pibt")
    world = TaskWorld(sim, TaskQueue(stream=TaskStream(lay, 1)), route_metrics(lay, 3) if measured else None)
    run_world(world, sim.planner_object, ticks)
    return sim, world


def test_the_metrics_follow_the_fleet_and_change_no_move():
    sim, world = _fleet(True)
    plain, _ = _fleet(False)
    assert [r.cell for r in sim.robots] == [r.cell for r in plain.robots]
    m = world.metrics
    assert m is not None
    assert m.length == sum(r.moves for r in sim.robots)  # four-connected: every move is one cell
    assert m.deliveries == sum(r.deliveries for r in sim.robots) > 0
    assert m.robot_ticks == 3 * (120 + 1)  # the placing update, then every tick
    s = m.summary()
    assert s["path_length_mean"] == pytest.approx(m.length / m.deliveries)
    assert s["human_distance_min"] is not None and s["human_distance_min"] >= 1.0  # never on a human's cell
    assert 0 <= s["ticks_near_humans"] <= m.robot_ticks


def test_lifelong_result_carries_the_metrics_and_turning_them_off_changes_nothing_else():
    lay = default_layout()
    on = run_lifelong(lay, None, "pibt", ticks=80, seed=2).as_dict()
    off = run_lifelong(lay, None, "pibt", ticks=80, seed=2, measure_routes=False).as_dict()
    for key in TIMINGS:
        on.pop(key), off.pop(key)
    for key in METRIC_KEYS:
        assert off.pop(key) is None
        assert on.pop(key) is not None, key
    assert on == off
    with pytest.raises(ValueError, match="min_dist"):
        run_lifelong(lay, None, "pibt", ticks=5, min_dist=0)


def test_delivery_runs_report_the_route():
    lay = default_layout()
    sim = FleetSim.new(lay, None, 3, 2, seed=0, planner="pibt")
    done = run_deliveries(sim, [(0, 0), (1, 1), (2, 2)], 400)
    assert done.finished and set(done.route) == set(METRIC_KEYS)
    assert done.route["path_length_mean"] == pytest.approx(sum(r.moves for r in sim.robots) / done.deliveries)


@pytest.fixture(scope="module")
def quick_policy():
    policy, _ = train_policy(strategy="tl-cl", episodes=(20, 20, 20, 40), seed=0)
    return policy


def test_evaluation_with_the_metrics_gives_the_same_results(quick_policy):
    plain = evaluate(quick_policy, episodes=8, seed=1)
    measured = evaluate(quick_policy, episodes=8, seed=1, measure_routes=True)
    assert plain.route is None and dataclasses.replace(measured, route=None) == plain
    data = measured.as_dict()
    assert set(METRIC_KEYS) | {"min_dist"} <= set(data)
    assert data["min_dist"] == 3.0 and data["ticks_near_humans"] >= 0
    assert "path_length_mean" not in plain.as_dict()


def test_scalability_rows_gain_route_columns_and_old_files_still_read(tmp_path):
    old = scalability.read_csv(__import__("pathlib").Path("tests/data/scalability_runs.csv"))
    assert old and all(r.path_length_mean is None for r in old)
    assert "path per delivery" not in scalability.markdown(scalability.summarise(old))
    run = scalability.ScalabilityRun(robots=2, method="pibt", rep=0)
    res = scalability.run_scalability(run)
    assert res.path_length_mean is not None and res.ticks_near_humans is not None
    path = tmp_path / "s.csv"
    scalability.write_csv(path, [res, old[0]])
    back = scalability.read_csv(path)
    assert back[0] == res and back[1] == old[0]
    rows = scalability.summarise([res])
    assert rows[0]["path_length_mean"] == pytest.approx(res.path_length_mean)
    assert "| path per delivery |" in scalability.markdown(rows)
