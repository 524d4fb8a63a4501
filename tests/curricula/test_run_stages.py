"""`CurriculumManager.run_stages` (a StageEnd after each stage) and `CurriculumManager.enter`: the public
stage-by-stage hook trains exactly what `run` trains."""

import copy
from dataclasses import replace

import numpy as np

from curricula.manager import CurriculumManager
from curricula.stages import StageSpec, make_strategy
from warehouse.encoding import stage_has_dynamic_obstacles
from warehouse.qlearning import QLearningConfig, run_episodes, stage_hyperparameters

SCHEDULE = (20, 20, 20, 20)


def test_the_stages_yielded_are_the_run():
    hp = replace(QLearningConfig(), lifelong_episodes=15)
    strategy = make_strategy("tl-cl", SCHEDULE)
    want = CurriculumManager(hp=hp, seed=3).run(strategy)
    manager = CurriculumManager(hp=hp, seed=3)
    ends = list(manager.run_stages(strategy))
    assert [e.index for e in ends] == [0, 1, 2, 3, 4]
    assert [e.spec for e in ends] == list(manager.stages_of(strategy))
    assert ends[-1].spec.lifelong and not any(e.cancelled for e in ends)
    assert [e.dynamic for e in ends] == [stage_has_dynamic_obstacles(e.spec.stage, e.env.n_robots) for e in ends]
    assert ends[-1].dynamic and not ends[0].dynamic  # one robot on empty floor first, humans and robots last
    np.testing.assert_array_equal(ends[-1].tables, want.tables)
    for end, stage in zip(ends, want.stages, strict=True):
        np.testing.assert_array_equal(end.result.success, stage.success)
        assert end.result.agent_steps == stage.agent_steps and end.env.stage == end.spec.stage


def test_a_branch_from_stage_4_gives_the_lifelong_stage_of_run():
    """Copies of stage 4's tables and generator, `enter` and the stage's own hyperparameters: the tables
    `run` trains with the lifelong stage (what experiments/lifelong_variants.py relies on)."""
    hp = replace(QLearningConfig(), lifelong_episodes=15)
    strategy = make_strategy("tl-cl", SCHEDULE)
    want = CurriculumManager(hp=hp, seed=1).run(strategy)
    manager = CurriculumManager(hp=replace(hp, lifelong_episodes=0), seed=1)
    *_, stage4 = manager.run_stages(strategy)
    assert stage4.spec.stage == 4 and not stage4.spec.lifelong
    spec = StageSpec(4, 15, "transfer", strategy.stages[-1].robots, lifelong=True)
    tables = manager.enter(spec, stage4.tables, stage4.dynamic)
    assert tables is not stage4.tables
    env = manager.env_config(spec)
    run_episodes(tables, list(range(env.n_robots)), env, stage_hyperparameters(hp, True), 15,
                 copy.deepcopy(stage4.rng))
    np.testing.assert_array_equal(tables, want.tables)


def test_cancelling_ends_the_iteration_and_marks_the_result():
    strategy = make_strategy("tl-cl", (10, 10, 10, 10))
    manager = CurriculumManager(seed=0, on_progress=lambda p: p.stage_index == 1, progress_every=5)
    result = CurriculumManager(seed=0).run(make_strategy("rl", (1,)))  # a TrainingResult to fill
    result.stages.clear()
    ends = list(manager.run_stages(strategy, result))
    assert [e.index for e in ends] == [0, 1] and ends[-1].cancelled and not ends[0].cancelled
    assert result.cancelled and len(result.stages) == 2
    assert manager.run(strategy).cancelled


def test_enter_fresh_and_reuse():
    manager = CurriculumManager(seed=0)
    fresh = manager.enter(StageSpec(1, 5, "fresh"))
    assert fresh.shape[0] == manager.env_config(StageSpec(1, 5, "fresh")).n_robots
    reuse = manager.enter(StageSpec(2, 5, "reuse"), fresh + 1.0, True)
    assert reuse.shape[:2] == fresh.shape[:2]
    np.testing.assert_array_equal(reuse[..., : fresh.shape[2]], fresh + 1.0)
