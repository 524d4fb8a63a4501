"""Defaults from the map: the schedule follows the longest route (warehouse.limits.schedule_scale)."""

import math

import pytest

from curricula.stages import THESIS_SCHEDULES, make_strategy
from curricula.train import default_schedule, train_policy
from warehouse.cli import main
from warehouse.layout import default_layout, load_layout, parse_layout
from warehouse.limits import REFERENCE_ROUTE, longest_route, map_schedule, schedule_scale
from warehouse.policy import load_policy

# One robot, a desk at one end of a 1-wide corridor and the goal at the other: L = 1 + 2 * 34 = 69.
CORRIDOR = "RD" + "." * 33 + "G"


def test_the_default_layout_keeps_the_thesis_schedule():
    lay = default_layout()
    assert longest_route(lay).steps == REFERENCE_ROUTE == 47
    assert schedule_scale(lay) == 1.0
    for name, sched in THESIS_SCHEDULES.items():
        strat, source, factor = default_schedule(lay, name)
        assert (strat.schedule, source, factor) == (sched, "thesis", 1.0)


@pytest.mark.parametrize("name", ["cross_41", "big_64"])
def test_larger_maps_scale_every_stage_by_the_route_ratio(name):
    lay = load_layout(f"warehouse/layouts/{name}.txt")
    route = longest_route(lay).steps
    strat, source, factor = default_schedule(lay, "tl-cl")
    assert factor == pytest.approx(route / 47) and factor > 2
    assert strat.schedule == tuple(math.ceil(e * route / 47) for e in (900, 1400, 1800, 1900))
    assert source == f"map: thesis schedule x max(1, L / 47), L = {route}: x{route / 47:.2f}"
    assert [s.entry for s in strat.stages] == [s.entry for s in make_strategy("tl-cl").stages]


def test_given_episodes_override_the_map():
    lay = load_layout("warehouse/layouts/big_64.txt")
    strat, source, factor = default_schedule(lay, "tl-cl", (10, 20, 30, 40))
    assert (strat.schedule, source, factor) == ((10, 20, 30, 40), "--episodes", 1.0)
    assert map_schedule((100,), default_layout()) == ((100,), 1.0)


def test_fewer_stage4_robots_mean_shorter_routes():
    lay = load_layout("warehouse/layouts/big_64.txt")
    assert schedule_scale(lay, robots=1) <= schedule_scale(lay)


def test_policy_records_which_rule_chose_what():
    lay = parse_layout(CORRIDOR)
    assert longest_route(lay).steps == 69
    policy, result = train_policy(lay, "rl", seed=0)
    meta = policy.metadata
    assert meta["schedule"] == [math.ceil(6000 * 69 / 47)] == [len(result.stages[0].success)]
    assert meta["schedule_source"] == "map: thesis schedule x max(1, L / 47), L = 69: x1.47"
    assert meta["schedule_scale"] == round(69 / 47, 4) and meta["init_source"] == "default"
    small, _ = train_policy(default_layout(), "tl-cl", (3, 3, 3, 3), seed=0)
    assert (small.metadata["schedule_source"], small.metadata["schedule_scale"]) == ("--episodes", 1.0)


def test_train_prints_the_rule_and_init_override_is_recorded(tmp_path, capsys):
    lay = tmp_path / "corridor.txt"
    lay.write_text(CORRIDOR + "\n")
    out = tmp_path / "p.npz"
    assert main(["train", "--layout", str(lay), "--strategy", "rl", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "schedule 8809 (map: thesis schedule x max(1, L / 47), L = 69: x1.47), init zeros (default)" in text
    assert main(["train", "--layout", str(lay), "--strategy", "rl", "--episodes", "50", "--init", "shortest-path",
                 "--out", str(out), "--quiet"]) == 0
    assert "schedule 50 (--episodes), init shortest-path (--init)" in capsys.readouterr().out
    meta = load_policy(out).metadata
    assert (meta["schedule"], meta["init_source"], meta["hyperparameters"]["init"]) == ([50], "--init", "shortest-path")
