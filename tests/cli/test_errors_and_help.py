"""The command line's failure modes (one line, non-zero exit, no traceback) and its help texts."""

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from warehouse import cli
from warehouse.cli import main

WAREHOUSE = [sys.executable, "-m", "warehouse.cli"]


def run(args, env=None, timeout=120):
    return subprocess.run([*WAREHOUSE, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def one_line_error(res, *needles):
    assert res.returncode != 0, res.stdout
    err = res.stderr.strip()
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    out = tmp_path_factory.mktemp("policy") / "p.npz"
    assert main(["train", "--episodes", "3,3,3,3", "--out", str(out), "--quiet"]) == 0
    return out


def test_missing_layout_file(tmp_path):
    res = run(["train", "--layout", str(tmp_path / "missing.txt"), "--out", str(tmp_path / "p.npz")])
    one_line_error(res, "missing.txt", "No such file")
    assert not (tmp_path / "p.npz").exists()


def test_render_to_an_unwritable_place_is_refused_before_work(policy, tmp_path):
    one_line_error(run(["render", str(policy), "--out", "/proc/x.gif"]), "/proc/x.gif", "cannot write")
    one_line_error(run(["render", str(policy), "--out", str(tmp_path / "x.bmp")]), "--out", ".png, .jpg or .gif")
    assert not list(tmp_path.iterdir())


def test_render_frame_past_the_end_is_refused(policy, tmp_path):
    err = one_line_error(run(["render", str(policy), "--out", str(tmp_path / "f.png"), "--frame", "100000"]),
                         "--frame")
    assert "frames (0 to" in err
    assert not (tmp_path / "f.png").exists()


def test_ray_backend_without_ray(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    rc = main(["experiment", "table12", "--seeds", "1", "--scale", "0.001", "--backend", "ray",
               "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "--backend ray: Ray is not installed" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "table12.csv").exists()


def test_serve_with_a_malformed_database_url(tmp_path):
    res = run(["serve", "--port", "1"], env={"WAREHOUSE_DATABASE_URL": "nonsense://x"})
    one_line_error(res, "WAREHOUSE_DATABASE_URL", "nonsense://x")


def test_serve_with_an_unreachable_database_hides_the_password():
    url = "postgresql+psycopg://user:sup3rs3cret@127.0.0.1:9/db"
    res = subprocess.run(
        [sys.executable, "-c",
         "import sys; from api import startup; "
         "from warehouse.cli import main; "
         "orig = startup.wait_for_database; "
         "startup.wait_for_database = lambda url, **kw: orig(url, **{**kw, 'attempts': 2, 'delay': 0.01}); "
         "sys.exit(main(['serve']))"],
        capture_output=True, text=True, timeout=60, env={**os.environ, "WAREHOUSE_DATABASE_URL": url})
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert "Traceback" not in res.stderr
    assert lines[-1].startswith("warehouse serve: error: cannot connect to the database"), res.stderr
    assert "user:***@127.0.0.1:9/db after 2 attempts" in lines[-1]
    assert "sup3rs3cret" not in res.stderr
    assert any("retrying" in line for line in lines[:-1])


@pytest.mark.parametrize(("var", "value", "needle"), [
    ("WAREHOUSE_TICK_RATE_HZ", "fast", "WAREHOUSE_TICK_RATE_HZ"),
    ("WAREHOUSE_MAX_ATTEMPTS", "0", "WAREHOUSE_MAX_ATTEMPTS"),
    ("WAREHOUSE_ENVIRONMENT", "staging", "WAREHOUSE_ENVIRONMENT"),
])
def test_a_bad_setting_names_the_variable(var, value, needle, tmp_path):
    res = run(["serve"], env={var: value, "WAREHOUSE_DATABASE_URL": f"sqlite:///{tmp_path}/never.db"})
    err = one_line_error(res, needle, repr(value))
    assert "tick_rate_hz" not in err.replace("WAREHOUSE_TICK_RATE_HZ", "")
    assert not (tmp_path / "never.db").exists()


def test_version():
    import warehouse

    res = run(["--version"])
    assert res.returncode == 0 and res.stdout.strip() == f"warehouse {warehouse.__version__}"
    from importlib.metadata import version

    assert warehouse.__version__ == version("warehouse-sim")


def _all_parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _all_parsers(sub)


def test_every_option_says_its_default_and_every_subcommand_has_examples():
    parser = cli.build_parser()
    for p in _all_parsers(parser):
        text = p.format_help()
        for action in p._actions:
            if not action.option_strings or isinstance(action, argparse._HelpAction):
                continue
            if action.option_strings == ["--version"] or action.required:
                continue
            helptext = p._get_formatter()._get_help_string(action)
            is_flag = isinstance(action, argparse._StoreTrueAction)
            assert is_flag or "default" in helptext, f"{p.prog} {action.option_strings}: {helptext!r}"
        assert "examples:\n  warehouse" in text, p.prog


def test_strategy_names_are_explained_and_match_the_curricula():
    from curricula.stages import STRATEGY_NAMES

    assert tuple(cli.STRATEGIES) == STRATEGY_NAMES
    text = run(["train", "--help"]).stdout
    for name in STRATEGY_NAMES:
        assert f"\n  {name} " in text


def test_serve_help_lists_every_setting():
    from api.settings import Settings

    text = run(["serve", "--help"]).stdout
    for field in Settings.model_fields:
        assert f"WAREHOUSE_{field.upper()} (default:" in text, field
    assert "uvicorn's log level" in text  # the field's own docstring


def test_help_imports_no_heavy_module():
    code = ("import sys; from warehouse.cli import build_parser; build_parser().format_help(); "
            "heavy = [m for m in ('numpy', 'matplotlib', 'fastapi', 'sqlalchemy', 'pydantic', 'tqdm') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_redirected_training_writes_one_line_per_stage(tmp_path):
    res = run(["train", "--episodes", "3,3,3,3", "--out", str(tmp_path / "p.npz")])
    assert res.returncode == 0, res.stderr
    assert "\r" not in res.stderr
    stage_lines = [line for line in res.stderr.splitlines() if line.startswith("stage ")]
    # the four curriculum stages and the tuned lifelong stage
    assert [line.split(" ")[1] for line in stage_lines] == ["1/5", "2/5", "3/5", "4/5", "5/5"]
    assert Path(tmp_path / "p.npz").exists()


def test_render_writes_jpeg_and_the_asked_frame(policy, tmp_path, capsys):
    from PIL import Image

    assert main(["render", str(policy), "--out", str(tmp_path / "f.jpg"), "--frame", "2"]) == 0
    assert "frame 2 of" in capsys.readouterr().out
    assert Image.open(tmp_path / "f.jpg").format == "JPEG"


def test_python_m_api_fails_the_same_way(tmp_path):
    res = subprocess.run([sys.executable, "-m", "api"], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "WAREHOUSE_TICK_RATE_HZ": "fast",
                              "WAREHOUSE_DATABASE_URL": f"sqlite:///{tmp_path}/never.db"})
    assert res.returncode != 0 and "Traceback" not in res.stderr
    assert res.stderr.strip() == ("python -m api: error: bad setting: WAREHOUSE_TICK_RATE_HZ: Input should be a "
                                  "valid number, unable to parse string as a number (got 'fast')")
