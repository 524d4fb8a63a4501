"""The hold-back rule of greedy play (`warehouse.core.hold_back_action`): a robot whose greedy move
brings it no nearer its destination while a neighbour is contested waits instead, a few ticks at most."""

from dataclasses import replace

import numpy as np
import pytest

from warehouse import core
from warehouse.evaluation import HOLD_BACK_TICKS, default_rules, evaluate
from warehouse.layout import parse_layout
from warehouse.policy import make_policy
from warehouse.qlearning import TUNED, _dest_dist, initial_q_table, run_episodes
from warehouse.rules import GreedyRules
from warehouse.sim import WAIT, WarehouseConfig, make_grid

# A 1-wide corridor (row 1) with a dead-end pocket below it (column 2): the goal at the right end.
POCKET = (
    "#####D#\n"
    "R...R.G\n"
    "D#.####\n"
    "##.####\n"
)
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def _grid():
    grid = make_grid(WarehouseConfig(layout=parse_layout(POCKET), stage=4, wait=True))
    return grid, _dest_dist(grid)


def _choice(action: int, waited: int = 0, h: int = HOLD_BACK_TICKS, wait_open: bool = True) -> int:
    grid, dist = _grid()
    width = 7
    cell = 1 * width + 2  # above the pocket
    goal = int(np.flatnonzero(grid.dest_cells == 1 * width + 6)[0])
    masks = np.ones((1, 5), np.int8)
    masks[0, UP] = 0  # a shelf
    masks[0, WAIT] = 1 if wait_open else 0
    return int(core.hold_back_action(grid.nbrs, masks, 0, cell, action, waited, h, dist, goal))


def test_a_move_away_from_the_destination_becomes_a_wait():
    assert _choice(LEFT) == WAIT  # back along the corridor: farther from the goal
    assert _choice(DOWN) == WAIT  # into the pocket: farther too


def test_a_move_nearer_the_destination_is_kept():
    assert _choice(RIGHT) == RIGHT


def test_the_move_away_is_kept_after_h_waits_or_when_nothing_is_contested():
    assert _choice(LEFT, waited=HOLD_BACK_TICKS - 1) == WAIT
    assert _choice(LEFT, waited=HOLD_BACK_TICKS) == LEFT
    assert _choice(LEFT, h=0) == LEFT
    assert _choice(LEFT, wait_open=False) == LEFT  # the dynamic mask shuts the wait: nothing to wait for
    assert _choice(WAIT) == WAIT


def _away_policy(robots: int = 2, max_steps: int = 60):
    """Shortest-path move values, the wait worth less than any move: a greedy robot whose best move is
    contested takes its next-best move, which leads away."""
    from warehouse.encoding import StateEncoding

    lay = parse_layout(POCKET)
    enc = StateEncoding.for_layout(TUNED.encoding, lay)
    q = initial_q_table(enc, lay, "shortest-path", 100.0, TUNED.gamma, n_actions=5)
    q[:, WAIT] = -1000.0
    return make_policy(np.stack([q] * robots), lay, TUNED, strategy="tl-cl", schedule=(1, 1, 1, 1), seed=0,
                       robots=robots, humans=None, max_steps=max_steps, stage_success=[0, 0, 0, 0],
                       training_seconds=0.0)


def test_evaluate_counts_the_moves_held_back_and_adds_no_collision():
    policy = _away_policy()
    on = evaluate(policy, episodes=20, seed=0)
    off = evaluate(policy, episodes=20, seed=0, rules=replace(default_rules(policy), hold_back=0))
    assert on.hold_back == HOLD_BACK_TICKS == 3 and on.held_back > 0
    assert off.hold_back == 0 and off.held_back == 0
    assert on.collision_rate == 0.0 and off.collision_rate == 0.0
    # Here the next-best moves lead back along the corridor or into the pocket: without the rule a
    # robot is carried round by the no-reversal rule and one episode in ten runs out of time.
    assert on.success_rate == 1.0 > off.success_rate
    assert on.mean_steps < off.mean_steps


def test_hold_back_rejects_negative_thresholds():
    with pytest.raises(ValueError, match="hold_back"):
        GreedyRules(hold_back=-1)


def test_training_ignores_holding_back():
    env = WarehouseConfig(layout=parse_layout(POCKET), stage=4, wait=True)
    pol = _away_policy()
    a = pol.q_tables.copy()
    b = a.copy()
    sa = run_episodes(a, [0, 1], env, TUNED, 5, np.random.default_rng(1))
    sb = run_episodes(b, [0, 1], env, TUNED, 5, np.random.default_rng(1), rules=GreedyRules(hold_back=3))
    assert np.array_equal(a, b)
    assert [s.steps for s in sa] == [s.steps for s in sb]
    assert all(s.held_back == 0 for s in sb)
