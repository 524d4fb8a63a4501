"""Greedy evaluation: random starts, step limits from the map, and the loop-breaking rule."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from curricula.train import train_policy
from warehouse.encoding import StateEncoding
from warehouse.evaluation import LOOP_BREAK_VISITS, default_rules, eval_max_steps, evaluate
from warehouse.layout import default_layout, parse_layout
from warehouse.limits import default_max_steps, max_steps_rule
from warehouse.policy import make_policy
from warehouse.qlearning import QLearningConfig
from warehouse.rules import GreedyRules
from warehouse.sim import WarehouseConfig, make_grid

QUICK = (20, 20, 20, 40)


@pytest.fixture(scope="module")
def quick_policy():
    policy, _ = train_policy(strategy="tl-cl", episodes=QUICK, seed=0)
    return policy


def test_training_records_the_map_limit(quick_policy):
    # The 21x21 default keeps the thesis's 200 (its longest route is 47 steps).
    assert quick_policy.metadata["max_steps"] == 200
    assert quick_policy.metadata["max_steps_source"] == max_steps_rule() == "map: max(200, ceil(3 x L))"


def test_max_steps_given_overrides_and_is_recorded():
    policy, result = train_policy(strategy="tl-cl", episodes=(2, 2, 2, 2), seed=0, max_steps=57)
    assert result.max_steps == 57
    assert (policy.metadata["max_steps"], policy.metadata["max_steps_source"]) == (57, "--max-steps")
    # A hand-set limit is kept for random starts too.
    assert eval_max_steps(policy, 3, "random") == (57, "policy")


def test_random_starts_use_the_larger_map_limit(quick_policy):
    lay = default_layout()
    want = default_max_steps(lay, 3, starts="random")
    assert want > 200
    assert eval_max_steps(quick_policy, 3, "random") == (want, f"{max_steps_rule()} (random starts)")
    assert eval_max_steps(quick_policy, 3, "fixed") == (200, "policy")
    assert eval_max_steps(quick_policy, 3, "fixed", 90) == (90, "--max-steps")


def test_random_starts_change_the_episodes(quick_policy):
    fixed = evaluate(quick_policy, episodes=20, seed=3, rules=replace(default_rules(quick_policy), loop_break=0))
    rand = evaluate(quick_policy, episodes=20, seed=3, starts="random", rules=replace(default_rules(quick_policy), loop_break=0))
    assert (fixed.starts, rand.starts) == ("fixed", "random")
    assert rand.max_steps == default_max_steps(default_layout(), 3, starts="random")
    assert fixed.as_dict() != rand.as_dict()
    assert fixed.mean_steps != rand.mean_steps
    with pytest.raises(ValueError, match="starts"):
        evaluate(quick_policy, episodes=1, starts="anywhere")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="loop_break"):
        GreedyRules(loop_break=-1)


def _circling_policy():
    """One robot whose table sends it round the 2x2 block (2,0) → (2,1) → (1,1) → (1,0) → (2,0)
    for every destination; all other values are zero."""
    lay = parse_layout("D.......G\n.........\nR........\n")
    hp = QLearningConfig()
    enc = StateEncoding.for_layout(hp.encoding, lay)
    grid = make_grid(WarehouseConfig(layout=lay, stage=4))
    q = np.zeros((1, enc.n_states, 4))
    cycle = [lay.index((2, 0)), lay.index((2, 1)), lay.index((1, 1)), lay.index((1, 0))]
    for k, cell in enumerate(cycle):
        nxt = cycle[(k + 1) % 4]
        action = int(np.flatnonzero(grid.nbrs[cell] == nxt)[0])
        for dest in range(enc.n_destinations):
            for bits in range(enc.occupancy_states):
                q[0, enc.encode(cell, dest, bits), action] = 10.0
    return make_policy(q, lay, hp, strategy="tl-cl", schedule=(1, 1, 1, 1), seed=0, robots=1, humans=None,
                       max_steps=200, stage_success=[0, 0, 0, 0], training_seconds=0.0)


def test_plain_greedy_play_circles_and_loop_breaking_ends_it():
    policy = _circling_policy()
    plain = evaluate(policy, episodes=10, seed=0, rules=replace(default_rules(policy), loop_break=0))
    assert plain.success_rate == 0.0 and plain.truncation_rate == 1.0 and plain.loops_broken == 0
    default = evaluate(policy, episodes=10, seed=0)
    assert default.loop_break == LOOP_BREAK_VISITS and default.loops_broken > 0
    # The default for a four-action policy is K = 3 (8 with the wait): the circle is left after three rounds.
    broken = evaluate(policy, episodes=10, seed=0, rules=replace(default_rules(policy), loop_break=3))
    assert broken.loops_broken > 0
    assert broken.success_rate == 1.0 and broken.truncation_rate == 0.0
    assert broken.mean_steps < 200


@pytest.mark.parametrize(("rule", "wait"), [("loop_break", False), ("wait_break", True), ("give_way", True),
                                            ("hold_back", True)])
def test_greedy_play_rules_leave_training_alone(rule, wait):
    """Training ignores loop and wait breaking and giving way: the same seed gives the same tables with
    each on or off."""
    from warehouse.qlearning import run_episodes

    env = WarehouseConfig(layout=default_layout(), stage=4, wait=wait)
    hp = QLearningConfig()
    enc = StateEncoding.for_layout(hp.encoding, env.layout)
    a = np.zeros((3, enc.n_states, 5 if wait else 4))
    b = a.copy()
    sa = run_episodes(a, [0, 1, 2], env, hp, 5, np.random.default_rng(1))
    sb = run_episodes(b, [0, 1, 2], env, hp, 5, np.random.default_rng(1), rules=GreedyRules(**{rule: 1}))
    assert np.array_equal(a, b)
    assert [s.steps for s in sa] == [s.steps for s in sb]
    broken = {"loop_break": "loops_broken", "wait_break": "waits_broken", "give_way": "gave_way",
              "hold_back": "held_back"}[rule]
    assert all(getattr(s, broken) == 0 for s in sb)
