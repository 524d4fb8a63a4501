"""`python -m benchmarks.scale` on a tiny configuration: the CSV, the manifest, the plot and the report block."""

import csv
import json
import shutil
from pathlib import Path

import pytest

from warehouse import report

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "maps"


@pytest.fixture
def scale(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `benchmarks` lives
    from benchmarks import scale

    return scale


MARKED = ("type octile\nheight 6\nwidth 10\nmap\n"
          "E........E\n"
          ".S@@@@@@S.\n"
          ".S@@@@@@S.\n"
          "..........\n"
          ".S@@@@@@S.\n"
          "E........E\n")


def _maps(scale, tmp_path: Path) -> Path:
    """A maps folder with the real MovingAI map and a tiny marked stand-in for the LoRR map."""
    maps = tmp_path / "maps"
    maps.mkdir()
    shutil.copy(DATA / scale.MAPS["movingai"], maps / scale.MAPS["movingai"])
    (maps / scale.MAPS["lorr"]).write_text(MARKED)
    return maps


def test_a_tiny_run_writes_what_the_report_renders(scale, tmp_path, capsys):
    maps = _maps(scale, tmp_path)
    out = tmp_path / "docs" / "results" / "scaling"
    assert scale.main(["--cases", "movingai:10;lorr:5", "--planners", "pibt,baseline", "--caps", "baseline=5",
                       "--ticks", "4", "--ticks-lorr", "3", "--maps", str(maps), "--out", str(out)]) == 0
    with open(out / "scale.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["map"], r["planner"], r["robots"], r["ticks"]) for r in rows] == [
        ("movingai", "pibt", "10", "4"), ("lorr", "pibt", "5", "3"), ("lorr", "baseline", "5", "3")]
    for r in rows:
        assert float(r["peak_rss_mib"]) > 10 and float(r["first_tick_ms"]) > 0
        assert float(r["tick_ms_median"]) >= float(r["plan_ms_median"]) >= 0
        assert int(r["bfs_searches"]) > 0 and 0 <= float(r["cache_hit_rate"]) <= 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(report.MANIFEST_KEYS) <= set(manifest) and "benchmarks.scale" in manifest["command"]
    assert (out / "scale.png").read_bytes()[:4] == b"\x89PNG"
    table = report.scaling(tmp_path)
    assert "| MovingAI warehouse-10-20-10-2-1 | plain PIBT | 10 | 4 |" in table
    assert "| LoRR warehouse (500 × 140) | space-time A* | 5 | 3 |" in table
    assert "| movingai | pibt | 10 |" in capsys.readouterr().out  # the printed table


@pytest.mark.parametrize(("argv", "message"), [
    (["--cases", "mars:10"], "--cases: unknown map 'mars'"),
    (["--cases", "movingai:ten"], "--cases: 'ten' in 'movingai:ten' is not a robot count"),
    (["--caps", "baseline"], "--caps: 'baseline' is not PLANNER=ROBOTS"),
])
def test_bad_options_are_refused(scale, argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        scale.main([*argv, "--out", ""])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_add_joins_a_second_run_to_the_table(scale, tmp_path):
    maps = _maps(scale, tmp_path)
    out = tmp_path / "scaling"
    common = ["--ticks", "3", "--ticks-lorr", "3", "--maps", str(maps), "--out", str(out)]
    assert scale.main(["--cases", "movingai:10;lorr:5", "--planners", "pibt", *common]) == 0
    assert scale.main(["--cases", "lorr:5", "--planners", "pibt,gpibt", "--add", *common]) == 0
    with open(out / "scale.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["map"], r["planner"], r["robots"]) for r in rows] == [
        ("movingai", "pibt", "10"), ("lorr", "pibt", "5"), ("lorr", "gpibt", "5")]  # lorr pibt measured again
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"].count("benchmarks.scale") == 2 and "--add" in manifest["command"]
    assert manifest["load"].count(";") == 1


@pytest.mark.parametrize(("policy", "message"), [
    ("movingai", "--policy: expected MAP=FILE"),
    ("mars=x.npz", "--policy: expected MAP=FILE with MAP one of movingai, lorr"),
    ("movingai=/nonexistent/p.npz", "--policy: /nonexistent/p.npz does not exist"),
])
def test_bad_policy_options_are_refused(scale, policy, message, capsys):
    with pytest.raises(SystemExit) as exc:
        scale.main(["--policy", policy, "--out", ""])
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_qtable_runs_on_its_policy_s_layout_and_only_on_that_map(scale, tmp_path):
    from curricula.train import train_policy
    from warehouse.movingai import load_map_layout

    maps = _maps(scale, tmp_path)
    layout = load_map_layout(str(maps / scale.MAPS["lorr"]), scale.placement("lorr", 6))
    policy, _ = train_policy(layout, robots=2, episodes=(20, 20, 20, 20), seed=0)
    policy.save(tmp_path / "p.npz")
    out = tmp_path / "scaling"
    assert scale.main(["--cases", "movingai:10;lorr:4", "--planners", "qtable,pibt", "--ticks", "3",
                       "--ticks-lorr", "5", "--maps", str(maps), "--policy", f"lorr={tmp_path / 'p.npz'}",
                       "--out", str(out)]) == 0
    with open(out / "scale.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["map"], r["planner"], r["robots"]) for r in rows] == [
        ("lorr", "qtable", "4"), ("movingai", "pibt", "10"), ("lorr", "pibt", "4")]
    assert int(rows[0]["ticks"]) == 5 and float(rows[0]["tick_ms_median"]) > 0
