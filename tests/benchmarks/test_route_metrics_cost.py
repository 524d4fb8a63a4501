"""Smoke test of `python -m benchmarks.route_metrics_cost` on small fleets."""

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_cost_benchmark_runs_and_writes_its_csv_and_manifest(tmp_path):
    out = tmp_path / "cost.csv"
    done = subprocess.run([sys.executable, "-m", "benchmarks.route_metrics_cost", "--fleet", "default", "pockets_21:2",
                           "--ticks", "30", "--csv", str(out)], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "update_ms" in done.stdout
    rows = list(csv.DictReader(out.open()))
    assert [(r["layout"], r["robots"]) for r in rows] == [("default", "3"), ("pockets_21", "2")]
    for r in rows:
        assert float(r["tick_ms"]) > 0 and float(r["update_ms"]) > 0 and 0 < float(r["share_pct"]) < 100
        assert int(r["ticks_near_humans"]) >= 0
    manifest = json.loads((tmp_path / "cost.manifest.json").read_text())
    assert manifest["command"].startswith("python -m benchmarks.route_metrics_cost --fleet default")
    assert manifest["load_average_start"]
