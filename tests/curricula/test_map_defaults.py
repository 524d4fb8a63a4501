"""Defaults from the map: the schedule follows the longest route (warehouse.limits.schedule_scale)."""

import math
from dataclasses import replace

import pytest

from curricula.stages import THESIS_SCHEDULES, make_strategy
from curricula.train import (
    default_schedule,
    default_table_sharing,
    default_wait_cost,
    train_policy,
)
from warehouse.cli import main
from warehouse.layout import default_layout, load_layout, parse_layout
from warehouse.limits import (
    REFERENCE_ROUTE,
    SHARED_TABLE_ROBOTS,
    longest_route,
    map_schedule,
    schedule_scale,
    shares_table,
)
from warehouse.policy import load_policy
from warehouse.qlearning import QLearningConfig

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


# ----------------------------------------------------------------------- table sharing from the fleet
# Nine robots (one more than warehouse.limits.SHARED_TABLE_ROBOTS) on a 4×9 floor: L = 29, thesis schedule.
NINE = "DDD......\nRRRRRRRRR\n.........\nG.......G\n"


def test_stage4_shares_one_table_above_eight_robots():
    big = load_layout("warehouse/layouts/big_64.txt")
    assert shares_table(big) and SHARED_TABLE_ROBOTS == 8
    assert not shares_table(big, robots=8) and shares_table(big, robots=9)
    for name in ("cross_41", "aisles_31", "movingai_warehouse"):  # 8, 6 and 8 robots: one table each, as before
        assert not shares_table(load_layout(f"warehouse/layouts/{name}.txt"))
    assert not shares_table(default_layout())
    hp, source = default_table_sharing(big, QLearningConfig())
    assert hp.shared_table and source == "map: one table when stage 4 trains more than 8 robots, 50 robots"
    assert default_table_sharing(default_layout(), QLearningConfig()) == (QLearningConfig(), "default")


def test_sharing_overrides():
    big = load_layout("warehouse/layouts/big_64.txt")
    hp, source = default_table_sharing(big, QLearningConfig(), shared_table=False)
    assert (hp.shared_table, source) == (False, "--no-shared-table")
    hp, source = default_table_sharing(default_layout(), QLearningConfig(), shared_table=True)
    assert (hp.shared_table, source) == (True, "--shared-table")
    hp, source = default_table_sharing(default_layout(), QLearningConfig(shared_table=True))
    assert (hp.shared_table, source) == (True, "hyperparameters")


def test_policy_records_table_sharing():
    lay = parse_layout(NINE)
    policy, result = train_policy(lay, "tl-cl", (3, 3, 3, 3), seed=0)
    meta = policy.metadata
    assert policy.q_tables.shape[0] == 1 and result.stages[-1].robots == 9
    assert meta["shared_table"] is True and meta["hyperparameters"]["shared_table"] is True
    assert meta["shared_table_source"] == "map: one table when stage 4 trains more than 8 robots, 9 robots"
    own, _ = train_policy(lay, "tl-cl", (3, 3, 3, 3), seed=0, shared_table=False)
    assert own.q_tables.shape[0] == 9
    assert (own.metadata["shared_table"], own.metadata["shared_table_source"]) == (False, "--no-shared-table")
    small, _ = train_policy(default_layout(), "tl-cl", (3, 3, 3, 3), seed=0)
    assert small.q_tables.shape[0] == 3
    assert (small.metadata["shared_table"], small.metadata["shared_table_source"]) == (False, "default")


def nine_robot_train(tmp_path):
    """`warehouse train` arguments for the 9-robot layout `NINE`, and the policy file they write."""
    lay = tmp_path / "nine.txt"
    lay.write_text(NINE)
    out = tmp_path / "p.npz"
    return ["train", "--layout", str(lay), "--episodes", "2,2,2,2", "--out", str(out), "--quiet"], out


def test_train_prints_the_sharing_rule_and_the_override(tmp_path, capsys):
    args, out = nine_robot_train(tmp_path)
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "one shared table (map: one table when stage 4 trains more than 8 robots, 9 robots)" in text
    assert load_policy(out).q_tables.shape[0] == 1
    assert main(args + ["--no-shared-table"]) == 0
    assert "one table per robot (--no-shared-table)" in capsys.readouterr().out
    meta = load_policy(out).metadata
    assert (meta["shared_table"], meta["shared_table_source"]) == (False, "--no-shared-table")
    assert load_policy(out).q_tables.shape[0] == 9
    assert main(["train", "--episodes", "2,2,2,2", "--out", str(out), "--quiet"]) == 0
    assert "one table per robot (default)" in capsys.readouterr().out


def test_every_fleet_pays_the_configurations_wait_cost():
    # The fleet rule (10 for a shared table) is retired: 50 robots sharing one table pay 1, as 3 do.
    big = load_layout("warehouse/layouts/big_64.txt")
    shared, _ = default_table_sharing(big, QLearningConfig())
    assert shared.shared_table
    hp, source = default_wait_cost(shared)
    assert (hp.wait_cost, source) == (1.0, "default") == (QLearningConfig.wait_cost, "default")
    own, _ = default_table_sharing(big, QLearningConfig(), shared_table=False)
    assert default_wait_cost(own) == (own, "default")
    assert default_wait_cost(shared, wait_cost=2.0) == (replace(shared, wait_cost=2.0), "--wait-cost")
    assert default_wait_cost(replace(shared, wait_cost=0.0))[1] == "hyperparameters"
    assert default_wait_cost(QLearningConfig()) == (QLearningConfig(), "default")
    with pytest.raises(ValueError, match="wait_cost: must be >= 0"):
        default_wait_cost(shared, wait_cost=-1.0)


def test_policy_and_cli_record_the_wait_cost(tmp_path, capsys):
    args, out = nine_robot_train(tmp_path)
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "one shared table (map: " in text and "wait cost 1 (default)" in text  # shared, yet the default cost
    meta = load_policy(out).metadata
    assert (meta["wait_cost"], meta["wait_cost_source"]) == (1.0, "default")
    assert meta["hyperparameters"]["wait_cost"] == 1.0
    assert main(args + ["--wait-cost", "2"]) == 0
    assert "wait cost 2 (--wait-cost)" in capsys.readouterr().out
    assert (load_policy(out).metadata["wait_cost_source"], load_policy(out).metadata["wait_cost"]) == ("--wait-cost", 2.0)
    assert main(args + ["--no-shared-table"]) == 0
    assert "wait cost 1 (default)" in capsys.readouterr().out
    assert main(args + ["--config", "tuned4"]) == 0
    assert "wait cost" not in capsys.readouterr().out  # four moves: nothing to pay for
    assert main(args + ["--wait-cost", "-1"]) == 2
    assert "--wait-cost: must be >= 0, got -1.0" in capsys.readouterr().err
