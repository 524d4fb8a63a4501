import numpy as np
import pytest

from curricula.manager import CurriculumManager
from curricula.stages import STRATEGY_NAMES, THESIS_SCHEDULES, make_strategy
from warehouse.qlearning import FAITHFUL, QLearningConfig


def test_table12_strategies_as_data():
    assert make_strategy("rl").schedule == (6000,)
    assert [s.entry for s in make_strategy("tl-cl").stages] == ["fresh", "transfer", "transfer", "transfer"]
    assert [s.entry for s in make_strategy("cl-increasing").stages] == ["fresh", "reuse", "reuse", "reuse"]
    assert make_strategy("cl-decreasing").schedule == (1900, 1800, 1400, 900)
    assert make_strategy("cl-homogeneous").schedule == (1500,) * 4
    tl = make_strategy("tl")
    assert [(s.stage, s.episodes, s.entry) for s in tl.stages] == [(3, 4000, "fresh"), (4, 2000, "transfer")]
    for name in STRATEGY_NAMES:
        assert sum(THESIS_SCHEDULES[name]) == 6000


def test_bad_schedules_are_refused():
    with pytest.raises(ValueError, match="episodes: strategy tl-cl has 4 stages"):
        make_strategy("tl-cl", (10, 10))
    with pytest.raises(ValueError, match="unknown strategy"):
        make_strategy("ppo")


@pytest.mark.parametrize("name", STRATEGY_NAMES)
def test_every_strategy_runs_with_a_tiny_budget(name):
    sched = tuple(3 for _ in THESIS_SCHEDULES[name])
    res = CurriculumManager(seed=1).run(make_strategy(name, sched))
    assert res.tables.shape == (3, 42_336, 5)  # stage 4 has the wait action (the tuned default)
    assert len(res.curve) == sum(sched) + 300  # and the tuned lifelong stage after stage 4, 300 episodes
    assert res.agent_steps > 0


def test_same_seed_same_tables_and_different_seed_differs():
    strat = make_strategy("tl-cl", (30, 30, 30, 30))
    a = CurriculumManager(seed=4).run(strat)
    b = CurriculumManager(seed=4).run(strat)
    c = CurriculumManager(seed=5).run(strat)
    assert np.array_equal(a.tables, b.tables)
    assert not np.array_equal(a.tables, c.tables)


def test_transfer_attenuates_between_stages():
    """The stage-2 entry table holds exactly the stage-1 values above 60 % of their state's best, at 60 %."""
    hp = QLearningConfig(init="zeros", encoding="cell-dest", wait=False)  # 4 actions in every stage
    first = CurriculumManager(hp=hp, seed=2).run(make_strategy("rl", (300,)))
    src = first.tables[:1]
    m = CurriculumManager(hp=hp, seed=2)
    entry = m._enter(make_strategy("tl-cl").stages[1], src, False, 1, False, 4)[0]
    best = src[0].max(axis=1, keepdims=True)
    carried = (best > 0) & (src[0] > 0.6 * best)
    assert carried.any()
    assert np.allclose(entry[carried], 0.6 * src[0][carried])
    assert (entry[~carried] == 0).all()
    reused = m._enter(make_strategy("cl-increasing").stages[1], src, False, 3, False, 4)
    assert all(np.array_equal(t, src[0]) for t in reused)


def test_shared_table_option():
    res = CurriculumManager(hp=QLearningConfig(shared_table=True), seed=0).run(make_strategy("rl", (3,)))
    assert res.tables.shape[0] == 1


def test_progress_callback_and_cancel():
    seen = []

    def cb(p):
        seen.append(p)
        return p.stage_index == 1

    res = CurriculumManager(seed=0, on_progress=cb, progress_every=5).run(make_strategy("tl-cl", (10, 10, 10, 10)))
    assert res.cancelled
    assert [p.stage for p in seen][:2] == [1, 1]
    assert len(res.stages) == 2
    assert 0.0 <= seen[-1].moving_success <= 1.0


@pytest.mark.slow
def test_tuned_tl_cl_learns_the_default_warehouse():
    """A real (reduced) tl-cl run: greedy robots deliver and come back on unseen episodes."""
    from curricula.train import train_policy
    from warehouse.evaluation import evaluate

    policy, _ = train_policy(strategy="tl-cl", episodes=(300, 400, 500, 800), seed=0)
    ev = evaluate(policy, episodes=100, seed=0)
    assert ev.success_rate >= 0.8
    assert ev.collision_rate <= 0.05


def test_faithful_configuration_is_literal():
    assert FAITHFUL.encoding == "cell-dest" and FAITHFUL.init == "zeros"
    assert not (FAITHFUL.action_mask or FAITHFUL.dynamic_mask or FAITHFUL.no_reversal)
    assert (FAITHFUL.threshold, FAITHFUL.attenuation) == (0.6, 0.6)
