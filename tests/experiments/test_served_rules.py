"""Smoke test of `python -m experiments.served_rules`: its default variant is the scalability study's tl-cl run."""

import subprocess
import sys
from pathlib import Path

from curricula import scalability as sc

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.served_rules"


def test_the_default_variant_measures_what_the_scalability_study_does(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--robots", "2", "--reps", "1", "--scale", "0.05",
                          "--variants", "before,default", "--policy-dir", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["pibt", "baseline", "qtable", "qtable"]
    default = next(line for line in lines if line.startswith("qtable default"))
    spec = sc.scalability_runs([2], ["tl-cl"], 1, policy_dir=str(tmp_path), scale=0.05)[0]
    result = sc.run_scalability(spec)  # reads the policy the benchmark cached
    assert f"{100.0 * result.deliveries_completed / result.ticks:6.2f}" in default


def test_an_unknown_variant_is_refused(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--variants", "magic", "--policy-dir", str(tmp_path)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode != 0 and "unknown variant 'magic'" in out.stderr
