"""The give-way rule of greedy play (`warehouse.core.give_way_action`): two robots meeting head-on in a
1-wide corridor, one steps aside off the other's route and both arrive."""

from dataclasses import replace

import numpy as np
import pytest

from warehouse import core
from warehouse.evaluation import GIVE_WAY_TICKS, default_rules, evaluate
from warehouse.layout import parse_layout
from warehouse.policy import make_policy
from warehouse.qlearning import TUNED, initial_q_table
from warehouse.rules import GreedyRules
from warehouse.sim import WAIT

# A 1-wide corridor (row 1) with one side cell, the goal (2, 5). Robot 0 starts at the left end and
# its desk is at the right end (0, 10); robot 1 the other way round (desk (2, 0)): they meet head-on.
CORRIDOR = (
    "##########D\n"
    ".R.......R.\n"
    "D####G#####\n"
)
# The same without the side cell: the goal at the corridor's right end, so nobody can step aside.
NO_SIDE_CELL = (
    "##########D\n"
    ".R.......RG\n"
    "D##########\n"
)


def _waiting_policy(text: str, robots: int, max_steps: int = 120):
    """Shortest-path move values and a wait worth more than any move: a greedy robot waits whenever
    the dynamic mask lets it (a neighbour is contested), so two robots that meet wait on each other."""
    from warehouse.encoding import StateEncoding

    lay = parse_layout(text)
    enc = StateEncoding.for_layout(TUNED.encoding, lay)
    q = initial_q_table(enc, lay, "shortest-path", 100.0, TUNED.gamma, n_actions=5)
    q[:, WAIT] = 1000.0
    return make_policy(np.stack([q] * robots), lay, TUNED, strategy="tl-cl", schedule=(1, 1, 1, 1), seed=0,
                       robots=robots, humans=None, max_steps=max_steps, stage_success=[0, 0, 0, 0],
                       training_seconds=0.0)


def test_without_giving_way_two_robots_meeting_head_on_time_out():
    policy = _waiting_policy(CORRIDOR, 2)
    plain = evaluate(policy, episodes=5, seed=0, rules=replace(default_rules(policy), give_way=0, wait_break=0, loop_break=0))
    assert plain.success_rate == 0.0 and plain.truncation_rate == 1.0 and plain.gave_way == 0
    # Wait breaking alone turns the waits into moves that do not help (they meet again).
    breaking = evaluate(policy, episodes=5, seed=0, rules=replace(default_rules(policy), give_way=0))
    assert breaking.waits_broken > 0 and breaking.truncation_rate == 1.0 and breaking.success_rate < 1.0


def test_with_giving_way_both_arrive_without_a_collision():
    policy = _waiting_policy(CORRIDOR, 2)
    ev = evaluate(policy, episodes=5, seed=0)
    assert ev.give_way == GIVE_WAY_TICKS == 2
    assert ev.gave_way > 0
    assert ev.success_rate == 1.0 and ev.collision_rate == 0.0 and ev.truncation_rate == 0.0
    assert ev.mean_steps < 120


def test_with_no_cell_to_step_aside_to_nobody_gives_way():
    policy = _waiting_policy(NO_SIDE_CELL, 2)
    ev = evaluate(policy, episodes=3, seed=0, rules=replace(default_rules(policy), wait_break=0, loop_break=0))
    assert ev.gave_way == 0 and ev.success_rate == 0.0 and ev.collision_rate == 0.0


def test_give_way_rejects_negative_thresholds():
    with pytest.raises(ValueError, match="give_way"):
        GreedyRules(give_way=-1)


def _corridor_arrays(text: str):
    from warehouse.qlearning import _dest_dist
    from warehouse.sim import WarehouseConfig, make_grid

    grid = make_grid(WarehouseConfig(layout=parse_layout(text), stage=4, wait=True))
    return grid, _dest_dist(grid)


def test_escape_route_finds_the_nearest_free_cell_off_the_other_route():
    grid, dist = _corridor_arrays(CORRIDOR)
    width = 11
    cell = lambda r, c: r * width + c  # noqa: E731
    n = grid.nbrs.shape[0]
    cells = np.full((5, n), -1, np.int64)
    stamp = np.zeros(2, np.int64)
    pos = np.array([cell(1, 5), cell(1, 6)], np.int64)
    occ = np.zeros(n, np.int64)
    occ[pos] = 1
    desk0 = int(np.flatnonzero(grid.dest_cells == cell(0, 10))[0])
    desk1 = int(np.flatnonzero(grid.dest_cells == cell(2, 0))[0])
    # Robot 1 (heading left to (2, 0)) marks its route; robot 0 looks for a cell off it: the side cell.
    stamp[0] = 1
    core.mark_route(grid.nbrs, grid.blocked, dist, desk1, pos[1], cells[0], 1)
    assert all(cells[0, cell(1, c)] == 1 for c in range(0, 7)) and cells[0, cell(2, 0)] == 1
    assert core.escape_route(grid.nbrs, grid.blocked, occ, pos, 0, 1, -1, cells, stamp, 24) == (cell(2, 5), 1)
    # Robot 0's route runs to the right end; robot 1 has nowhere off it (only corridor cells behind it).
    stamp[0] = 2
    core.mark_route(grid.nbrs, grid.blocked, dist, desk0, pos[0], cells[0], 2)
    assert core.escape_route(grid.nbrs, grid.blocked, occ, pos, 1, 0, -1, cells, stamp, 24) == (-1, 0)
    # Within one move only: the side cell is one move from robot 0, so it is still found; from (1, 4) not.
    stamp[0] = 3
    core.mark_route(grid.nbrs, grid.blocked, dist, desk1, pos[1], cells[0], 3)
    pos2 = np.array([cell(1, 3), cell(1, 6)], np.int64)
    assert core.escape_route(grid.nbrs, grid.blocked, occ, pos2, 0, 1, -1, cells, stamp, 1) == (-1, 0)
    assert core.escape_route(grid.nbrs, grid.blocked, occ, pos2, 0, 1, -1, cells, stamp, 3)[1] == 3
