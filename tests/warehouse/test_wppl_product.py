"""The ``wppl`` planner in the product: the served fleet's planner lists and the scalability study's methods."""

from __future__ import annotations

from curricula.scalability import METHODS, PLANNER_OF, ScalabilityRun, run_scalability
from warehouse.fleet import NEEDS_POLICY, PLANNERS, POLICY_FREE, FleetSim
from warehouse.layout import default_layout


def test_wppl_is_a_service_planner_that_needs_no_policy():
    assert "wppl" in PLANNERS and "wppl" in POLICY_FREE and "wppl" not in NEEDS_POLICY
    sim = FleetSim.new(default_layout(), None, 2, 0, seed=0, planner="wppl")
    assert sim.planner == "wppl" and sim.planner_options()["budget_ms"] is None  # by iteration count, never the clock


def test_the_scalability_study_runs_wppl():
    assert "wppl" in METHODS and PLANNER_OF["wppl"] == "wppl"
    runs = [run_scalability(ScalabilityRun(2, "wppl", 0, 3)) for _ in range(2)]
    assert runs[0].method == "wppl" and runs[0].deliveries_completed == 3 and runs[0].collisions == 0
    assert runs[0].ticks == runs[1].ticks  # the same seed, the same run
