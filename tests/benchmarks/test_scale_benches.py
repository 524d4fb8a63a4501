"""Small runs of the bulk intake and served-fleet benchmarks: they run, lose nothing and write their table and manifest."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=ENV)


def test_batch_intake_small_run(tmp_path: Path) -> None:
    out = _run(["benchmarks.batch_intake", "--databases", "sqlite", "--tasks", "300", "--batch", "100", "--clients", "2",
                "--batch-clients", "1", "--rounds", "1", "--out", str(tmp_path)], 300)
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    rows = list(csv.DictReader((tmp_path / "batch_intake.csv").read_text().splitlines()))
    assert [(r["mode"], r["tasks"], r["errors"]) for r in rows] == [
        ("single POST /tasks", "300", "0"), ("POST /tasks/batch (100 per request)", "300", "0")]
    assert all(float(r["tasks_per_s"]) > 0 and float(r["server_cpu_us_per_task"]) > 0 for r in rows)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert {"command", "commit", "date", "load"} <= set(manifest) and manifest["batch"] == 100


def test_served_scale_small_run(tmp_path: Path) -> None:
    out = _run(["benchmarks.served_scale", "--databases", "sqlite", "--robots", "20", "--minutes", "0.25", "--queued", "20",
                "--out", str(tmp_path)], 300)
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    (row,) = list(csv.DictReader((tmp_path / "served_scale.csv").read_text().splitlines()))
    assert row["robots"] == "20" and int(row["tasks_acknowledged"]) >= 20
    assert row["tasks_lost"] == "0" and row["post_errors"] == "0" and row["healthz_errors"] == "0"
    assert float(row["tick_hz"]) > 0
    assert int(row["delta_bytes_per_tick"]) < int(row["full_bytes_per_tick"])
    assert {"command", "commit", "date", "load"} <= set(json.loads((tmp_path / "manifest.json").read_text()))


def test_bad_arguments_are_refused() -> None:
    out = _run(["benchmarks.batch_intake", "--batch", "1001"], 60)
    assert out.returncode == 2 and "--batch: 1001 is more than a batch may hold (1000)" in out.stderr
    out = _run(["benchmarks.served_scale", "--databases", "mysql"], 60)
    assert out.returncode == 2 and "--databases: unknown database 'mysql'" in out.stderr
