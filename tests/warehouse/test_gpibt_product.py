"""The ``gpibt`` planner in the lifelong world loop (`FleetSim`, `run_lifelong`), `warehouse evaluate --lifelong
--planner` and the scalability study's methods."""

from __future__ import annotations

import json
import subprocess
import sys

from curricula.scalability import METHODS, ScalabilityRun, run_scalability
from warehouse.fleet import FleetSim
from warehouse.layout import default_layout
from warehouse.lifelong import run_lifelong


def test_lifelong_runs_reproduce_with_gpibt():
    layout = default_layout()
    runs = [run_lifelong(layout, None, "gpibt", robots=3, humans=1, ticks=150, seed=2) for _ in range(2)]
    assert runs[0].deliveries == runs[1].deliveries > 0
    assert runs[0].collisions == 0
    sim = FleetSim.new(layout, None, 2, 0, seed=0, planner="gpibt")
    assert sim.planner == "gpibt"


def test_evaluate_lifelong_takes_gpibt():
    done = subprocess.run([sys.executable, "-m", "warehouse.cli", "evaluate", "--lifelong", "100", "--planner", "gpibt",
                           "--json"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["planner"] == "gpibt"


def test_the_scalability_study_runs_gpibt():
    assert "gpibt" in METHODS
    r = run_scalability(ScalabilityRun(2, "gpibt", 0, 3))
    assert r.method == "gpibt" and r.deliveries_completed == 3 and r.collisions == 0
