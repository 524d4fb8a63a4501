"""Smoke test of `python -m experiments.truncations`: the classification rule, and a short run's CSV."""

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_truncations_script_classifies_the_truncated_robots(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `experiments` lives
    from experiments.truncations import classify_robot

    assert classify_robot(["wait-free"] * 6 + ["move"] * 4, [1, 2, 3, 4], 4) == "wait-free"
    assert classify_robot(["mutual"] * 3 + ["wait-free"] * 2 + ["move"] * 5, [1, 2, 3, 4, 5], 5) == "mutual"
    assert classify_robot(["move"] * 10, [1, 2, 1, 2, 1, 2, 1, 2, 1, 2], 0) == "looping"
    assert classify_robot(["move"] * 10, list(range(10)), 8) == "too-far"
    assert classify_robot(["move"] * 10, list(range(10)), 0) == "wandering"
    pol = tmp_path / "pol"  # the script trains (pockets_21's full schedule takes about a second) and keeps it
    out = subprocess.run([sys.executable, "-m", "experiments.truncations", "--layouts", "pockets_21",
                          "--seeds", "1", "--episodes-eval", "5", "--starts", "fixed", "--policies", str(pol),
                          "--wait-break", "0", "--out", str(tmp_path / "t")],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "t" / "truncations.csv") as fh:
        row = next(csv.DictReader(fh))
    kinds = ("wait-free", "mutual", "human", "robot", "looping", "too-far", "wandering")
    assert sum(int(row[k]) for k in kinds) == int(row["truncated_robots"])
    assert [p.name for p in pol.iterdir()] == ["pockets_21-tuned-0.npz"]
    manifest = json.loads((tmp_path / "t" / "truncations.manifest.json").read_text())
    assert manifest["command"].startswith("python -m experiments.truncations --layouts pockets_21")
