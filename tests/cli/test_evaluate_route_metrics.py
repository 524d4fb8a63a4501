"""`warehouse evaluate` reports the route metrics, in JSON and in its line of text."""

import json

import pytest

from warehouse.cli import main
from warehouse.path_metrics import METRIC_KEYS


def test_lifelong_json_and_text_carry_the_route_metrics(capsys):
    assert main(["evaluate", "--lifelong", "60", "--planner", "pibt", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(METRIC_KEYS) <= set(data) and data["min_dist"] == 3.0
    assert data["path_length_mean"] > 0 and data["human_distance_min"] >= 1.0
    assert main(["evaluate", "--lifelong", "60", "--planner", "pibt", "--min-dist", "5", "--json"]) == 0
    wider = json.loads(capsys.readouterr().out)
    assert wider["min_dist"] == 5.0 and wider["ticks_near_humans"] >= data["ticks_near_humans"]
    assert main(["evaluate", "--lifelong", "60", "--planner", "pibt"]) == 0
    text = capsys.readouterr().out
    assert "; route: " in text and "turns per delivery" in text and "robot-ticks within 3 of a human" in text
    assert main(["evaluate", "--lifelong", "60", "--planner", "pibt", "--no-route-metrics", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["path_length_mean"] is None


def test_episodes_json_carries_them_unless_turned_off(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "10,10,10,20", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(out), "--episodes", "4", "--json"]) == 0
    measured = json.loads(capsys.readouterr().out)
    assert set(METRIC_KEYS) | {"min_dist"} <= set(measured)
    assert main(["evaluate", str(out), "--episodes", "4", "--json", "--no-route-metrics"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert not set(METRIC_KEYS) & set(plain)
    shared = set(plain) - {"seconds"}
    assert {k: measured[k] for k in shared} == {k: plain[k] for k in shared}


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_a_bad_min_dist_is_refused(capsys, value):
    assert main(["evaluate", "--lifelong", "10", "--planner", "pibt", f"--min-dist={value}"]) == 2
    err = capsys.readouterr().err
    assert "--min-dist: must be a finite number > 0" in err
