"""Smoke test of `python -m experiments.hard_layouts`: the real training and evaluation path with a tiny schedule."""

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODULE = "experiments.hard_layouts"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", MODULE, *args], capture_output=True, text=True, cwd=ROOT, timeout=300)


def test_tiny_run_writes_runs_and_summary(tmp_path):
    out = _run("--layouts", "pockets_21,default", "--seeds", "2", "--episodes-eval", "5", "--scale", "0.01",
               "--out", str(tmp_path), "--quiet")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "runs.csv") as fh:
        runs = list(csv.DictReader(fh))
    assert [(r["layout"], r["seed"]) for r in runs] == [("pockets_21", "0"), ("pockets_21", "1"),
                                                        ("default", "0"), ("default", "1")]
    for r in runs:
        assert 0.0 <= float(r["success_rate"]) <= 1.0
        assert r["max_steps"] == "200"
    with open(tmp_path / "summary.csv") as fh:
        summary = list(csv.DictReader(fh))
    assert [s["layout"] for s in summary] == ["pockets_21", "default"]
    p = [float(r["success_rate"]) for r in runs[:2]]
    assert float(summary[0]["success_min"]) == min(p)
    assert abs(float(summary[0]["success_mean"]) - sum(p) / 2) < 1e-9
    assert "| pockets_21 | fixed | tuned | 2 |" in (tmp_path / "summary.md").read_text()  # config column: --configs default
    assert "pockets_21" in out.stdout


def test_map_step_limit_and_bad_options(tmp_path):
    out = _run("--layouts", "aisles_31", "--seeds", "1", "--episodes-eval", "2", "--scale", "0.005",
               "--max-steps", "map", "--out", str(tmp_path), "--quiet")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "runs.csv") as fh:
        assert next(csv.DictReader(fh))["max_steps"] == "327"
    bad = _run("--layouts", "nowhere_99", "--out", str(tmp_path))
    assert bad.returncode != 0 and "nowhere_99" in bad.stderr
    bad = _run("--starts", "sometimes", "--out", str(tmp_path))
    assert bad.returncode != 0 and "--starts" in bad.stderr


def test_random_starts_run_or_stop_before_training(tmp_path):
    import inspect

    from warehouse.evaluation import evaluate

    supported = "starts" in inspect.signature(evaluate).parameters
    out = _run("--layouts", "pockets_21", "--seeds", "1", "--episodes-eval", "2", "--scale", "0.005",
               "--starts", "fixed,random", "--out", str(tmp_path), "--quiet")
    if supported:
        assert out.returncode == 0, out.stderr
        with open(tmp_path / "runs.csv") as fh:
            assert [r["starts"] for r in csv.DictReader(fh)] == ["fixed", "random"]
    else:
        assert out.returncode != 0
        assert "--starts random" in out.stderr and "no `starts` parameter" in out.stderr
        assert not (tmp_path / "runs.csv").exists()


def test_loop_break_option_reaches_the_evaluator(tmp_path):
    rows = {}
    for k in ("0", "3"):
        out = _run("--layouts", "pockets_21", "--seeds", "1", "--episodes-eval", "5", "--scale", "0.01",
                   "--loop-break", k, "--out", str(tmp_path / k), "--quiet")
        assert out.returncode == 0, out.stderr
        with open(tmp_path / k / "runs.csv") as fh:
            rows[k] = next(csv.DictReader(fh))
    assert rows["0"]["loops_broken"] == "0"
    assert int(rows["3"]["loops_broken"]) > 0  # a barely trained policy circles
    assert rows["0"]["eval_max_steps"] == "200"
    bad = _run("--loop-break", "-2", "--out", str(tmp_path))
    assert bad.returncode != 0 and "--loop-break" in bad.stderr


def test_training_options_reach_the_trainer_and_the_evaluator(tmp_path):
    """--shared-table, --robots, --eval-robots and --first-seed: one table (half the memory of two), the
    training's 2 robots evaluated as 3, seed 4."""
    mib = {}
    for sharing in ("on", "off"):
        out = _run("--layouts", "default", "--seeds", "1", "--first-seed", "4", "--episodes-eval", "2",
                   "--scale", "0.01", "--shared-table", sharing, "--robots", "2", "--eval-robots", "3",
                   "--wait-cost", "2", "--out", str(tmp_path / sharing), "--quiet")
        assert out.returncode == 0, out.stderr
        with open(tmp_path / sharing / "runs.csv") as fh:
            (run,) = list(csv.DictReader(fh))
        assert (run["seed"], run["robots"]) == ("4", "3")
        mib[sharing] = float(run["tables_mib"])
    assert mib["on"] > 0 and abs(mib["off"] - 2 * mib["on"]) <= 0.1  # (rounded to 0.1 MiB)


def test_wait_break_option_and_kept_policies(tmp_path):
    pol = tmp_path / "pol"
    rows = {}
    for w in ("0", "1"):
        out = _run("--layouts", "pockets_21", "--seeds", "1", "--episodes-eval", "5", "--scale", "0.02",
                   "--wait-break", w, "--policies", str(pol), "--out", str(tmp_path / w), "--quiet")
        assert out.returncode == 0, out.stderr
        with open(tmp_path / w / "runs.csv") as fh:
            rows[w] = next(csv.DictReader(fh))
    assert [p.name for p in pol.iterdir()] == ["pockets_21-tuned-0-scale0.02.npz"]  # trained once, then loaded
    assert rows["0"]["train_seconds"] == rows["1"]["train_seconds"]  # the kept policy's recorded seconds
    assert rows["0"]["waits_broken"] == "0"
    assert int(rows["1"]["waits_broken"]) >= 0
    bad = _run("--wait-break", "-1", "--out", str(tmp_path))
    assert bad.returncode != 0 and "--wait-break" in bad.stderr
    for option, column in (("--give-way", "gave_way"), ("--hold-back", "held_back")):
        out = _run("--layouts", "pockets_21", "--seeds", "1", "--episodes-eval", "5", "--scale", "0.02",
                   option, "0", "--policies", str(pol), "--out", str(tmp_path / column), "--quiet")
        assert out.returncode == 0, out.stderr
        with open(tmp_path / column / "runs.csv") as fh:
            assert next(csv.DictReader(fh))[column] == "0"
        bad = _run(option, "-1", "--out", str(tmp_path))
        assert bad.returncode != 0 and option in bad.stderr
