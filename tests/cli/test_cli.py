import json
import subprocess
import sys

import pytest

from warehouse.cli import main


def test_train_then_evaluate_json(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--strategy", "tl-cl", "--episodes", "20,20,20,40", "--seed", "1", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "Q-tables: 3 x 42,336 states x 5 actions (the moves and a wait)" in text and "policy file" in text
    assert main(["evaluate", str(out), "--episodes", "10", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("success_rate", "episode_success_rate", "collision_rate", "mean_steps"):
        assert key in data
    assert 0.0 <= data["success_rate"] <= 1.0


def test_bad_values_give_clear_errors(tmp_path, capsys):
    assert main(["train", "--episodes", "1,x", "--out", str(tmp_path / "p.npz")]) == 2
    assert "--episodes: expected comma-separated integers" in capsys.readouterr().err
    bad = tmp_path / "bad.txt"
    bad.write_text("D.G\n.?.\n")
    assert main(["train", "--layout", str(bad), "--out", str(tmp_path / "p.npz")]) == 2
    err = capsys.readouterr().err
    assert "line 2, column 2" in err and "unknown character '?'" in err
    assert not (tmp_path / "p.npz").exists()
    assert main(["evaluate", str(tmp_path / "missing.npz")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_render_png_and_gif(tmp_path, capsys):
    pytest.importorskip("warehouse.render")
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "5,5,5,5", "--out", str(out), "--quiet"]) == 0
    assert main(["render", str(out), "--out", str(tmp_path / "f.png")]) == 0
    assert main(["render", str(out), "--out", str(tmp_path / "e.gif")]) == 0
    from PIL import Image

    assert Image.open(tmp_path / "f.png").size[0] > 0
    gif = Image.open(tmp_path / "e.gif")
    assert gif.n_frames > 1


def test_table12_smoke(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "warehouse.cli", "experiment", "table12", "--seeds", "2", "--scale", "0.005",
         "--out", str(tmp_path), "--quiet", "--workers", "2"],
        capture_output=True, text=True, timeout=300,
    )
    assert res.returncode == 0, res.stderr
    md = (tmp_path / "table12.md").read_text()
    assert "| tuned | tl-cl |" in md and "| faithful | rl |" in md and "Thesis ordering" in md
    rows = (tmp_path / "table12.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 6 * 2
    assert (tmp_path / "learning_curves_tuned.png").stat().st_size > 1000


def test_scalability_smoke(tmp_path):
    res = subprocess.run(
        [sys.executable, "-m", "warehouse.cli", "experiment", "scalability", "--robots", "2-3", "--reps", "2",
         "--scale", "0.01", "--out", str(tmp_path), "--quiet", "--workers", "2"],
        capture_output=True, text=True, timeout=300,
    )
    assert res.returncode == 0, res.stderr
    md = (tmp_path / "scalability.md").read_text()
    for method in ("cl", "tl-cl", "baseline", "pibt"):  # the default methods
        assert f"| 2 | {method} | 2 |" in md and f"| 3 | {method} | 2 |" in md
    rows = (tmp_path / "scalability.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 4 * 2
    assert (tmp_path / "scalability.png").stat().st_size > 1000
    assert len(list((tmp_path / "policies").glob("*.npz"))) == 2 * 2 * 2
    # A second run reuses the cached repetitions and policies.
    again = subprocess.run(
        [sys.executable, "-m", "warehouse.cli", "experiment", "scalability", "--robots", "2-3", "--reps", "2",
         "--scale", "0.01", "--out", str(tmp_path), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )
    assert again.returncode == 0 and (tmp_path / "scalability.md").read_text() == md


def test_hyperparameter_grid_smoke(tmp_path, capsys):
    assert main(["experiment", "grid", "--alpha", "0.1,0.5", "--epsilon-end", "0.1", "--seeds", "1", "--scale", "0.005",
                 "--out", str(tmp_path), "--quiet", "--workers", "1"]) == 0
    md = (tmp_path / "grid.md").read_text()
    assert "| alpha=0.1 epsilon_end=0.1 | tl-cl |" in md and "| alpha=0.5 epsilon_end=0.1 | tl-cl |" in md
    assert main(["experiment", "grid", "--out", str(tmp_path)]) == 2
    assert "give at least one of" in capsys.readouterr().err


def test_train_init_option_is_recorded(tmp_path):
    from warehouse.policy import load_policy

    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "3,3,3,3", "--init", "dijkstra", "--init-value", "5", "--out", str(out), "--quiet"]) == 0
    hp = load_policy(out).metadata["hyperparameters"]
    assert (hp["init"], hp["init_value"]) == ("dijkstra", 5.0)


def test_step_limit_starts_and_loops_broken(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "20,20,20,40", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "max steps 200 (map: max(200, ceil(3 x L)), L = 47)" in text
    assert main(["evaluate", str(out), "--episodes", "10", "--json"]) == 0
    fixed = json.loads(capsys.readouterr().out)
    assert (fixed["starts"], fixed["max_steps"], fixed["max_steps_source"]) == ("fixed", 200, "policy")
    assert fixed["loop_break"] == 8 and fixed["loops_broken"] >= 0
    assert fixed["wait_break"] == 5 and fixed["waits_broken"] >= 0
    assert main(["evaluate", str(out), "--episodes", "10", "--json", "--wait-break", "0"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["wait_break"] == 0 and plain["waits_broken"] == 0
    assert fixed["give_way"] == 2 and fixed["gave_way"] >= 0
    assert main(["evaluate", str(out), "--episodes", "10", "--json", "--give-way", "0"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["give_way"] == 0 and off["gave_way"] == 0
    assert fixed["hold_back"] == 3 and fixed["held_back"] >= 0
    assert main(["evaluate", str(out), "--episodes", "10", "--json", "--hold-back", "0"]) == 0
    unheld = json.loads(capsys.readouterr().out)
    assert unheld["hold_back"] == 0 and unheld["held_back"] == 0
    assert main(["evaluate", str(out), "--episodes", "10", "--hold-back", "1"]) == 0
    assert "held back" in capsys.readouterr().out
    assert main(["evaluate", str(out), "--hold-back", "-1"]) == 2
    assert "--hold-back: must be >= 0, got -1" in capsys.readouterr().err
    assert main(["evaluate", str(out), "--episodes", "10", "--json", "--starts", "random", "--loop-break", "0"]) == 0
    rand = json.loads(capsys.readouterr().out)
    assert rand["starts"] == "random" and rand["max_steps"] == 246 and rand["loops_broken"] == 0
    assert main(["evaluate", str(out), "--episodes", "5", "--max-steps", "60"]) == 0
    assert "max steps 60 (--max-steps)" in capsys.readouterr().out
    # A hand-set training limit is recorded as such.
    hand = tmp_path / "h.npz"
    assert main(["train", "--episodes", "2,2,2,2", "--max-steps", "150", "--out", str(hand), "--quiet"]) == 0
    assert "max steps 150 (--max-steps)" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "message"), [
    (["evaluate", "P", "--max-steps", "0"], "--max-steps: must be at least 1, got 0"),
    (["evaluate", "P", "--loop-break", "-1"], "--loop-break: must be >= 0, got -1"),
    (["evaluate", "P", "--wait-break", "-1"], "--wait-break: must be >= 0, got -1"),
    (["train", "--max-steps", "0", "--out", "OUT"], "--max-steps: must be at least 1, got 0"),
])
def test_bad_step_limit_and_loop_break(tmp_path, capsys, argv, message):
    out = tmp_path / "p.npz"
    if argv[0] == "evaluate":
        assert main(["train", "--episodes", "2,2,2,2", "--out", str(out), "--quiet"]) == 0
        capsys.readouterr()
    argv = [str(out) if a == "P" else str(tmp_path / "o.npz") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()


def test_evaluate_lifelong_text_and_json(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "20,20,20,40", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--lifelong", "60"]) == 0
    text = capsys.readouterr().out
    assert "60 lifelong ticks, 3 robots, 2 humans, planner qtable:" in text and "deliveries per 100 ticks" in text
    assert " per tick; " in text and "first tick " in text and "peak memory " in text
    runs = []
    for _ in range(2):
        assert main(["evaluate", str(out), "--lifelong", "60", "--seed", "2", "--json"]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    assert runs[0]["peak_rss_mib"] > 10 and runs[0]["first_tick_ms"] > 0
    assert runs[0]["ms_per_tick_max"] >= runs[0]["ms_per_tick_median"] > 0
    for key in ("ms_per_tick", "ms_per_tick_p95", "ms_per_tick_max", "ms_per_tick_median", "first_tick_ms",
                "peak_rss_mib", "seconds"):
        for r in runs:
            assert r.pop(key) >= 0
    assert runs[0] == runs[1]
    assert runs[0]["planner"] == "qtable" and runs[0]["ticks"] == 60 and runs[0]["collisions"] == 0
    assert runs[0]["deliveries_per_100"] == pytest.approx(100 * runs[0]["deliveries"] / 60)
    assert runs[0]["deliveries_per_tick"] == pytest.approx(runs[0]["deliveries"] / 60)
    assert main(["evaluate", "--lifelong", "60", "--planner", "baseline", "--json"]) == 0
    base = json.loads(capsys.readouterr().out)
    assert base["planner"] == "baseline" and base["policy"] is None and base["robots"] == 3


@pytest.mark.parametrize(("argv", "message"), [
    (["evaluate", "--lifelong", "10"], "policy: the qtable planner needs a policy file"),
    (["evaluate", "--lifelong", "0", "--planner", "pibt"], "--lifelong: must be at least 1 tick, got 0"),
    (["evaluate", "--lifelong", "10", "--planner", "pibt", "--robots", "9"], "robots: 9 robots but"),
    (["evaluate", "--lifelong", "10", "--planner", "pibt", "--humans", "5"], "humans: 5 humans but"),
    (["evaluate", "--lifelong", "10", "--planner", "pibt", "--starts", "random"], "--starts: not used with --lifelong"),
    (["evaluate", "--lifelong", "10", "--planner", "pibt", "--episodes", "5"], "--episodes: not used with --lifelong"),
    (["evaluate", "--lifelong", "10", "--planner", "pibt", "--wait-break", "0"], "--wait-break: not used with --lifelong"),
    (["evaluate", "P", "--planner", "pibt"], "--planner: only with --lifelong"),
    (["evaluate"], "policy: give a policy file"),
])
def test_evaluate_lifelong_bad_arguments(tmp_path, capsys, argv, message):
    out = tmp_path / "p.npz"
    if "P" in argv:
        assert main(["train", "--episodes", "2,2,2,2", "--out", str(out), "--quiet"]) == 0
        capsys.readouterr()
    assert main([str(out) if a == "P" else a for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_lifelong_planner_choices_are_the_fleets():
    import argparse

    from warehouse.cli import build_parser
    from warehouse.fleet import SIM_PLANNERS

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    planner = next(a for a in sub.choices["evaluate"]._actions if a.dest == "planner")
    assert tuple(planner.choices) == SIM_PLANNERS


def test_the_evaluate_texts_name_the_fleets_policy_free_planners():
    from warehouse.cli import evaluate
    from warehouse.fleet import POLICY_FREE, SIM_PLANNERS

    assert evaluate.POLICY_FREE == POLICY_FREE and evaluate.LIFELONG_PLANNERS == SIM_PLANNERS


def test_evaluate_lifelong_with_wppl_runs_without_a_policy_and_without_collisions(capsys):
    argv = ["evaluate", "--lifelong", "40", "--planner", "wppl", "--seed", "1", "--json"]
    runs = []
    for _ in range(2):  # by iteration count, so the same seed gives the same run
        assert main(argv) == 0
        runs.append(json.loads(capsys.readouterr().out))
    for r in runs:
        for key in ("ms_per_tick", "ms_per_tick_p95", "ms_per_tick_max", "ms_per_tick_median", "first_tick_ms",
                    "peak_rss_mib", "seconds"):
            assert r.pop(key) >= 0
    assert runs[0] == runs[1]
    assert runs[0]["planner"] == "wppl" and runs[0]["policy"] is None and runs[0]["robots"] == 3
    assert runs[0]["ticks"] == 40 and runs[0]["collisions"] == 0 and runs[0]["deliveries"] > 0


def test_evaluate_help_names_wppl_among_the_planners_that_need_no_policy(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--planner pibt, baseline, gpibt or wppl" in text and "wppl: windowed guided PIBT" in text
