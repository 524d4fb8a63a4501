"""The fault suite's quick subset (one SIGKILL of the service on SQLite, slow clients) runs, loses nothing and
writes its table and manifest."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_quick_fault_suite_loses_nothing(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "benchmarks.faults", "--quick", "--out", str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stdout + out.stderr[-3000:]
    rows = list(csv.DictReader((tmp_path / "faults.csv").read_text().splitlines()))
    assert [r["scenario"] for r in rows] == ["sqlite_sigkill", "slow_clients"]
    for row in rows:
        assert int(row["acknowledged"]) > 0, row
        assert int(row["completed"]) == int(row["acknowledged"]), row
        assert (row["lost"], row["duplicated"], row["server_errors"], row["note"]) == ("0", "0", "0", ""), row
        assert row["recovery_seconds"] != "", row
    kill = rows[0]
    assert "no answer" in kill["statuses"], kill  # the clients did see the service gone, and retried
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["scenarios"] == ["sqlite_sigkill", "slow_clients"] and manifest["clients"] == 2


def test_an_unknown_scenario_is_refused(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "benchmarks.faults", "--scenarios", "nope", "--out", str(tmp_path)], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--scenarios: unknown scenario 'nope'" in out.stderr
