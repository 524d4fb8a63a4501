"""The shared harness of `benchmarks` and `experiments`: timing, CSV and manifest, tables, argument helpers;
and every script starts as ``python -m benchmarks.NAME`` / ``python -m experiments.NAME``."""

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from warehouse.layout import LayoutError

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ("core_speed", "env_floor", "env_throughput", "idle_fleets", "peers", "pibt_lifelong", "route_metrics_cost", "scale", "scaling",
              "service_load", "soak", "train_speed", "batch_intake", "served_scale", "train_scale")
EXPERIMENTS = ("fleet_lifelong", "hard_layouts", "lifelong_stage", "lifelong_variants", "served_rules",
               "stage4_only", "truncations", "fleet_schedule")


@pytest.fixture
def harness(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `benchmarks` lives
    from benchmarks import harness

    return harness


def test_measure_warms_up_then_clocks_each_repeat(harness):
    calls = []
    out = harness.measure(lambda i: calls.append(i) or i * 10, 3, warmup=2)
    assert calls == [0, 0, 0, 1, 2]  # two unclocked warm-up calls, then the repeats by index
    assert out.results == [0, 10, 20]
    assert len(out.wall) == len(out.cpu) == 3 and all(t >= 0 for t in out.wall + out.cpu)
    assert out.best_wall == min(out.wall) and out.median_wall == sorted(out.wall)[1]
    warm = []
    harness.measure(lambda i: i, 1, warmup=1, warmup_fn=lambda: warm.append("w"))
    assert warm == ["w"]
    with pytest.raises(ValueError, match="reps must be at least 1"):
        harness.measure(lambda i: i, 0)
    with pytest.raises(ValueError, match="warmup must not be negative"):
        harness.measure(lambda i: i, 1, warmup=-1)


def test_write_csv_puts_the_manifest_beside_it(harness, tmp_path):
    session = harness.Session(["--reps", "2"], "benchmarks.example")
    rows = [{"a": 1, "b": "x"}, {"a": 2, "b": "y"}]
    path = session.write_csv(tmp_path / "sub" / "example.csv", rows, extra={"steps": 5})
    with open(path) as fh:
        assert list(csv.DictReader(fh)) == [{"a": "1", "b": "x"}, {"a": "2", "b": "y"}]
    manifest = json.loads((tmp_path / "sub" / "example.manifest.json").read_text())
    assert manifest["command"] == "python -m benchmarks.example --reps 2"
    assert manifest["git_commit"] is None or len(manifest["git_commit"].removesuffix("-dirty")) == 40
    assert len(manifest["load_average_start"]) == len(manifest["load_average_end"]) == 3
    assert manifest["date"].endswith("+00:00") and manifest["steps"] == 5
    assert session.write_csv("", rows) is None  # --csv '': nothing written
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["example.csv", "example.manifest.json"]


def test_format_table_and_argument_helpers(harness):
    table = harness.format_table([{"name": "a", "n": 1234, "x": 0.5}, {"name": "b", "n": 5, "x": None}],
                                 formats={"x": ".2f"})
    assert table.splitlines() == ["| name | n | x |", "|---|---:|---:|", "| a | 1,234 | 0.50 |", "| b | 5 |  |"]
    assert harness.format_table([]) == "(no rows)"
    assert harness.positive_int("3") == 3
    for bad, message in (("0", "must be at least 1, got 0"), ("two", "expected a whole number, got 'two'")):
        with pytest.raises(argparse.ArgumentTypeError, match=message):
            harness.positive_int(bad)
    assert harness.read_layout("pockets_21").name == "pockets_21"
    with pytest.raises(LayoutError, match="--layout: 'nowhere_99' is neither a built-in layout"):
        harness.read_layout("nowhere_99", "--layout")


@pytest.mark.parametrize("module", [f"benchmarks.{n}" for n in BENCHMARKS] + [f"experiments.{n}" for n in EXPERIMENTS])
def test_every_script_starts_as_a_module_from_the_root(module):
    out = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: ")
    path = ROOT / (module.replace(".", "/") + ".py")
    assert "sys.path" not in path.read_text(), f"{path}: edits sys.path"


def test_env_throughput_writes_its_rows_and_manifest(tmp_path):
    target = tmp_path / "et.csv"
    out = subprocess.run([sys.executable, "-m", "benchmarks.env_throughput", "--steps", "300", "--reps", "1",
                          "--only", "21x21-3", "--flat", "--csv", str(target)],
                         capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(target) as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["config"], r["kind"]) for r in rows] == [("21x21-3", "core"), ("21x21-3", "env"),
                                                        ("21x21-3", "env_flat")]
    # the same draws and seed: every kind plays the same episodes
    assert len({(r["agent_steps"], r["episodes"]) for r in rows}) == 1
    assert all(float(r["agent_steps_per_s"]) > 0 for r in rows) and rows[1]["adapter_overhead"] != ""
    manifest = json.loads((tmp_path / "et.manifest.json").read_text())
    assert manifest["command"].startswith("python -m benchmarks.env_throughput --steps 300")
    assert manifest["env_skipped"] is None
