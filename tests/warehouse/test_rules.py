"""The greedy-play rules object (`warehouse.rules.GreedyRules`) and the core's plain-kernel fallback."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warehouse import core
from warehouse.encoding import StateEncoding
from warehouse.evaluation import (
    GIVE_WAY_TICKS,
    HOLD_BACK_TICKS,
    LOOP_BREAK_VISITS,
    LOOP_BREAK_VISITS_WAIT,
    WAIT_BREAK_TICKS,
    default_rules,
    evaluate,
)
from warehouse.layout import default_layout
from warehouse.policy import make_policy
from warehouse.qlearning import TUNED, TUNED4, initial_q_table
from warehouse.rules import RULE_NAMES, GreedyRules

ROOT = Path(__file__).resolve().parents[2]


def _policy(wait: bool):
    """Shortest-path Q-values on the default layout, with the wait action or without."""
    lay = default_layout()
    hp = TUNED if wait else TUNED4
    enc = StateEncoding.for_layout(hp.encoding, lay)
    q = initial_q_table(enc, lay, "shortest-path", 100.0, hp.gamma, n_actions=5 if wait else 4)
    return make_policy(np.stack([q] * 3), lay, hp, strategy="tl-cl", schedule=(1, 1, 1, 1), seed=0, robots=3,
                       humans=None, max_steps=120, stage_success=[0, 0, 0, 0], training_seconds=0.0)


@pytest.mark.parametrize("name", RULE_NAMES)
@pytest.mark.parametrize(("value", "error", "says"), [(-1, ValueError, "must be >= 0"),
                                                      (True, TypeError, "expected an int"),
                                                      (2.0, TypeError, "expected an int"),
                                                      ("3", TypeError, "expected an int")])
def test_a_bad_threshold_is_refused_naming_the_rule(name, value, error, says):
    with pytest.raises(error, match=rf"GreedyRules\.{name}: {says}"):
        GreedyRules(**{name: value})


def test_the_rules_are_frozen_off_by_default_and_take_numpy_integers():
    rules = GreedyRules(hold_back=np.int64(3))
    assert type(rules.hold_back) is int and rules.as_dict() == {"loop_break": 0, "wait_break": 0, "give_way": 0,
                                                                "hold_back": 3}
    assert rules.any_on and not GreedyRules().any_on and GreedyRules.off() == GreedyRules()
    with pytest.raises(dataclasses.FrozenInstanceError):
        rules.give_way = 1  # type: ignore[misc]


@pytest.mark.parametrize("wait", [True, False])
def test_evaluation_defaults_follow_the_action_set(wait):
    policy = _policy(wait)
    assert default_rules(policy) == GreedyRules(
        loop_break=LOOP_BREAK_VISITS_WAIT if wait else LOOP_BREAK_VISITS, wait_break=WAIT_BREAK_TICKS,
        give_way=GIVE_WAY_TICKS, hold_back=HOLD_BACK_TICKS)


def test_evaluate_plays_the_rules_it_is_given_and_reports_them_flat():
    policy = _policy(True)
    default = evaluate(policy, episodes=3, seed=0)
    assert default.rules == default_rules(policy)
    off = evaluate(policy, episodes=3, seed=0, rules=GreedyRules.off())
    assert (off.loop_break, off.wait_break, off.give_way, off.hold_back) == (0, 0, 0, 0)
    assert (off.loops_broken, off.waits_broken, off.gave_way, off.held_back) == (0, 0, 0, 0)
    data = default.as_dict()
    # `warehouse evaluate --json` and the REST results keep their keys: the four thresholds, no object.
    assert "rules" not in data
    assert {k: data[k] for k in RULE_NAMES} == default_rules(policy).as_dict()
    assert {"loops_broken", "waits_broken", "gave_way", "held_back"} <= data.keys()


def test_evaluate_refuses_loose_rules():
    with pytest.raises(TypeError, match="rules: expected a warehouse.rules.GreedyRules, got dict"):
        evaluate(_policy(True), episodes=1, rules={"give_way": 2})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="unexpected keyword argument 'give_way'"):
        evaluate(_policy(True), episodes=1, give_way=2)  # type: ignore[call-arg]


def test_a_learner_with_a_rule_on_needs_the_distances():
    with pytest.raises(ValueError, match="rules: a greedy-play rule is on"):
        core.new_learner(2, 5, np.zeros(2, np.int64), with_occ=True, need_bits=True, use_mask=True,
                         dynamic_mask=True, no_reversal=True, gamma=0.9, rules=GreedyRules(give_way=2), n_cells=8)


# ----------------------------------------------------------------- the plain-kernel fallback
_ROLLOUT = """
import hashlib, sys
import numpy as np
if sys.argv[1] == "without":
    from numba.np import arrayobj
    del arrayobj.np_cfarray  # a numba without the internal the argument table is built on
from warehouse import core
from warehouse.env import parallel_env
from warehouse.sim import WarehouseConfig
e = parallel_env(config=WarehouseConfig(stage=4, robots=3, humans=2), observation=sys.argv[2])
rng = np.random.default_rng(9)
digest = hashlib.sha256()
steps = 0
for episode in range(12):
    obs, _ = e.reset(seed=5 if episode == 0 else None)
    while e.agents:
        obs, rewards, terms, truncs, _ = e.step({a: int(rng.integers(e.action_space(a).n)) for a in e.agents})
        steps += 1
        for a in sorted(obs):
            o = obs[a]
            parts = [o] if isinstance(o, np.ndarray) else [o[k] for k in sorted(o)]
            for p in parts:
                digest.update(np.ascontiguousarray(p).tobytes())
            digest.update(repr((a, rewards[a], terms[a], truncs[a])).encode())
print(core.ARGUMENT_TABLES, steps, digest.hexdigest())
"""


@pytest.mark.parametrize("observation", ["dict", "flat"])
def test_without_numbas_carray_internal_the_env_steps_the_same_through_the_plain_kernels(observation):
    # `core.ARGUMENT_TABLES` is False where numba lacks `np_cfarray`: the env then calls `step_observe` /
    # `step_observe_flat` with the arrays themselves instead of the `*_at` kernels and their table.
    if core.ARGUMENT_TABLES is False:
        pytest.skip("the argument tables are off here (NUMBA_DISABLE_JIT or an older numba)")
    runs = {}
    for mode in ("with", "without"):
        done = subprocess.run([sys.executable, "-c", _ROLLOUT, mode, observation], capture_output=True, text=True,
                              timeout=600, cwd=ROOT, env=dict(os.environ))
        assert done.returncode == 0, done.stdout + done.stderr
        runs[mode] = done.stdout.split()
    assert runs["with"][0] == "True" and runs["without"][0] == "False"
    assert int(runs["with"][1]) > 100
    assert runs["with"][1:] == runs["without"][1:]
