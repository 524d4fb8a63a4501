"""The lifelong mode of the stage-4 world (`WarehouseConfig(lifelong=True)`) and the lifelong training stage."""

from dataclasses import replace

import numpy as np
import pytest

from curricula.manager import CurriculumManager
from curricula.stages import make_strategy
from curricula.train import train_policy
from warehouse.cli import main
from warehouse.layout import parse_layout
from warehouse.qlearning import QLearningConfig
from warehouse.sim import CRASH_ROBOT, WarehouseConfig, WarehouseSim

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
K = 100.0


def sim_at(text, robots=None, **kw):
    cfg = WarehouseConfig(layout=parse_layout(text), stage=4, robots=robots, lifelong=True, **kw)
    s = WarehouseSim(cfg)
    s.reset(seed=0)
    return s


def place(sim, i, cell):
    sim.place(i, cell)


def test_back_at_the_desk_a_robot_takes_its_next_task_and_stays_in_play():
    s = sim_at("D.G\n.G.\n", robots=1, random_starts=True, max_steps=50)
    place(s, 0, (0, 0))
    s.leg[0] = 1
    s.legs[0] = [0, 1, 0]  # deliver to the goal at (0, 2), then back
    assert s.step([RIGHT]) == [0.0]
    assert s.step([RIGHT]) == [K]  # delivered
    assert s.metrics[0].deliveries == 1
    assert s.step([LEFT]) == [0.0]
    assert s.step([LEFT]) == [K]  # back at the desk: +K, and not the end
    assert s.active[0] and not s.done
    assert s.leg[0] == 1  # already at the desk: the next leg is the delivery
    assert s.legs[0, 1] in (1, 2)  # a goal (destinations: the desk, then the two goals)


def test_new_goals_are_drawn_so_both_goals_come_up():
    s = sim_at("D.G\n.G.\n", robots=1, random_starts=True, max_steps=50)
    place(s, 0, (0, 0))
    s.leg[0] = 1
    s.legs[0] = [0, 1, 0]
    seen = set()
    for _ in range(20):  # deliver, return, repeat: the goal drawn each time
        s.legs[0, 1] = 1
        s.leg[0] = 1
        s.step([RIGHT])
        s.step([RIGHT])
        s.step([LEFT])
        s.step([LEFT])
        seen.add(int(s.legs[0, 1]))
    assert seen == {1, 2}


def test_the_episode_lasts_its_ticks():
    s = sim_at("D....G\nR.....\n", max_steps=7)
    for _ in range(7):
        assert not s.done
        s.step([RIGHT])
    assert s.done and s.truncated and s.active[0]


def test_a_crash_costs_k_but_the_robot_stays_in_its_cell_and_in_play():
    s = sim_at("RR.\nD.G\n")
    a, b = int(s.pos[0]), int(s.pos[1])
    assert s.step([RIGHT, LEFT]) == [-K, -K]  # a swap is refused
    assert int(s.pos[0]) == a and int(s.pos[1]) == b
    assert list(s.active) == [True, True]
    assert [m.collisions for m in s.metrics] == [1, 1]
    assert s.robot_at[a] == 0 and s.robot_at[b] == 1 and s.occ[a] == 1 and s.occ[b] == 1
    assert s.step([UP, DOWN]) == [-K, 0.0]  # a wall is refused too; robot 1 moves on
    assert int(s.pos[0]) == a and s.active[0]


def test_moving_into_the_cell_of_a_robot_that_stays_is_refused_along_the_chain():
    # Robots in a row 0 1 2 all move right; robot 0 (at the right end) hits the wall and stays,
    # so robot 1 cannot enter its cell, and robot 2 cannot enter robot 1's.
    s = sim_at("...RRR\nD....G\n")
    order = sorted(range(3), key=lambda i: -int(s.pos[i]))
    before = s.pos.copy()
    rewards = s.step([RIGHT, RIGHT, RIGHT])
    assert np.array_equal(s.pos, before)
    assert all(r == -K for r in rewards)
    assert s.metrics[order[0]].outcome == 0 and all(s.active)
    assert all(int(s.state.crashed[i]) for i in order[1:]) and int(s.state.crashed[order[1]]) == CRASH_ROBOT
    assert sorted(int(c) for c in s.occ.nonzero()[0]) == sorted(int(p) for p in before)


def test_lifelong_is_a_stage_4_mode_only():
    with pytest.raises(ValueError, match="lifelong: only stage 4"):
        WarehouseConfig(stage=3, lifelong=True)


def test_the_lifelong_stage_follows_stage_4_by_transfer():
    hp = replace(QLearningConfig(), lifelong_episodes=5)
    manager = CurriculumManager(hp=hp, seed=1)
    stages = manager.stages_of(make_strategy("tl-cl", (3, 3, 3, 3)))
    assert [s.lifelong for s in stages] == [False, False, False, False, True]
    assert stages[-1].stage == 4 and stages[-1].entry == "transfer" and stages[-1].episodes == 5
    assert manager.stages_of(make_strategy("tl-cl", (3, 3, 3, 3))) == stages
    # Without it (0: tuned4's and faithful's, or --lifelong-stage 0) the strategy's stages are all there is.
    off = replace(QLearningConfig(), lifelong_episodes=0)
    assert len(CurriculumManager(hp=off, seed=1).stages_of(make_strategy("tl-cl", (3, 3, 3, 3)))) == 4


def test_training_with_a_lifelong_stage_delivers_and_records_it():
    hp = replace(QLearningConfig(), lifelong_episodes=20)
    policy, result = train_policy(strategy="tl-cl", episodes=(60, 60, 60, 100), hp=hp, seed=0)
    last = result.stages[-1]
    assert last.spec.lifelong and len(last.success) == 20
    assert last.throughput is not None and last.throughput.mean() > 0  # robots deliver in it
    assert (last.success == 0).all()  # no episode "succeeds": tasks never stop coming
    meta = policy.metadata["lifelong_stage"]
    assert meta["episodes"] == 20 and meta["ticks"] == policy.metadata["max_steps"]
    assert meta["throughput"] == pytest.approx(last.final_throughput, abs=1e-3)
    assert policy.hyperparameters.lifelong_episodes == 20
    # The same seed gives the same tables.
    again, _ = train_policy(strategy="tl-cl", episodes=(60, 60, 60, 100), hp=hp, seed=0)
    assert np.array_equal(again.q_tables, policy.q_tables)


def test_cli_lifelong_stage(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--episodes", "30,30,30,40", "--lifelong-stage", "10", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stage 5: env stage 4 lifelong, 10 episodes" in text and "deliveries per 100 ticks" in text
    assert main(["train", "--lifelong-stage", "-1", "--quiet", "--out", str(tmp_path / "o.npz")]) == 2
    assert "--lifelong-stage: must be >= 0 episodes, got -1" in capsys.readouterr().err
    assert not (tmp_path / "o.npz").exists()


def test_a_contested_cell_goes_to_the_lower_index_and_the_other_stays():
    s = sim_at("R.R\nD.G\n")
    assert s.step([RIGHT, LEFT]) == [0.0, -K]
    assert s.layout.cell(int(s.pos[0])) == (0, 1) and s.layout.cell(int(s.pos[1])) == (0, 2)
    assert list(s.active) == [True, True] and s.metrics[1].collisions == 1 and s.metrics[0].collisions == 0


def test_following_a_robot_that_moves_on_is_allowed():
    s = sim_at("RR..\nD..G\n")
    assert s.step([RIGHT, RIGHT]) == [0.0, 0.0]
    assert [s.layout.cell(int(p)) for p in s.pos] == [(0, 1), (0, 2)]
    assert s.robot_at[s.layout.index((0, 1))] == 0 and s.robot_at[s.layout.index((0, 2))] == 1
    assert s.robot_at[s.layout.index((0, 0))] == -1


def test_the_served_fleet_moves_robots_by_the_lifelong_worlds_rule():
    """One world: from the same cells and actions, `FleetSim` and the lifelong `WarehouseSim` move alike."""
    from warehouse.fleet import FleetSim
    from warehouse.layout import default_layout

    layout = default_layout()
    rng = np.random.default_rng(5)
    floor = [c for c in range(layout.n_cells) if not layout.shelf_mask[c]]
    n = 3
    refusals = 0
    for _ in range(300):
        cells = rng.choice(floor, size=n, replace=False).tolist()
        actions = rng.integers(0, 4, size=n).tolist()
        sim = WarehouseSim(WarehouseConfig(layout=layout, stage=4, robots=n, humans=0, lifelong=True))
        sim.reset(seed=0)
        for i, c in enumerate(cells):
            place(sim, i, layout.cell(c))
        rewards = sim.step(actions)
        fleet = FleetSim.new(layout, None, n, 0, seed=0, planner="pibt")
        for r, c in zip(fleet.robots, cells, strict=True):
            r.cell = c
        refused = fleet._move(actions)
        assert [r.cell for r in fleet.robots] == sim.pos.tolist()
        assert [bool(x) for x in refused] == [r == -K for r in rewards]
        assert len({r.cell for r in fleet.robots}) == n  # never two robots on a cell
        refusals += sum(bool(x) for x in refused)
    assert refusals > 0  # the trials did exercise the rule
