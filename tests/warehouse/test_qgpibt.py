"""The ``qtable-gpibt`` planner: learned excess steps change the ranking, and none changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse.encoding import StateEncoding
from warehouse.layout import parse_layout
from warehouse.planners import make_planner
from warehouse.planners.qgpibt import LearnedExcess
from warehouse.policy import Policy, make_policy
from warehouse.qlearning import QLearningConfig, initial_q_table

OPEN = """
D....
.....
.....
.....
....G
"""


def _policy(text: str = OPEN) -> Policy:
    layout = parse_layout(text)
    hp = QLearningConfig(encoding="cell-dest", init="shortest-path", wait=True, dynamic_mask=False, no_reversal=False)
    enc = StateEncoding.for_layout(hp.encoding, layout)
    q = initial_q_table(enc, layout, "shortest-path", hp.init_value, hp.gamma, 5)[None]
    return make_policy(q, layout, hp, strategy="test", schedule=(1,), seed=0, robots=1, humans=0, max_steps=10,
                       stage_success=[], training_seconds=0.0)


def _free(policy: Policy) -> np.ndarray:
    lay = policy.layout
    return ~lay.shelf_mask.reshape(lay.height, lay.width)


def _slow(policy: Policy, cell: tuple[int, int], dest: tuple[int, int], action: int, steps: float) -> None:
    """Make `action` from `cell` towards `dest` look `steps` slower than its shortest path."""
    lay = policy.layout
    k = lay.destinations.index(dest)
    row = lay.index(cell) * len(lay.destinations) + k
    policy.q_tables[0, row, action] *= policy.hyperparameters.gamma ** steps


def test_an_empty_floor_table_has_no_excess():
    le = LearnedExcess(_policy())
    assert not le.excess.any()


@pytest.mark.parametrize(("slowed", "taken"), [(3, (2, 1)), (1, (1, 2))])
def test_the_move_the_table_prefers_is_taken(slowed, taken):
    """At (1, 1) heading for (4, 4), down and right are equally short; the one the table makes slower loses."""
    policy = _policy()
    _slow(policy, (1, 1), (4, 4), slowed, 3.0)  # 3: right, 1: down
    excess = LearnedExcess(policy).excess[policy.layout.index((1, 1)), 1]
    assert excess[slowed] == pytest.approx(3.0) and np.count_nonzero(excess) == 1
    for seed in range(6):  # whatever the ties' noise
        planner = make_planner("qtable-gpibt", _free(policy), seed=seed, policy=policy, budget_ms=None)
        assert planner.step([(1, 1)], [(4, 4)]) == [taken]
        plain = make_planner("qtable-gpibt", _free(policy), seed=seed, policy=policy, budget_ms=None, q_weight=0)
        gp = make_planner("gpibt", _free(policy), seed=seed, budget_ms=None)
        assert plain.step([(1, 1)], [(4, 4)]) == gp.step([(1, 1)], [(4, 4)])  # q_weight 0: gpibt's move


def test_without_excess_it_moves_as_gpibt():
    policy = _policy(OPEN.replace("..\n..", ".#\n#.", 1))
    free = _free(policy)
    dests = list(policy.layout.destinations)
    rng = np.random.default_rng(3)
    cells = [tuple(int(v) for v in c) for c in np.argwhere(free)]
    pos = [cells[i] for i in rng.choice(len(cells), 6, replace=False)]
    goals = [dests[i % len(dests)] for i in range(6)]
    a = make_planner("qtable-gpibt", free, seed=5, policy=policy, budget_ms=None)
    b = make_planner("gpibt", free, seed=5, budget_ms=None)
    pa = pb = pos
    for _ in range(12):
        pa, pb = a.step(pa, goals), b.step(pb, goals)
        assert pa == pb


def test_bad_options_are_refused():
    policy = _policy()
    with pytest.raises(ValueError, match="q_weight: must be a number >= 0, got -1"):
        make_planner("qtable-gpibt", _free(policy), policy=policy, q_weight=-1)
    with pytest.raises(ValueError, match="policy: the qtable planners need a trained policy"):
        make_planner("qtable-gpibt", _free(policy))
    with pytest.raises(ValueError, match="contra: must be a number >= 0"):
        make_planner("qtable-gpibt", _free(policy), policy=policy, contra=-1)
