"""benchmarks.train_scale: a smoke run (a short schedule) writes the rows and the manifest the report reads."""

import csv
import json
from pathlib import Path

import pytest

from warehouse.report import train_scale as train_scale_block

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def train_scale(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # the repository root, where `benchmarks` lives
    from benchmarks import train_scale

    return train_scale


def test_a_short_run_writes_runs_stages_and_a_manifest_the_report_reads(train_scale, tmp_path):
    out = tmp_path / "docs" / "results" / "train_scale"
    assert train_scale.main(["--cases", "big_64", "--episodes", "2,2,2,2", "--lifelong-stage", "1",
                             "--eval-episodes", "1", "--out", str(out)]) == 0
    runs = list(csv.DictReader((out / "runs.csv").open()))
    stages = list(csv.DictReader((out / "stages.csv").open()))
    assert [r["case"] for r in runs] == ["big_64"] and runs[0]["robots"] == "50"
    assert runs[0]["schedule"] == "2 2 2 2" and runs[0]["lifelong_episodes"] == "1"
    assert [(s["stage"], s["episodes"], s["robots"]) for s in stages] == [
        ("1", "2", "1"), ("2", "2", "1"), ("3", "2", "1"), ("4", "2", "50"), ("5", "1", "50")]
    assert sum(int(s["agent_steps"]) for s in stages) == int(runs[0]["agent_steps"])
    assert all(int(s["ticks"]) >= 1 for s in stages)
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest) >= {"command", "commit", "date", "load"}
    text = train_scale_block(tmp_path)
    assert "big_64 (64 × 64)" in text and "| 5 | 4 lifelong | 1 | 50 |" in text


def test_unknown_cases_and_bad_options_are_refused(train_scale, capsys):
    with pytest.raises(SystemExit):
        train_scale.main(["--cases", "nowhere", "--out", ""])
    assert "--cases: unknown case(s) nowhere" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train_scale.main(["--cases", "big_64", "--episodes", "1,x", "--out", ""])
    assert "--episodes: expected comma-separated integers" in capsys.readouterr().err
