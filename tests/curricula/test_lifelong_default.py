"""The lifelong stage is part of the tuned configuration's schedule for every fleet (300 episodes at its own
learning rate 0.02), off in tuned4 and faithful; ``--lifelong-stage`` sets it anywhere."""

from dataclasses import replace
from importlib import resources

import numpy as np
import pytest

from curricula.manager import CurriculumManager
from curricula.stages import STRATEGY_NAMES, StageSpec, make_strategy
from curricula.train import default_lifelong_stage, train_policy
from warehouse.cli import main
from warehouse.layout import default_layout, parse_layout
from warehouse.limits import (
    LIFELONG_EPISODES,
    LIFELONG_FLEET,
    default_lifelong_episodes,
    lifelong_rule,
)
from warehouse.policy import hyperparameters_of
from warehouse.qlearning import FAITHFUL, TUNED, TUNED4, QLearningConfig, stage_hyperparameters

SHORT = (30, 30, 30, 40)
NINE = "DDD......\nRRRRRRRRR\n.........\nG.......G\n"
"""Nine robots: stage 4 shares one table."""


def builtin(name):
    return parse_layout(resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text(), name=name)


def test_the_rule_runs_300_episodes_for_every_fleet_up_to_16_robots_of_a_shared_table():
    assert LIFELONG_EPISODES == 300 and LIFELONG_FLEET == 16
    assert default_lifelong_episodes(builtin("big_64")) == 300  # 50 robots, one table each
    assert default_lifelong_episodes(builtin("big_64"), shared=True) == 96  # 300 x 16 / 50
    assert default_lifelong_episodes(builtin("blocks_56"), shared=True) == 160  # 300 x 16 / 30
    assert default_lifelong_episodes(builtin("fishbone_48"), shared=True) == 300  # 16 robots: all of it
    assert default_lifelong_episodes(parse_layout(NINE)) == 300
    assert default_lifelong_episodes(parse_layout(NINE), shared=True) == 300
    for name in ("pockets_21", "aisles_31", "cross_41", "tune_ring_17"):  # 3 to 8 robots: one table each
        assert default_lifelong_episodes(builtin(name)) == 300
    assert default_lifelong_episodes(default_layout()) == 300
    assert default_lifelong_episodes(default_layout(), robots=1) == 300
    assert lifelong_rule() == "default: 300 episodes for every fleet"


def test_the_lifelong_stage_learns_at_its_own_rate_in_tuned_only():
    assert TUNED.lifelong_alpha == 0.02 and QLearningConfig().lifelong_alpha == 0.02
    assert TUNED4.lifelong_alpha is None and FAITHFUL.lifelong_alpha is None  # those configurations unchanged
    stage = stage_hyperparameters(TUNED, lifelong=True)
    assert (stage.alpha, stage.alpha_end) == (0.02, None)
    assert stage == replace(TUNED, alpha=0.02)  # nothing else changes
    assert stage_hyperparameters(TUNED, lifelong=False) is TUNED  # the curriculum's stages keep alpha 0.2
    decaying = replace(TUNED, alpha_end=0.05)
    assert stage_hyperparameters(decaying, lifelong=True).alpha_end is None  # constant over the stage
    assert stage_hyperparameters(TUNED4, lifelong=True) is TUNED4  # None: the other stages' rate
    with pytest.raises(ValueError, match="lifelong_alpha: must be in"):
        QLearningConfig(lifelong_alpha=1.5)
    # policy files from before the field ran their lifelong stage (if any) at the other stages' rate
    assert hyperparameters_of({"hyperparameters": {"wait": True}}).lifelong_alpha is None


def test_the_lifelong_stage_trains_with_its_rate():
    """The same run with lifelong_alpha 0.02 and with None (alpha 0.2) differs only from the lifelong stage on."""
    layout = default_layout()
    slow, rs = train_policy(layout, episodes=SHORT, seed=1, lifelong_episodes=20)
    fast, rf = train_policy(layout, episodes=SHORT, seed=1, lifelong_episodes=20,
                            hp=replace(TUNED, lifelong_alpha=None))
    assert [s.spec.lifelong for s in rs.stages] == [False] * 4 + [True]
    for a, b in zip(rs.stages[:4], rf.stages[:4], strict=True):
        assert np.array_equal(a.success, b.success)
    assert not np.array_equal(slow.q_tables, fast.q_tables)
    assert slow.hyperparameters.lifelong_alpha == 0.02 and fast.hyperparameters.lifelong_alpha is None
    # alpha 0.02 moves the values the stage starts from (stage 4's, by the 60/60 transfer) less than 0.2
    four, _ = train_policy(layout, episodes=SHORT, seed=1, lifelong_episodes=0)
    manager = CurriculumManager(layout, hp=TUNED)
    spec = manager.stages_of(make_strategy("tl-cl", SHORT))[-1]
    entry = manager._enter(spec, four.q_tables, True, len(four.q_tables), True, four.n_actions)
    moved_slow, moved_fast = np.abs(slow.q_tables - entry).sum(), np.abs(fast.q_tables - entry).sum()
    assert 0 < moved_slow < 0.5 * moved_fast


@pytest.mark.parametrize("strategy", STRATEGY_NAMES)
def test_tuned_runs_the_lifelong_stage_after_stage_4_and_the_others_do_not(strategy):
    strat = make_strategy(strategy)
    nine = parse_layout(NINE)
    assert TUNED.lifelong_episodes is None and QLearningConfig().lifelong_episodes is None  # the rule
    for layout in (nine, default_layout()):  # one shared table (9 robots) and one table per robot (3)
        tuned = CurriculumManager(layout, hp=TUNED).stages_of(strat)
        assert tuned[:-1] == strat.stages
        assert tuned[-1] == StageSpec(4, 300, "transfer", strat.stages[-1].robots, lifelong=True)
    for hp in (TUNED4, FAITHFUL):
        assert hp.lifelong_episodes == 0
        assert CurriculumManager(nine, hp=hp).stages_of(strat) == strat.stages


def test_the_lifelong_stage_is_entered_by_the_60_60_transfer():
    """Stage 4's tables enter the lifelong stage as every TL stage: values above 60 % of the state's best,
    times 0.6; the rest start at zero (identity mapping: the same states)."""
    assert (TUNED.threshold, TUNED.attenuation) == (0.6, 0.6)
    manager = CurriculumManager(parse_layout(NINE), hp=TUNED)
    spec = manager.stages_of(make_strategy("tl-cl"))[-1]
    assert spec.lifelong and spec.entry == "transfer"
    n_states = manager.encoding.n_states
    prev = np.random.default_rng(3).normal(size=(1, n_states, 5)) * 50
    got = manager._enter(spec, prev, True, 1, True, 5)
    for i in range(1):
        best = prev[i].max(axis=1, keepdims=True)
        keep = (best > 0) & (prev[i] > 0.6 * best)
        assert keep.any() and (~keep).any()
        assert np.array_equal(got[i][keep], 0.6 * prev[i][keep])
        assert (got[i][~keep] == 0).all()


def test_train_records_the_stage_and_where_its_length_came_from():
    policy, result = train_policy(parse_layout(NINE), episodes=SHORT, seed=0)
    assert [s.spec.lifelong for s in result.stages] == [False] * 4 + [True]
    assert len(result.stages[-1].success) == 300
    assert policy.hyperparameters.lifelong_episodes == 300
    assert policy.metadata["lifelong_stage"]["episodes"] == 300
    assert policy.metadata["lifelong_stage_source"] == "default: 300 episodes for every fleet, 9 robots"
    small, result = train_policy(episodes=SHORT, seed=0)  # the default layout's 3 robots: one table each
    assert [s.spec.lifelong for s in result.stages] == [False] * 4 + [True]
    assert small.metadata["lifelong_stage"]["episodes"] == 300 and small.hyperparameters.lifelong_episodes == 300
    assert small.hyperparameters.lifelong_alpha == 0.02
    assert small.metadata["lifelong_stage_source"] == "default: 300 episodes for every fleet, 3 robots"


def test_zero_turns_it_off_a_number_turns_it_on_and_tuned4_has_none():
    nine = parse_layout(NINE)
    off, result = train_policy(nine, episodes=SHORT, seed=0, lifelong_episodes=0)
    assert len(result.stages) == 4 and "lifelong_stage" not in off.metadata
    assert off.metadata["lifelong_stage_source"] == "--lifelong-stage" and off.hyperparameters.lifelong_episodes == 0
    four, result = train_policy(nine, episodes=SHORT, seed=0, hp=TUNED4)
    assert len(result.stages) == 4 and four.metadata["lifelong_stage_source"] == "configuration"
    on, result = train_policy(episodes=SHORT, seed=0, lifelong_episodes=12)  # the default layout: on by request
    assert len(result.stages) == 5 and on.metadata["lifelong_stage"]["episodes"] == 12
    hp, source = default_lifelong_stage(default_layout(), TUNED, None, 25)
    assert (hp.lifelong_episodes, source) == (25, "--lifelong-stage")
    with pytest.raises(ValueError, match="lifelong_episodes: must be >= 0"):
        default_lifelong_stage(default_layout(), TUNED, None, -1)


def test_cli_prints_the_stage_and_its_source(tmp_path, capsys):
    nine = tmp_path / "nine.txt"
    nine.write_text(NINE)
    out = tmp_path / "p.npz"
    short = ",".join(map(str, SHORT))
    assert main(["train", "--layout", str(nine), "--episodes", short, "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "lifelong stage 300 episodes at alpha 0.02 (default: 300 episodes for every fleet, 9 robots)" in text
    assert "stage 5: env stage 4 lifelong, 300 episodes" in text
    assert main(["train", "--layout", str(nine), "--episodes", short, "--lifelong-stage", "0", "--quiet",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "no lifelong stage (--lifelong-stage)" in text and "stage 5" not in text
    assert main(["train", "--layout", str(nine), "--episodes", short, "--config", "tuned4", "--quiet",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "no lifelong stage (configuration)" in text and "stage 5" not in text
    assert main(["train", "--episodes", short, "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "lifelong stage 300 episodes at alpha 0.02 (default: 300 episodes for every fleet, 3 robots)" in text
    assert main(["train", "--episodes", short, "--faithful", "--lifelong-stage", "7", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out  # faithful: the other stages' rate
    assert "lifelong stage 7 episodes (--lifelong-stage)" in text and "stage 5: env stage 4 lifelong, 7 episodes" in text


def test_table12_reports_the_curriculum_and_not_the_lifelong_stage_as_training_success():
    """`run_repetition`'s learning curve and final training success are the strategy's stages (success);
    the lifelong stage after them (deliveries per 100 ticks) is left out."""
    from curricula.experiments import Repetition, run_repetition

    sched = (30, 30, 30, 60)
    got = run_repetition(Repetition("tl-cl", "tuned", 2, sched, eval_episodes=5))
    _, result = train_policy(default_layout(), episodes=sched, seed=2)
    assert [s.spec.lifelong for s in result.stages] == [False] * 4 + [True]
    assert len(got.curve) == sum(sched) == got.stage_ends[-1]
    assert got.curve == np.concatenate([s.success for s in result.stages[:4]]).tolist()
    assert got.final_training_success == result.stages[3].final_success
    assert got.final_training_success > 0  # stage 4 of the default layout learns something in 150 episodes
