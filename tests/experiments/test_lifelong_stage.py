"""Smoke test of `python -m experiments.lifelong_stage`: one short run per variant, the CSV says which stage ran."""

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.lifelong_stage"


def test_variants_train_the_lifelong_stage_they_name(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--layouts", "default", "--seeds", "1", "--variants", "0,map,5",
                          "--ticks", "50", "--episodes-eval", "5", "--classical", "none", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["variant"], r["lifelong_episodes"]) for r in rows] == [("0", "0"), ("map", "300"), ("5", "5")]
    assert rows[0]["lifelong_source"] == rows[2]["lifelong_source"] == "--lifelong-stage"
    assert rows[1]["lifelong_source"] == "default: 300 episodes for every fleet, 3 robots"
    assert all(0.0 <= float(r["success_fixed"]) <= 1.0 and float(r["served_qtable"]) >= 0.0 for r in rows)
    assert "| default | 5 | 5 | 1 |" in (tmp_path / "summary.md").read_text()


def test_a_bad_variant_is_refused(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--variants", "lots", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--variants: expected 'map' or a number of episodes, got 'lots'" in out.stderr
