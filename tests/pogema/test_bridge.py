"""The POGEMA bridge: the pipe protocol, the coordinate and action mapping, the published results, the
ceiling, the planner adapter, and one small instance end to end through POGEMA 1.3.0's real env.

The end-to-end tests build the POGEMA environment where the command would
(`warehouse.pogema.venv.venv_dir`, once per machine: about 30 s with a
warm pip cache) and are skipped, with the build error as the reason, where
it cannot be built.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from warehouse.cli.benchmark import UsageError, parse_numbers
from warehouse.planners import DEFAULT
from warehouse.pogema import bridge, published
from warehouse.pogema.bridge import (
    ACTIONS,
    BridgeError,
    Instance,
    PogemaEnv,
    action_for,
    cell_after,
    no_interaction_ceiling,
)
from warehouse.pogema.venv import VenvError, ensure_venv, is_ready, venv_dir

ROOT = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------- coordinates and actions
def test_actions_are_pogemas_order_in_row_col():
    # POGEMA 1.3.0's GridConfig.MOVES: [[0, 0], [-1, 0], [1, 0], [0, -1], [0, 1]] over (x = row, y = col).
    assert ACTIONS == {(0, 0): 0, (-1, 0): 1, (1, 0): 2, (0, -1): 3, (0, 1): 4}
    here = (5, 7)
    for nxt, action in [((5, 7), 0), ((4, 7), 1), ((6, 7), 2), ((5, 6), 3), ((5, 8), 4)]:
        assert action_for(here, nxt) == action
        assert cell_after(here, action) == nxt


def test_a_jump_or_diagonal_is_refused_naming_the_robot():
    for bad in [(6, 8), (5, 9), (3, 7)]:
        with pytest.raises(BridgeError, match=r"robot 3: .*\(5, 7\) to"):
            action_for((5, 7), bad, robot=3)
    with pytest.raises(ValueError, match="action: expected 0-4"):
        cell_after((0, 0), 5)


# ---------------------------------------------------------------- the pipe protocol
FAKE_CHILD = textwrap.dedent("""
    import json, sys
    for line in sys.stdin:
        msg = json.loads(line)
        cmd = msg["cmd"]
        if cmd == "reset":
            reply = {"positions": [[0, 0], [1, 2]], "targets": [[0, 1], [1, 1]], "grid": ["...", "..."],
                     "max_episode_steps": 3, "pogema_version": "1.3.0"}
        elif cmd == "step":
            reply = {"positions": [[0, a] for a in msg["actions"]], "targets": [[0, 1], [1, 1]],
                     "done": False, "metrics": {"avg_throughput": 0.5}}
        elif cmd == "targets":
            reply = {"targets": [[[0, 1]] * (msg["count"] + 1)] * 2}
        elif cmd == "garbage":
            sys.stdout.write("not json\\n"); sys.stdout.flush(); continue
        elif cmd == "die":
            sys.stderr.write("something broke inside\\n"); sys.exit(3)
        elif cmd == "close":
            reply = {"closed": True}
        else:
            reply = {"error": "unknown command " + repr(cmd)}
        sys.stdout.write(json.dumps(reply) + "\\n"); sys.stdout.flush()
        if cmd == "close":
            break
""")


@pytest.fixture()
def fake_child(tmp_path):
    path = tmp_path / "fake_child.py"
    path.write_text(FAKE_CHILD)
    return path


def test_pipe_round_trip_parses_replies(fake_child):
    with PogemaEnv(sys.executable, fake_child) as env:
        first = env.reset("warehouse", "wfi_warehouse", 0, 2)
        assert first.positions == [(0, 0), (1, 2)] and first.targets == [(0, 1), (1, 1)]
        assert first.max_episode_steps == 3 and first.pogema_version == "1.3.0"
        assert first.free.dtype == bool and first.free.shape == (2, 3) and first.free.all()
        step = env.step([1, 2])
        assert step.positions == [(0, 1), (0, 2)] and step.done is False
        assert step.metrics == {"avg_throughput": 0.5}
        assert env.future_targets(4) == [[(0, 1)] * 5] * 2


def test_pipe_errors_name_the_command_and_the_cause(fake_child):
    with PogemaEnv(sys.executable, fake_child) as env:
        with pytest.raises(BridgeError, match=r"POGEMA child, 'bogus': unknown command 'bogus'"):
            env.request({"cmd": "bogus"})
        with pytest.raises(BridgeError, match="not JSON: 'not json"):
            env.request({"cmd": "garbage"})
        with pytest.raises(BridgeError, match=r"exited during 'die': something broke inside"):
            env.request({"cmd": "die"})


def test_a_missing_interpreter_is_a_clear_error(tmp_path):
    with pytest.raises(BridgeError, match="cannot start the POGEMA child with"):
        PogemaEnv(tmp_path / "no-such-python")


def test_the_real_child_answers_protocol_errors_without_pogema():
    """child.py's command loop, run by this interpreter (no POGEMA needed for these replies)."""
    lines = [{"cmd": "step", "actions": [0]}, {"cmd": "targets", "count": 1}, {"cmd": "nope"}, {"cmd": "close"},
             {"cmd": "step", "actions": [0]}]
    done = subprocess.run([sys.executable, str(bridge.CHILD)], input="".join(json.dumps(x) + "\n" for x in lines),
                          capture_output=True, text=True, timeout=60, check=True)
    replies = [json.loads(x) for x in done.stdout.splitlines()]
    assert replies == [{"error": "RuntimeError: step before reset"},
                       {"error": "RuntimeError: targets before reset"},
                       {"error": "unknown command 'nope' (expected reset, step, targets or close)"},
                       {"closed": True}]  # nothing after close


def test_the_child_imports_nothing_of_the_project():
    text = bridge.CHILD.read_text()
    assert "import warehouse" not in text and "from warehouse" not in text


# ---------------------------------------------------------------- published results
def test_published_means_are_the_issue_table_on_warehouse_seeds_0_to_9():
    keys = [k for k in published.instances("warehouse") if k.seed <= 9]
    assert len(keys) == 60
    table = published.means("warehouse", keys)
    assert set(table) == {"ASwitcher", "Follower", "IQL", "LSwitcher", "MAMBA", "MATS-LP", "QMIX", "QPLEX",
                          "RHCR", "VDN"}
    rounded = {name: [round(v, 3) for v in table[name].values() if v is not None] for name in ("RHCR", "Follower")}
    assert rounded["RHCR"] == [1.229, 2.245, 3.083, 3.432, 2.089, 1.528]
    assert rounded["Follower"] == [1.137, 1.932, 2.596, 3.102, 3.563, 3.910]


def test_published_instances_and_a_partial_algorithm():
    keys = published.instances("warehouse")
    assert len(keys) == 128 * 6 and {k.map_name for k in keys} == {"wfi_warehouse"}
    # MATS-LP was published on 50 warehouse seeds only: no mean over all 128 (it would not compare).
    assert all(v is None for v in published.means("warehouse", keys)["MATS-LP"].values())
    rand = published.instances("random")
    assert len(rand) == 128 * 6 and {k.seed for k in rand} == {0}
    assert sorted({k.num_agents for k in rand}) == [8, 16, 24, 32, 48, 64]
    rhcr = published.means("random", [k for k in rand if k.map_name <= "validation-random-seed-009"])["RHCR"]
    assert [round(v, 3) for v in rhcr.values() if v is not None] == [0.774, 1.307, 1.956, 2.505, 3.624, 4.153]


def test_a_broken_published_file_names_the_record(tmp_path):
    (tmp_path / "X.json").write_text(json.dumps([{"metrics": {"avg_throughput": 1.0},
                                                  "env_grid_search": {"seed": 1, "num_agents": 32}},
                                                 {"metrics": {}, "env_grid_search": {"seed": 2, "num_agents": 32}}]))
    with pytest.raises(ValueError, match=r"X.json: record 1 has no"):
        published.load("warehouse", "X", tmp_path)


def test_suites_match_their_config_yaml():
    yaml = pytest.importorskip("yaml")
    for suite, fixed in bridge.SUITES.items():
        env = yaml.safe_load((bridge.suite_dir(suite) / "config.yaml").read_text())["environment"]
        assert env["on_target"] == "restart" and env["max_episode_steps"] == 256
        assert env["collision_system"] == "soft"
        if fixed["map_name"] is not None:
            assert env["map_name"] == fixed["map_name"]
        if fixed["seed"] is not None:
            assert env["seed"] == fixed["seed"]


# ---------------------------------------------------------------- ceiling and planners
def test_ceiling_counts_free_path_steps_and_own_cell_targets():
    free = np.ones((1, 5), dtype=bool)
    # 0 -> (0,4): 4 steps; -> (0,4) again (own cell): 1 step; -> (0,0): 4 steps; total 9 <= 10; next 4 > 10.
    seq = [(0, 4), (0, 4), (0, 0), (0, 4), (0, 0)]
    assert no_interaction_ceiling(free, [(0, 0)], [seq], 10) == 3 / 10
    assert no_interaction_ceiling(free, [(0, 0), (0, 4)], [seq, [(0, 3)] * 11], 10) == (3 + 10) / 10
    with pytest.raises(BridgeError, match="run out"):
        no_interaction_ceiling(free, [(0, 0)], [[(0, 1)]], 10)
    walled = np.array([[True, False, True]])
    with pytest.raises(BridgeError, match="cannot be reached"):
        no_interaction_ceiling(walled, [(0, 0)], [[(0, 2)]], 10)


@pytest.mark.parametrize("name", [*(n for n in bridge.planner_names() if not bridge.needs_policy(n)),
                                  "gpibt:budget_ms=None:contra=2"])
def test_planners_make_conflict_free_4_connected_moves(name):
    rng = np.random.default_rng(7)
    free = rng.random((9, 11)) > 0.2
    cells = [tuple(int(x) for x in c) for c in np.argwhere(free)]
    picks = rng.choice(len(cells), 24, replace=False)
    positions = [cells[i] for i in picks[:12]]
    goals = [cells[i] for i in picks[12:]]
    planner = bridge._make_planner(name, free, seed=3)
    moved = 0
    for _ in range(15):
        nxt = planner.step(positions, goals)
        assert len(nxt) == len(positions) and len(set(nxt)) == len(nxt)  # no vertex conflict
        for i, (a, b) in enumerate(zip(positions, nxt, strict=True)):
            action_for(a, b, i)  # a stay or a 4-neighbour
            assert free[b]
            j = positions.index(b) if b in positions else -1
            assert j < 0 or j == i or nxt[j] != a  # no swap
        moved += sum(a != b for a, b in zip(positions, nxt, strict=True))
        positions = nxt
    assert moved > 0


def test_planner_inputs_are_checked():
    free = np.ones((3, 3), dtype=bool)
    free[1, 1] = False
    planner = bridge._make_planner("pibt", free)
    with pytest.raises(ValueError, match=r"positions\[0\]: \(1, 1\) is not a free cell"):
        planner.step([(1, 1)], [(0, 0)])
    with pytest.raises(ValueError, match="goals: need one per robot"):
        planner.step([(0, 0)], [])
    with pytest.raises(ValueError, match="planner: expected one of baseline, pibt, pibt-fleet"):
        bridge._make_planner("nope", free)


def test_registry_planners_and_their_options_reach_the_bridge():
    assert bridge.planner_names()[:3] == ["baseline", "pibt", "pibt-fleet"]  # the bridge's own adapters first
    assert "gpibt" in bridge.planner_names() and not bridge.needs_policy("gpibt")
    assert {"qtable", "qtable-gpibt"} <= set(bridge.planner_names())  # a policy per map, from --policy-dir
    assert bridge.needs_policy("qtable-gpibt:q_weight=2") and bridge.needs_policy("qtable")
    assert bridge.parse_planner("qtable-gpibt:q_weight=2") == ("qtable-gpibt", {"q_weight": 2})
    with pytest.raises(ValueError, match="the policy comes from --policy-dir"):
        bridge.parse_planner("qtable:policy=x.npz")
    with pytest.raises(ValueError, match="colour: not an option of planner 'qtable-gpibt'"):
        bridge.parse_planner("qtable-gpibt:colour=1")
    with pytest.raises(BridgeError, match="needs a policy trained on the map"):
        bridge._make_planner("qtable-gpibt", np.ones((3, 3), dtype=bool))
    assert bridge.parse_planner("gpibt:contra=0.5:budget_ms=None") == ("gpibt", {"contra": 0.5, "budget_ms": None})
    for spec, message in [("gpibt:colour=1", "colour: not an option of planner 'gpibt'"),
                          ("gpibt:contra", "expected KEY=VALUE after ':'"),
                          ("gpibt:contra=-1", "contra: must be a number >= 0"),
                          ("pibt:ties=fixed", "the bridge's own adapter takes no options")]:
        with pytest.raises(ValueError, match=message):
            bridge.parse_planner(spec)
    assert bridge.default_planner() == DEFAULT


# ---------------------------------------------------------------- the command's options
def test_number_lists_and_option_errors(tmp_path):
    assert parse_numbers("0-3,7,2", "--seeds") == [0, 1, 2, 3, 7]
    for bad, message in [("3-1", "runs backwards"), ("a", "expected numbers"), (",", "no numbers")]:
        with pytest.raises(UsageError, match=message):
            parse_numbers(bad, "--seeds")
    cases = [
        (["--suite", "warehouse", "--maps", "0-3"], "--maps: the warehouse suite has one map"),
        (["--suite", "random", "--seeds", "0"], "--seeds: the random suite has one seed per map"),
        (["--suite", "warehouse", "--seeds", "120-130"], r"no published instances for seed\(s\) \[128, 129, 130\]"),
        (["--suite", "random", "--maps", "200"], "no published instances for validation-random-seed-200"),
        (["--suite", "warehouse", "--agents", "33"], r"no instances with \[33\] agents \(it has 32, 64"),
        (["--suite", "warehouse", "--planner", "astar"], "unknown planner 'astar'"),
        (["--suite", "warehouse", "--jobs", "0"], "--jobs: must be at least 1"),
    ]
    for argv, message in cases:
        done = subprocess.run([sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", *argv,
                               "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, (argv, done.stderr)
        assert "warehouse benchmark pogema: error:" in done.stderr
        assert re.search(message, done.stderr), done.stderr


# ---------------------------------------------------------------- the POGEMA environment
def test_venv_location_follows_the_cache_variables(monkeypatch, tmp_path):
    monkeypatch.delenv("WAREHOUSE_POGEMA_VENV", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert venv_dir() == tmp_path / "warehouse" / "pogema-1.3.0"
    assert not is_ready()  # nothing built there
    (tmp_path / "warehouse" / "pogema-1.3.0" / "bin").mkdir(parents=True)
    assert not is_ready()  # an unfinished build (no marker) does not count
    monkeypatch.setenv("WAREHOUSE_POGEMA_VENV", str(tmp_path / "other"))
    assert venv_dir() == tmp_path / "other"


def test_a_failed_build_says_which_step_failed(monkeypatch, tmp_path):
    from warehouse.pogema import venv

    monkeypatch.setattr(venv, "base_python", lambda: str(tmp_path / "no-python"))
    lines: list[str] = []
    with pytest.raises(VenvError, match="building the POGEMA environment: could not create the virtual environment"):
        ensure_venv(lines.append, root=tmp_path / "env")
    assert lines == [f"building the POGEMA 1.3.0 environment in {tmp_path / 'env'} (once; about a minute)..."]
    assert not is_ready(tmp_path / "env")


@pytest.fixture(scope="module")
def pogema_python() -> str:
    try:
        return str(ensure_venv(lambda line: print(line, file=sys.stderr)))
    except VenvError as exc:
        pytest.skip(f"the POGEMA 1.3.0 environment cannot be built here: {exc}")


def test_one_warehouse_instance_end_to_end(pogema_python):
    """Seed 0, 32 agents, plain PIBT, 256 steps in POGEMA's env: every check of the bridge passes."""
    r = bridge.run_instance(Instance("warehouse", "wfi_warehouse", 0, 32, "pibt", pogema_python))
    assert r.steps == 256 and r.num_agents == 32
    assert r.refused_moves == 0  # PIBT has no vertex or swap conflict, so POGEMA refuses nothing
    assert r.avg_throughput == r.targets_reached / 256  # POGEMA's metric is the recount (checked inside, too)
    assert 0.5 < r.avg_throughput < r.ceiling_throughput
    assert r.ceiling_throughput == pytest.approx(1.285, abs=0.001)
    assert r.planner_ms_median > 0 and r.planner_ms_p95 >= r.planner_ms_median


def test_gpibt_on_one_random_instance_end_to_end(pogema_python):
    """A registry planner through the bridge: gpibt by iteration count on map 000, 8 agents, 64 steps."""
    inst = Instance("random", "validation-random-seed-000", 0, 8, "gpibt:budget_ms=None", pogema_python, steps=64)
    r = bridge.run_instance(inst)
    assert r.steps == 64 and r.refused_moves == 0 and r.planner == "gpibt:budget_ms=None"
    assert 0 < r.avg_throughput <= r.ceiling_throughput
    assert bridge.run_instance(inst).targets_reached == r.targets_reached  # no clock: the same run again


def test_the_published_map_and_targets_come_through(pogema_python):
    with PogemaEnv(pogema_python) as env:
        first = env.reset("warehouse", "wfi_warehouse", 3, 32)
        assert first.free.shape == (33, 46) and first.max_episode_steps == 256
        rows = [ln.strip() for ln in (bridge.suite_dir("warehouse") / "maps.yaml").read_text().splitlines()[1:]]
        assert first.grid == ["".join("#" if ch == "#" else "." for ch in row) for row in rows]
        assert len(set(first.positions)) == 32
        for (r, c), (tr, tc) in zip(first.positions, first.targets, strict=True):
            assert rows[r][c] == "@" and rows[tr][tc] == "$"  # the map's start-only and target-only cells
        seq = env.future_targets(5)
        assert [s[0] for s in seq] == first.targets and all(len(s) == 6 for s in seq)
        again = env.reset("warehouse", "wfi_warehouse", 3, 32)
        assert again.positions == first.positions and again.targets == first.targets  # same seed, same instance


def test_the_command_on_one_random_map(pogema_python, tmp_path):
    done = subprocess.run([sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", "--suite", "random",
                           "--maps", "0", "--agents", "8", "--planner", "pibt,pibt-fleet", "--jobs", "1",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert not (tmp_path / "pogema_random.partial.csv").exists()  # only while the run goes on
    with open(tmp_path / "pogema_random.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:9] == ["suite", "map_name", "seed", "num_agents", "planner", "avg_throughput",
                                 "planner_ms_median", "planner_ms_p95", "refused_moves"]
    assert [(r["map_name"], r["planner"], r["refused_moves"]) for r in rows] == [
        ("validation-random-seed-000", "pibt", "0"), ("validation-random-seed-000", "pibt-fleet", "0")]
    with open(tmp_path / "summary_random.csv", newline="") as fh:
        summary = {r["name"]: r for r in csv.DictReader(fh)}
    assert float(summary["RHCR"]["avg_throughput"]) == published.load("random", "RHCR")[
        published.Key("validation-random-seed-000", 0, 8)]
    assert float(summary["pibt"]["avg_throughput"]) == float(rows[0]["avg_throughput"])
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"].startswith("warehouse benchmark pogema --suite random --agents 8 --maps 0")
    assert manifest["pogema"] == "1.3.0" and manifest["instances"] == 2 and manifest["finished"] is True
    assert len(manifest["load"]["before_1_5_15min"]) == 3 and manifest["commit"]
    assert "planner ms/step" in done.stdout and "RHCR" in done.stdout
    again = subprocess.run([sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", "--suite", "random",
                            "--from", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert again.returncode == 0, again.stderr
    assert again.stdout.splitlines()[:3] == done.stdout.splitlines()[:3]  # the same table from the CSV


def _result_row(planner: str, seed: int) -> dict[str, object]:
    return {"suite": "warehouse", "map_name": "wfi_warehouse", "seed": seed, "num_agents": 32, "planner": planner,
            "avg_throughput": 1.0, "planner_ms_median": 1.0, "planner_ms_p95": 2.0, "refused_moves": 0,
            "steps": 256, "targets_reached": 256, "ceiling_throughput": 1.3, "planner_ms_mean": 1.0, "wall_s": 1.0}


def test_the_tables_name_their_instances_as_ranges():
    from warehouse.cli.benchmark import _span

    assert _span([0, 1, 2, 3, 10, 11, 12, 13, 20, 22]) == "0-3,10-13,20,22"
    assert _span([4, 5]) == "4,5" and _span([]) == ""


def test_tables_from_finished_runs_need_the_same_instances(tmp_path):
    from warehouse.cli.benchmark import write_csv

    for name, planner, seeds in [("a", "pibt", [0, 1]), ("b", "baseline", [0, 1]), ("c", "pibt-fleet", [0])]:
        (tmp_path / name).mkdir()
        rows = [_result_row(planner, s) for s in seeds]
        write_csv(tmp_path / name / "pogema_warehouse.csv", rows, list(rows[0]))
    cmd = [sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", "--suite", "warehouse", "--from"]
    ok = subprocess.run([*cmd, str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "m")],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    line = next(ln for ln in ok.stdout.splitlines() if ln.strip().startswith("32 "))
    assert line.split()[1:3] == ["1.000", "1.000"]  # pibt, baseline
    with open(tmp_path / "m" / "summary_warehouse.csv", newline="") as fh:
        rhcr = next(r for r in csv.DictReader(fh) if r["name"] == "RHCR")
    table = published.load("warehouse", "RHCR")
    assert float(rhcr["avg_throughput"]) == pytest.approx(
        (table[published.Key("wfi_warehouse", 0, 32)] + table[published.Key("wfi_warehouse", 1, 32)]) / 2)
    bad = subprocess.run([*cmd, str(tmp_path / "a"), str(tmp_path / "c")], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "pibt-fleet ran on other instances than pibt" in bad.stderr
    # An interrupted run's partial CSV, on the instances both cover.
    (tmp_path / "c" / "pogema_warehouse.csv").rename(tmp_path / "c" / "pogema_warehouse.partial.csv")
    part = subprocess.run([*cmd, str(tmp_path / "a"), str(tmp_path / "c"), "--seeds", "0"], capture_output=True,
                          text=True, timeout=120)
    assert part.returncode == 0, part.stderr
    assert "an interrupted run; using the instances it finished" in part.stderr
    assert "seeds 0:" in part.stdout and "pibt-fleet" in part.stdout
    # A resumed run repeats what the first had finished: counted once when it agrees, refused when it does not.
    (tmp_path / "d").mkdir()
    rows = [_result_row("pibt", 1), {**_result_row("pibt", 2), "avg_throughput": 3.0}]
    write_csv(tmp_path / "d" / "pogema_warehouse.csv", rows, list(rows[0]))
    both = subprocess.run([*cmd, str(tmp_path / "a"), str(tmp_path / "d"), "--seeds", "0-2"], capture_output=True,
                          text=True, timeout=120)
    assert both.returncode == 0, both.stderr
    assert "1 repeated instance(s) counted once" in both.stderr
    line = next(ln for ln in both.stdout.splitlines() if ln.strip().startswith("32 "))
    assert line.split()[1] == "1.667"  # seeds 0, 1, 2 once each: (1 + 1 + 3) / 3
    (tmp_path / "e").mkdir()
    rows = [{**_result_row("pibt", 1), "avg_throughput": 2.0}]
    write_csv(tmp_path / "e" / "pogema_warehouse.csv", rows, list(rows[0]))
    clash = subprocess.run([*cmd, str(tmp_path / "a"), str(tmp_path / "e")], capture_output=True, text=True,
                           timeout=120)
    assert clash.returncode == 2 and "appears twice with different throughputs" in clash.stderr


def test_a_merge_writes_its_manifest_and_keeps_a_runs_own(tmp_path):
    from warehouse.cli.benchmark import write_csv

    (tmp_path / "a").mkdir()
    rows = [_result_row("pibt", s) for s in (0, 1)]
    write_csv(tmp_path / "a" / "pogema_warehouse.csv", rows, list(rows[0]))
    run = {"command": "warehouse benchmark pogema --suite warehouse --seeds 0-1", "commit": "abc", "date": "d",
           "load": {"before_1_5_15min": [1.0, 1.0, 1.0]}, "finished": True}
    (tmp_path / "a" / "manifest.json").write_text(json.dumps(run))
    cmd = [sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", "--suite", "warehouse", "--seeds", "0-1",
           "--from", str(tmp_path / "a")]
    done = subprocess.run([*cmd, "--out", str(tmp_path / "m")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    merged = json.loads((tmp_path / "m" / "manifest.json").read_text())
    assert merged["command"] == (f"warehouse benchmark pogema --suite warehouse --seeds 0-1 --from {tmp_path / 'a'} "
                                 f"--out {tmp_path / 'm'}")
    assert merged["merged"]["warehouse"]["runs"] == [{"folder": str(tmp_path / "a"), **run}]
    assert merged["commit"] and merged["date"] and "merged" in merged["load"]
    # Into a run's own folder: the summary is written, the run's manifest kept.
    kept = subprocess.run([*cmd, "--out", str(tmp_path / "a")], capture_output=True, text=True, timeout=120)
    assert kept.returncode == 0 and "a run's own manifest" in kept.stderr
    assert json.loads((tmp_path / "a" / "manifest.json").read_text()) == run
    assert (tmp_path / "a" / "summary_warehouse.csv").exists()


@pytest.mark.slow
def test_the_command_on_ray(pogema_python, tmp_path):
    pytest.importorskip("ray")
    done = subprocess.run([sys.executable, "-m", "warehouse.pogema", "benchmark", "pogema", "--suite", "random",
                           "--maps", "0-1", "--agents", "8", "--planner", "pibt", "--jobs", "2", "--backend", "ray",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "pogema_random.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["map_name"][-3:] for r in rows] == ["000", "001"] and {r["refused_moves"] for r in rows} == {"0"}
