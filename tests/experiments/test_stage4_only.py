"""Smoke test of `python -m experiments.stage4_only`: rl with tl-cl's stage-4 episodes, on the default and another layout."""

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.stage4_only"


def test_rl_gets_tl_cl_stage4_episodes_of_each_layout(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--layouts", "default,aisles_31", "--seeds", "1",
                          "--scale", "0.02", "--out", str(tmp_path), "--workers", "1"],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "stage4_only.csv") as fh:
        rows = list(csv.DictReader(fh))
    # tl-cl's last stage, x0.02: 1900 on the default layout, 4407 (x109/47) on aisles_31
    assert [(r["layout"], r["strategy"], r["schedule"], r["max_steps"]) for r in rows] == [
        ("default", "rl", "38", "200"), ("aisles_31", "rl", "88", "327")]
    manifest = json.loads((tmp_path / "stage4_only.manifest.json").read_text())
    assert manifest["command"].startswith("python -m experiments.stage4_only --layouts default,aisles_31")
    md = (tmp_path / "stage4_only.md").read_text()
    assert "layout aisles_31: rl with tl-cl's stage-4 episodes" in md and "| tuned | rl | 88 | 1 |" in md


def test_unknown_layout_is_refused(tmp_path):
    out = subprocess.run([sys.executable, "-m", MODULE, "--layouts", "nope", "--out", str(tmp_path / "x")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode != 0 and "--layouts: 'nope' is neither a built-in layout" in out.stderr
    assert not (tmp_path / "x").exists()
