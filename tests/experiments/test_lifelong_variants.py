"""Smoke test of `python -m experiments.lifelong_variants`: the snapshot check, one short run per variant, bad variants refused."""

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.lifelong_variants"


def test_variants_from_one_stage_4_snapshot(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--check", "--layouts", "default", "--seeds", "1",
                          "--variants", "0,20,20:alpha=0.02,1:alpha=0,20:entry=reuse:eps_start=0.5",
                          "--episodes-eval", "5", "--out", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr
    # the snapshot gives train_policy's tables, for the tuned rule (300 at 0.02) and the stage at 0.2
    assert out.stdout.count("== train_policy(lifelong_alpha=") == 2 and ": False" not in out.stdout
    with open(tmp_path / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["variant"], r["lifelong_episodes"]) for r in rows] == [
        ("0", "0"), ("20", "20"), ("20:alpha=0.02", "20"), ("1:alpha=0", "1"), ("20:entry=reuse:eps_start=0.5", "20")]
    assert all(0.0 <= float(r["success_fixed"]) <= 1.0 and 0.0 <= float(r["success_random"]) <= 1.0 for r in rows)
    assert float(rows[0]["stage_throughput"]) == 0.0 and float(rows[1]["stage_throughput"]) > 0.0
    assert "| default | 20:alpha=0.02 | 20 | 1 |" in (tmp_path / "summary.md").read_text()


def test_a_bad_variant_is_refused(tmp_path):
    for bad, msg in (("lots", "expected EPISODES, map or ticksN"), ("30:beta=1", "unknown option 'beta=1'"),
                     ("30:entry=copy", "entry must be transfer or reuse")):
        out = subprocess.run([sys.executable, "-m", MODULE, "--layouts", "default", "--seeds", "1", "--variants", bad,
                              "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT, timeout=300)
        assert out.returncode != 0 and msg in out.stderr, (bad, out.stderr)
