"""What a newcomer runs into first: layout names everywhere, `| head`, the kernel cache and its notice,
the demo's database next to a running server, the demo's learning curve, help defaults that match the
run, and evaluate's counters in words."""

import json
import os
import re
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from warehouse.cli import COMPILE_NOTICE, build_parser, main
from warehouse.layout import builtin_layout, builtin_layouts, default_layout, resolve_layout

WAREHOUSE = [sys.executable, "-m", "warehouse.cli"]


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    out = tmp_path_factory.mktemp("policy") / "p.npz"
    assert main(["train", "--episodes", "3,3,3,3", "--lifelong-stage", "0", "--out", str(out), "--quiet"]) == 0
    return out


# ----------------------------------------------------------------------- a. built-in layout names
def test_layout_list_has_one_line_per_builtin_layout(capsys):
    assert main(["layout", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == builtin_layouts()
    pockets = builtin_layout("pockets_21")
    line = next(line for line in lines if line.startswith("pockets_21 "))
    assert f"{pockets.height}x{pockets.width}" in line
    assert f"{len(pockets.robot_starts)} robots" in line and f"{len(pockets.desks)} desks" in line
    assert f"{len(pockets.goals)} goals" in line


def test_layout_show_and_check_take_a_builtin_name(capsys):
    assert main(["layout", "show", "default"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(default_layout().text + "\n") and "default: 21 rows x 21 columns" in out
    assert main(["layout", "check", "pockets_21"]) == 0
    assert capsys.readouterr().out.startswith("ok: pockets_21:")
    assert main(["layout", "show", "pockets_22"]) == 2
    err = capsys.readouterr().err
    assert "'pockets_22' is neither a built-in layout (" in err and "pockets_21" in err


def test_train_and_evaluate_take_a_builtin_name(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--layout", "pockets_21", "--episodes", "2,2,2,2", "--lifelong-stage", "0",
                 "--out", str(out), "--quiet"]) == 0
    assert "layout pockets_21 (21x21)" in capsys.readouterr().out
    assert main(["evaluate", str(out), "--episodes", "2", "--layout", "pockets_21"]) == 0
    assert "2 greedy episodes" in capsys.readouterr().out
    assert main(["evaluate", str(out), "--episodes", "2", "--layout", "default"]) == 2
    assert "layout" in capsys.readouterr().err  # trained on pockets_21, checked against default


def test_a_path_like_name_is_read_as_a_file(tmp_path):
    with pytest.raises(ValueError, match="No such file"):
        resolve_layout(str(tmp_path / "missing.txt"))
    assert resolve_layout("pockets_21").text == builtin_layout("pockets_21").text


# ----------------------------------------------------------------------- b. a closed pipe
def test_show_into_a_closed_pipe_is_quiet():
    read, write = os.pipe()
    os.close(read)  # as `| head -1` does once it has its line
    try:
        res = subprocess.run([*WAREHOUSE, "layout", "show", "big_64"], stdout=write, stderr=subprocess.PIPE,
                             text=True, timeout=60)
    finally:
        os.close(write)
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""


# ----------------------------------------------------------------------- c. one kernel cache
def _cache_dir_seen(env):
    code = "import warehouse.core; from numba.core import config; print(config.CACHE_DIR)"
    clean = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**clean, **env}).stdout.strip()


def test_the_kernel_cache_lives_under_the_user_cache(tmp_path):
    from warehouse import _core_digest

    digest = _core_digest()
    assert len(digest) == 12
    assert _cache_dir_seen({"XDG_CACHE_HOME": str(tmp_path / "xdg")}) == str(tmp_path / "xdg" / "warehouse" / "numba" / digest)
    assert _cache_dir_seen({"HOME": str(tmp_path)}) == str(tmp_path / ".cache" / "warehouse" / "numba" / digest)
    assert _cache_dir_seen({"NUMBA_CACHE_DIR": str(tmp_path / "own"),
                            "XDG_CACHE_HOME": str(tmp_path / "xdg")}) == str(tmp_path / "own")


def test_the_makefile_leaves_the_cache_folder_to_the_package():
    from pathlib import Path

    makefile = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    assert not re.search(r"^\s*(export\s+)?NUMBA_CACHE_DIR\s*\??=", makefile, re.MULTILINE)


@pytest.mark.slow  # compiles every kernel into an empty cache (a minute or two)
def test_the_compile_notice_shows_on_the_first_run_only(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = []
    for k in range(2):
        res = subprocess.run([*WAREHOUSE, "train", "--episodes", "1,1,1,1", "--lifelong-stage", "0", "--quiet",
                              "--out", str(tmp_path / f"p{k}.npz")], capture_output=True, text=True, env=env,
                             timeout=900)
        assert res.returncode == 0, res.stderr
        runs.append(res.stderr)
    notice = [line for line in runs[0].splitlines() if line.startswith(COMPILE_NOTICE)]
    assert len(notice) == 1 and " done in " in notice[0] and str(tmp_path / "cache") in notice[0]
    assert COMPILE_NOTICE not in runs[1]
    assert any((tmp_path / "cache").rglob("*.nbi"))


# ----------------------------------------------------------------------- d. the demo and a running server
def test_the_demo_refuses_a_database_a_server_holds(tmp_path, capsys):
    from api.server import free_port
    from warehouse.cli.serve import DatabaseInUse, lock_file, replacing, serving

    out = tmp_path / "demo"
    db = out / "demo.db"
    server = subprocess.Popen([*WAREHOUSE, "serve", "--port", str(free_port()), "--database-url", f"sqlite:///{db}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (db.exists() and lock_file(db.resolve()).exists()
                   and "warehouse serve" in lock_file(db.resolve()).read_text()):
            assert server.poll() is None, server.stderr.read() if server.stderr else ""
            assert time.monotonic() < deadline, "the server did not start"
            time.sleep(0.2)
        before = db.stat().st_ino
        assert main(["demo", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("warehouse demo: error: ")
        assert str(db.resolve()) in err and f"pid {server.pid}" in err and "warehouse serve" in err
        assert db.exists() and db.stat().st_ino == before
        assert not (out / "policy.npz").exists()  # refused before any work
    finally:
        server.terminate()
        server.wait(30)
    # The lock went with the server (nothing stale is left); while the demo holds it, serve refuses.
    with replacing(db.resolve()), pytest.raises(DatabaseInUse, match="warehouse demo"), serving(db.resolve()):
        pass


# ----------------------------------------------------------------------- e. the learning curve
def _stage(stage, n, success, throughput, lifelong=False):
    return SimpleNamespace(spec=SimpleNamespace(stage=stage, lifelong=lifelong, episodes=n),
                           success=np.full(n, success), throughput=np.full(n, throughput))


def test_the_learning_curve_puts_the_lifelong_stage_on_its_own_axis():
    import matplotlib.pyplot as plt

    from curricula.experiments import moving_mean
    from warehouse.demo import STAGE_NAMES, learning_curve_figure

    stages = [_stage(1, 20, 0.9, 0.0), _stage(2, 20, 0.8, 0.0), _stage(3, 20, 0.7, 0.0), _stage(4, 30, 0.6, 0.0),
              _stage(4, 15, 0.0, 7.5, lifelong=True)]
    stages[-1].throughput = np.linspace(5.0, 9.0, 15)
    fig = learning_curve_figure(stages)
    try:
        success_ax, lifelong_ax = fig.axes
        assert "success" in success_ax.get_ylabel() and "deliveries per 100 ticks" in lifelong_ax.get_ylabel()
        assert [t.get_text() for t in success_ax.texts] == [f"stage {k} ({STAGE_NAMES[k]})" for k in (1, 2, 3, 4)] \
            + ["lifelong"]
        # The success axis holds the four curriculum stages only: no segment at success 0.0.
        success_lines = [line for line in success_ax.get_lines() if len(line.get_xdata()) > 2]
        assert len(success_lines) == 4 and min(min(line.get_ydata()) for line in success_lines) > 0.5
        (lifelong_line,) = lifelong_ax.get_lines()
        assert list(lifelong_line.get_xdata()) == list(range(91, 106))
        assert np.allclose(lifelong_line.get_ydata(), moving_mean(stages[-1].throughput))
    finally:
        plt.close(fig)


# ----------------------------------------------------------------------- f. help defaults = the printed run
def _train_help():
    import argparse

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return " ".join(sub.choices["train"].format_help().split())


def _printed_configuration(monkeypatch, capsys, tmp_path, argv):
    """The configuration line `warehouse train` prints before training (training itself stopped)."""
    import curricula.train

    class Stop(Exception):
        pass

    def stop(*_args, **_kwargs):
        raise Stop

    monkeypatch.setattr(curricula.train, "train_policy", stop)
    with pytest.raises(Stop):
        main(["train", "--out", str(tmp_path / "unused.npz"), *argv])
    return capsys.readouterr().err.strip().splitlines()[-1]


@pytest.mark.parametrize("config", ["tuned", "tuned4", "faithful"])
def test_train_help_states_the_defaults_the_run_prints(monkeypatch, capsys, tmp_path, config):
    text = _train_help()
    line = _printed_configuration(monkeypatch, capsys, tmp_path, [] if config == "tuned" else ["--config", config])
    schedule = re.search(r"tl-cl (\d+(?:,\d+)+), times", text).group(1)
    assert f"schedule {schedule} (thesis)" in line
    init = re.search(r"initialisation of the first stage \(default: (\S+), on every map\)", text).group(1)
    assert f"init {init} (default)" in line
    robots = int(re.search(r"shared when stage 4 trains more than (\d+) robots", text).group(1))
    assert len(default_layout().robot_starts) <= robots and "one table per robot (default)" in line
    lifelong = re.search(r"default: tuned (\d+) episodes at alpha ([0-9.]+), times (\d+) / robots for one table "
                         r"shared by more than \3 robots; tuned4 and faithful none", text)
    if config == "tuned":
        wait_cost = re.search(r"reward subtracted per wait in training \(default: ([0-9.]+),", text).group(1)
        assert f"wait cost {wait_cost} (default)" in line
        assert f"lifelong stage {lifelong.group(1)} episodes at alpha {lifelong.group(2)} (default:" in line
    else:
        assert "no lifelong stage (configuration)" in line and "wait cost" not in line


# ----------------------------------------------------------------------- g. evaluate's counters in words
def test_evaluate_verbose_explains_each_counter(policy, capsys):
    assert main(["evaluate", str(policy), "--episodes", "5", "--json", "--give-way", "0"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert main(["evaluate", str(policy), "--episodes", "5"]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 1
    assert main(["evaluate", str(policy), "--episodes", "5", "--verbose", "--give-way", "0"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 5
    explained = dict(zip(("loops broken", "waits broken", "gave way", "held back"), lines[1:], strict=True))
    for name, key in (("loops broken", "loops_broken"), ("waits broken", "waits_broken"), ("held back", "held_back")):
        assert explained[name].strip().startswith(f"{name} {data[key]}: times a robot"), explained[name]
    assert f"--loop-break {data['loop_break']})" in explained["loops broken"]
    assert f"--wait-break {data['wait_break']})" in explained["waits broken"]
    assert explained["gave way"].strip() == "gave way 0: the rule is off (--give-way 0)"


def test_evaluate_help_states_the_greedy_defaults_the_run_uses(policy, capsys):
    import argparse

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = " ".join(sub.choices["evaluate"].format_help().split("\noptions:\n", 1)[1].split())
    assert main(["evaluate", str(policy), "--episodes", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for option, key in (("wait-break", "wait_break"), ("give-way", "give_way"), ("hold-back", "hold_back")):
        shown = re.search(rf"--{option} [A-Z] .*?\(default: (\d+)\)", text)
        assert shown is not None and int(shown.group(1)) == data[key], option
    loop = re.search(r"0: plain greedy play \(default: (\d+) for a policy with the wait action", text)
    assert int(loop.group(1)) == data["loop_break"]  # the fixture's policy has the wait action
