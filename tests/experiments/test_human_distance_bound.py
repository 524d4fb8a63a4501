"""experiments.human_distance_bound: the space-time values, the allocation ceiling, one recorded run."""

import csv
import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warehouse.layout import resolve_layout

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # `experiments` is a folder of the checkout, not an installed package
    sys.path.insert(0, str(ROOT))
from experiments import human_distance_bound as hb  # noqa: E402
from experiments import priority_tradeoff as pt  # noqa: E402


def _line(n: int) -> np.ndarray:
    """Incoming moves of a 1 x n corridor (left, right, wait; the sentinel n for none), as `warehouse.planners.detour.wait_moves`."""
    moves = np.full((n, 5), n, np.int64)
    for c in range(n):
        moves[c, 0] = c - 1 if c > 0 else n
        moves[c, 1] = c + 1 if c < n - 1 else n
        moves[c, 4] = c
    return moves


def _brute(field: np.ndarray, t0: int, start: int, end: int, horizon: int) -> list[float]:
    n = field.shape[1]
    out = []
    for t in range(horizon + 1):
        best = -np.inf
        for steps in itertools.product((-1, 0, 1), repeat=t):
            cells, c = [], start
            for s in steps:
                c += s
                if not 0 <= c < n:
                    break
                cells.append(c)
            else:
                if c == end:
                    best = max(best, sum(field[t0 + 1 + i, x] for i, x in enumerate(cells)))
        out.append(best)
    return out


def test_trip_values_are_the_best_path_sums_of_every_length():
    rng = np.random.default_rng(3)
    field = rng.uniform(0, 5, size=(12, 5))
    got = hb.trip_values(_line(5), field, 2, 1, 3, 7)
    want = _brute(field, 2, 1, 3, 7)
    assert got[:2].tolist() == [-np.inf, -np.inf]  # three cells away: no path of 0 or 1 ticks
    assert np.allclose(got[2:], want[2:])
    assert got.tolist()[2] == pytest.approx(field[3, 2] + field[4, 3])


def test_without_foresight_a_robot_matches_the_best_path_when_people_stand_still_and_falls_short_when_they_move():
    rng = np.random.default_rng(7)
    still = np.repeat(rng.uniform(0, 5, size=(1, 6)), 12, axis=0)
    assert hb.replanned(_line(6), still, 1, 0, 4, 8) == pytest.approx(hb.trip_values(_line(6), still, 1, 0, 4, 8)[8])
    moving = rng.uniform(0, 5, size=(12, 6))
    got = hb.replanned(_line(6), moving, 1, 0, 4, 8)
    assert got <= hb.trip_values(_line(6), moving, 1, 0, 4, 8)[8] + 1e-9  # foresight can only help
    with pytest.raises(ValueError, match="no path from 0 to 4 in 3 ticks"):
        hb.replanned(_line(6), moving, 1, 0, 4, 3)


def _best_allocation(values, rest_sum, rest_ticks, budget):
    best = -np.inf
    for ts in itertools.product(*(range(v.shape[0]) for v in values)):
        if sum(ts) <= budget and all(np.isfinite(v[t]) for v, t in zip(values, ts, strict=True)):
            best = max(best, (rest_sum + sum(v[t] for v, t in zip(values, ts, strict=True))) / (rest_ticks + sum(ts)))
    return best


def test_the_ceiling_bounds_every_allocation_and_is_close_to_the_best():
    rng = np.random.default_rng(5)
    field = rng.uniform(0, 6, size=(30, 6))
    values = [hb.trip_values(_line(6), field, t0, a, b, 6) for t0, a, b in ((0, 0, 3), (4, 5, 2), (9, 1, 1))]
    for budget in (6, 9, 14):
        best = _best_allocation(values, 20.0, 8, budget)
        got = hb.ceiling(values, 20.0, 8, budget)
        assert got >= best - 1e-6
        assert got <= best + 0.15  # the duality gap of a three-trip allocation is small
    assert hb.ceiling(values, 20.0, 8, 6) <= hb.ceiling(values, 20.0, 8, 14) + 1e-9


def test_a_recorded_run_is_the_studys_run_and_its_ceilings_fall_with_the_throughput_kept():
    row = hb.run_one("default", "pibt", 1, 120)
    layout = resolve_layout("default")
    study = pt.measure(layout, None, "pibt", 120, 1, pt.priority_sets()["length"])
    assert row["human_distance_mean"] == pytest.approx(study["human_distance_mean"], abs=1e-4)
    assert row["trips"] > 0
    ceilings = [row[f"ceiling_kept_{k:g}"] for k in hb.KEPT]
    assert ceilings[0] >= row["human_distance_mean"] - 1e-4  # the fleet's own routes are one allocation
    assert ceilings == sorted(ceilings)
    assert 0.0 <= row["kept_at_goal"] <= 1.0


def test_the_cli_writes_its_csv_plot_and_manifest_and_checks_its_options(tmp_path):
    done = subprocess.run([sys.executable, "-m", "experiments.human_distance_bound", "--out", str(tmp_path),
                           "--layouts", "default", "--planners", "pibt", "--seeds", "1", "--ticks", "60"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "bound.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["layout"], r["planner"], r["seed"]) for r in rows] == [("default", "pibt", "0")]
    assert (tmp_path / "bound.png").stat().st_size > 0
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"].startswith("python -m experiments.human_distance_bound --out")
    bad = subprocess.run([sys.executable, "-m", "experiments.human_distance_bound", "--out", str(tmp_path),
                          "--planners", "qtable"], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert bad.returncode == 2 and "--planners: 'qtable' is not a planner that runs without a policy" in bad.stderr
