"""experiments.priority_tradeoff on a tiny budget: the sets, one measured run, the files it writes."""

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

from warehouse.layout import resolve_layout
from warehouse.route import Priorities

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("priority_tradeoff", ROOT / "experiments" / "priority_tradeoff.py")
assert _spec is not None and _spec.loader is not None
pt = importlib.util.module_from_spec(_spec)
sys.modules["priority_tradeoff"] = pt
_spec.loader.exec_module(pt)


def _row(layout, label, seed, ticks, planner):
    """A made-up row of `run_one` (the study's plumbing, not its figures)."""
    return {"layout": layout, "set": label, "k_d": 0.5, "k_s": 0.0, "k_t": 0.0, "seed": seed, "robots": 3,
            "humans": 2, "ticks": ticks, "planner": planner, "deliveries": 5, "deliveries_per_100": 5.0,
            "path_length_mean": 30.0, "turns_per_delivery": 10.0, "human_distance_mean": 5.0,
            "human_distance_min": 1.0, "ticks_near_humans": 10, "obstacle_distance_mean": 2.0, "train_seconds": 0.0}


def test_the_sets_are_the_study_and_the_curve():
    sets = pt.priority_sets()
    assert sets["none"] is None
    assert sets["length"] == Priorities(0.5, 0.0, 0.0, 3.0, 10, pt.HUMAN_WEIGHT)
    assert sets["length+energy"].energy > 0 and sets["length+energy"].safety == 0
    assert sets["length+safety"].safety > 0 and sets["length+safety"].energy == 0
    assert sets["all three"].safety > 0 and sets["all three"].energy > 0
    assert [sets[f"safety {k:g}"].safety for k in pt.SAFETY_CURVE if k != pt.WEIGHTS["safety"]] == [
        k for k in pt.SAFETY_CURVE if k != pt.WEIGHTS["safety"]]
    assert not set(pt.TUNING) & set(pt.REPORTED)  # the weights are never chosen on a reported layout
    clear = sets["length+clearance"]
    assert clear.human_reach == pt.REACH > clear.min_dist and clear.safety == sets["length+safety"].safety
    assert [sets[f"clearance {r:g}"].reach for r in pt.REACH_TUNING] == list(pt.REACH_TUNING)
    assert pt.REACH in pt.REACH_TUNING
    assert all(sets[name].human_reach is None for name in ("length", "length+energy", "length+safety", "all three"))
    detour = sets["length+detour"]
    assert detour.human_detour == pt.DETOUR and detour.safety == 0 and detour.energy == 0
    assert [sets[f"detour {b:g}"].human_detour for b in pt.DETOUR_BUDGETS] == list(pt.DETOUR_BUDGETS)
    assert pt.DETOUR in pt.DETOUR_BUDGETS and not set(pt.DETOUR_TUNING) & set(pt.REPORTED)
    assert all(sets[name].human_detour is None for name in ("length", "length+safety", "length+clearance"))


def test_the_detour_price_is_the_runs_and_restored_after_it(tmp_path, monkeypatch):
    from warehouse.planners import detour

    seen = []

    def fake_run(layout, label, priorities, seed, ticks, planner):
        seen.append(detour.DETOUR_PRICE)
        return _row(layout, label, seed, ticks, planner)

    monkeypatch.setattr(pt, "run_one", fake_run)
    before = detour.DETOUR_PRICE
    assert pt.main(["--out", str(tmp_path), "--layouts", "default", "--seeds", "1", "--sets", "detour 1.5",
                    "--planner", "pibt", "--detour-price", "7"]) == 0
    assert seen == [7.0] and before == detour.DETOUR_PRICE
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["detour_price"] == 7.0 and manifest["command"].endswith("--detour-price 7")
    for bad in ("-1", "nan", "inf"):
        with pytest.raises(SystemExit):
            pt.main(["--out", str(tmp_path), "--detour-price", bad])
    assert before == detour.DETOUR_PRICE


def test_a_detour_run_records_its_budget_and_price():
    from warehouse.planners import detour

    row = pt.run_one("default", "length+detour", pt.priority_sets()["length+detour"], 0, 60, "pibt")
    assert row["detour"] == pt.DETOUR and row["detour_price"] == detour.DETOUR_PRICE and row["deliveries"] > 0
    plain = pt.run_one("default", "length", pt.priority_sets()["length"], 0, 60, "pibt")
    assert plain["detour"] == "" and plain["detour_price"] == ""


def test_measure_counts_the_deliveries_of_the_world_loop():
    from curricula.train import train_policy

    layout = resolve_layout("default")
    policy, _ = train_policy(layout, "tl-cl", (20, 20, 20, 20), lifelong_episodes=2,
                             priorities=Priorities(0.5, 0.5, 0.0))
    row = pt.measure(layout, policy, "qtable", 60, 0)
    assert row["robots"] == 3 and row["humans"] == 2
    assert row["deliveries_per_100"] == pytest.approx(100.0 * row["deliveries"] / 60)
    assert row["human_distance_min"] is not None and row["human_distance_min"] <= row["human_distance_mean"]


def test_main_writes_the_csv_manifest_and_plot(tmp_path, monkeypatch):
    calls = []

    def fake_run(layout, label, priorities, seed, ticks, planner):
        calls.append((layout, label, seed))
        ks = priorities.safety if priorities else 0.0
        return {"layout": layout, "set": label, "k_d": 0.5, "k_s": ks, "k_t": 0.0, "seed": seed, "robots": 3,
                "humans": 2, "ticks": ticks, "planner": planner, "deliveries": 5, "deliveries_per_100": 5.0 - ks,
                "path_length_mean": 30.0, "turns_per_delivery": 10.0, "human_distance_mean": 5.0 + ks,
                "human_distance_min": 1.0, "ticks_near_humans": 10, "obstacle_distance_mean": 2.0,
                "train_seconds": 0.1}

    monkeypatch.setattr(pt, "run_one", fake_run)
    out = tmp_path / "study"
    assert pt.main(["--out", str(out), "--layouts", "default", "--seeds", "1", "--ticks", "10",
                    "--sets", "length,length+safety,safety 2"]) == 0
    assert calls == [("default", "length", 0), ("default", "length+safety", 0), ("default", "safety 2", 0)]
    rows = list(csv.DictReader((out / "priority_tradeoff.csv").open()))
    assert [r["set"] for r in rows] == ["length", "length+safety", "safety 2"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["weights_chosen_on"] == list(pt.TUNING) and "--sets" in manifest["command"]
    assert (out / "tradeoff.png").stat().st_size > 1000
    with pytest.raises(SystemExit):
        pt.main(["--out", str(out), "--sets", "fastest"])


def test_an_untrained_planner_takes_the_sets_priorities_as_route_costs():
    layout = resolve_layout("default")
    sets = pt.priority_sets()
    plain = pt.run_one("default", "length", sets["length"], 0, 80, "pibt")
    energy = pt.run_one("default", "length+energy", sets["length+energy"], 0, 80, "pibt")
    assert plain["train_seconds"] < 5 and plain["robots"] == len(layout.robot_starts)
    assert energy["turns_per_delivery"] != plain["turns_per_delivery"] or energy["deliveries"] != plain["deliveries"]


def test_seeds_for_overrides_the_seed_count_per_layout_and_is_checked(tmp_path, monkeypatch):
    calls = []
    def fake_run(layout, label, priorities, seed, ticks, planner):
        calls.append((layout, seed))
        return _row(layout, label, seed, ticks, planner)

    monkeypatch.setattr(pt, "run_one", fake_run)
    assert pt.main(["--out", str(tmp_path), "--layouts", "default,aisles_31", "--seeds", "1", "--seeds-for",
                    "aisles_31=2", "--sets", "length", "--planner", "pibt"]) == 0
    assert calls == [("default", 0), ("aisles_31", 0), ("aisles_31", 1)]
    with pytest.raises(SystemExit):
        pt.main(["--out", str(tmp_path), "--seeds-for", "aisles_31=0"])


def test_reference_cells_leave_the_fleet_as_it_is_and_are_measured():
    layout = resolve_layout("default")
    free = [i for i in range(layout.n_cells) if not layout.shelf_mask[i]]
    ends = [layout.index(c) for c in (*layout.desks, *layout.goals)]
    plain = pt.measure(layout, None, "pibt", 80, 1, pt.priority_sets()["length"])
    both = pt.measure(layout, None, "pibt", 80, 1, pt.priority_sets()["length"], {"free": free, "endpoints": ends})
    assert {k: both[k] for k in plain} == plain  # the fleet and its figures are untouched
    assert both["free_human_distance_mean"] > 0 and both["endpoints_human_distance_mean"] > 0
    assert both["free_human_distance_mean"] != both["endpoints_human_distance_mean"]


def test_the_reference_study_writes_its_csv_and_manifest(tmp_path):
    import subprocess

    done = subprocess.run([sys.executable, "-m", "experiments.human_reference", "--out", str(tmp_path), "--layouts",
                           "default", "--planners", "pibt", "--sets", "length", "--seeds", "1", "--ticks", "40"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "reference.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["layout"], r["planner"], r["set"], r["seed"]) for r in rows] == [("default", "pibt", "length", "0")]
    assert float(rows[0]["free_human_distance_mean"]) > 0
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"].startswith("python -m experiments.human_reference --out")
    bad = subprocess.run([sys.executable, "-m", "experiments.human_reference", "--out", str(tmp_path), "--sets",
                          "nope"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "--sets: unknown set 'nope'" in bad.stderr
