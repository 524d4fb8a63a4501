"""The ``qtable-gpibt`` and ``qtable-wppl`` planners: learned excess steps change the ranking and the windowed plan,
and none changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from warehouse.encoding import StateEncoding
from warehouse.layout import parse_layout
from warehouse.planners import make_planner
from warehouse.planners.qgpibt import LearnedExcess
from warehouse.planners.qwppl import SLOPE, state_excess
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


@pytest.mark.parametrize(("learned", "plain", "options"), [("qtable-gpibt", "gpibt", {}),
                                                          ("qtable-wppl", "wppl", {"iters": 20})])
def test_without_excess_it_moves_as_the_plain_planner(learned, plain, options):
    policy = _policy(OPEN.replace("..\n..", ".#\n#.", 1))
    free = _free(policy)
    dests = list(policy.layout.destinations)
    rng = np.random.default_rng(3)
    cells = [tuple(int(v) for v in c) for c in np.argwhere(free)]
    pos = [cells[i] for i in rng.choice(len(cells), 6, replace=False)]
    goals = [dests[i % len(dests)] for i in range(6)]
    a = make_planner(learned, free, seed=5, policy=policy, budget_ms=None, **options)
    b = make_planner(plain, free, seed=5, budget_ms=None, **options)
    pa = pb = pos
    for _ in range(12):
        pa, pb = a.step(pa, goals), b.step(pb, goals)
        assert pa == pb


@pytest.mark.parametrize(("name", "bad", "message"), [("qtable-gpibt", {"contra": -1}, "contra: must be a number >= 0"),
                                                      ("qtable-wppl", {"window": 0}, "window: ")])
def test_bad_options_are_refused(name, bad, message):
    policy = _policy()
    with pytest.raises(ValueError, match="q_weight: must be a number >= 0, got -1"):
        make_planner(name, _free(policy), policy=policy, q_weight=-1)
    with pytest.raises(ValueError, match="policy: the qtable planners need a trained policy"):
        make_planner(name, _free(policy))
    with pytest.raises(ValueError, match=message):
        make_planner(name, _free(policy), policy=policy, **bad)


# ------------------------------------------------------------------ qtable-wppl


def test_an_empty_floor_table_has_no_state_excess():
    assert not state_excess(LearnedExcess(_policy())).any()


def test_the_state_excess_is_the_best_moves_extra_steps():
    """At (1, 1) heading for (4, 4) down and right are both shortest: slowing one leaves the other, so the cell's
    excess stays 0; slowing right by 3 and down by 5 steps makes the way up or left (2 steps longer) the best."""
    policy = _policy()
    lay = policy.layout
    k, cell = lay.destinations.index((4, 4)), lay.index((1, 1))
    _slow(policy, (1, 1), (4, 4), 3, 3.0)
    assert state_excess(LearnedExcess(policy), None)[k, cell] == pytest.approx(0.0)
    _slow(policy, (1, 1), (4, 4), 1, 5.0)
    raw = state_excess(LearnedExcess(policy), None)
    assert raw[k, cell] == pytest.approx(2.0) and np.count_nonzero(raw) == 1
    assert state_excess(LearnedExcess(policy))[k, cell] == pytest.approx(SLOPE)  # its neighbours have none


def test_a_learned_map_always_leads_downhill():
    """Whatever the table says (random Q-values), distance plus q_weight x the sloped excess has, at every cell but
    the destination, a neighbour lower by at least 1 - q_weight x SLOPE: no dip for PIBT to settle in."""
    policy = _policy(OPEN.replace("..\n..", ".#\n#.", 1))
    rng = np.random.default_rng(0)
    policy.q_tables[0] = rng.uniform(1.0, 100.0, size=policy.q_tables[0].shape)
    le = LearnedExcess(policy)
    raw, sloped = state_excess(le, None), state_excess(le)
    assert raw.max() > 4 * SLOPE and (sloped <= raw).all()
    q_weight = 1.0
    for k in range(le.n_dest):
        f = le.dist[k] + q_weight * sloped[k]
        for c in np.flatnonzero(le.dist[k] > 0):
            moves = [v for v in le.cand[c, :4] if v >= 0]
            assert min(f[v] for v in moves) <= f[c] - (1 - q_weight * SLOPE) + 1e-9


def test_a_slow_cell_is_routed_around():
    """From (0, 2) to (4, 4) through (1, 3) or (0, 3): a table that learned (0, 3) is 6 steps slow sends the robot
    down first, whatever the ties' noise; with q_weight 0 the planner moves as wppl."""
    policy = _policy()
    for a in range(5):
        _slow(policy, (0, 3), (4, 4), a, 6.0)
    for seed in range(4):
        planner = make_planner("qtable-wppl", _free(policy), seed=seed, policy=policy, budget_ms=None)
        assert planner.step([(0, 2)], [(4, 4)]) == [(1, 2)]
        plain = make_planner("qtable-wppl", _free(policy), seed=seed, policy=policy, budget_ms=None, q_weight=0)
        wp = make_planner("wppl", _free(policy), seed=seed, budget_ms=None)
        assert plain.step([(0, 2)], [(4, 4)]) == wp.step([(0, 2)], [(4, 4)])


@pytest.mark.parametrize("name", ["qtable-gpibt", "qtable-wppl"])
def test_the_fleet_delivers_with_the_learned_planners(name):
    from curricula.train import train_policy
    from warehouse.fleet import FleetSim, QueuedTask
    from warehouse.layout import default_layout

    lay = default_layout()
    policy = train_policy(lay, episodes=(20, 20, 20, 20), seed=0)[0]
    sim = FleetSim.new(lay, policy, 3, 2, seed=1, planner=name)
    assert sim.planner_object.name == name
    tasks = [QueuedTask(k, k % 3, (k + 1) % 3, 0, 3) for k in range(12)]
    for _ in range(200):
        sim.tick(tasks[: sim.idle_robots()])
        taken = {c.task_id for c in sim.changes if c.status == "assigned"}
        tasks = [t for t in tasks if t.id not in taken]
    assert sum(r.deliveries for r in sim.robots) >= 3
    assert sum(r.collisions for r in sim.robots) == 0
