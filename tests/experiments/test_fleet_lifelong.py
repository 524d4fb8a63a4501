"""Smoke test of `python -m experiments.fleet_lifelong`: it runs `warehouse.lifelong.run_lifelong` and writes its CSV."""

import csv
import subprocess
import sys
from pathlib import Path

from warehouse.layout import default_layout
from warehouse.lifelong import run_lifelong

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.fleet_lifelong"


def test_the_benchmark_reports_what_the_package_loop_measures(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--layout", "default", "--ticks", "80", "--planners",
                          "pibt,baseline", "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "fleet_lifelong.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["planner"] for r in rows] == ["pibt", "baseline"]
    for r in rows:
        direct = run_lifelong(default_layout(), None, r["planner"], ticks=80, seed=0)
        assert int(r["deliveries"]) == direct.deliveries and int(r["completed"]) == direct.completed
        assert float(r["deliveries_per_100"]) == direct.deliveries_per_100


def test_unknown_planner_is_refused(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--planners", "astar", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--planners: unknown planner 'astar'" in out.stderr
