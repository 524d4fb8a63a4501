"""The wait action: masks, the rules, transfer 4 -> 5, configurations, policy files old and new, evaluation, fleet."""

import json
from dataclasses import replace

import numpy as np
import pytest

from curricula.manager import CurriculumManager
from curricula.stages import make_strategy
from curricula.train import train_policy
from curricula.transfer import transfer_q, widen
from warehouse.evaluation import default_rules, evaluate
from warehouse.fleet import FleetSim, QueuedTask
from warehouse.layout import default_layout, parse_layout
from warehouse.observation import flat_layout
from warehouse.policy import FORMAT_VERSION, Policy, PolicyError, load_policy_bytes
from warehouse.qlearning import FAITHFUL, TUNED, TUNED4, allowed_moves, stage_action_count
from warehouse.rules import GreedyRules
from warehouse.sim import CRASH_ROBOT, WAIT, WarehouseConfig, WarehouseSim, make_grid

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
SMALL = (20, 20, 20, 30)


def sim_at(text, stage=4, **kw):
    s = WarehouseSim(WarehouseConfig(layout=parse_layout(text), stage=stage, wait=True, **kw))
    s.reset(seed=0)
    return s


def test_the_wait_is_a_fifth_action_always_in_the_static_mask():
    four = make_grid(WarehouseConfig(stage=4))
    five = make_grid(WarehouseConfig(stage=4, wait=True))
    assert four.nbrs.shape[1] == 4 and five.nbrs.shape[1] == 5
    assert (five.nbrs[:, WAIT] == np.arange(five.nbrs.shape[0])).all()
    floor = ~five.blocked
    assert (five.static_mask[floor, WAIT] == 1).all()
    assert (five.static_mask[:, :4] == four.static_mask).all()
    assert five.reverse.tolist() == [1, 0, 3, 2, -1]


def test_the_dynamic_mask_allows_a_wait_only_while_a_neighbour_is_contested():
    static = [1, 1, 1, 1, 1]
    assert allowed_moves(static, 0, -1, True, True) == [1, 1, 1, 1, 0]  # nothing to wait for
    assert allowed_moves(static, 0, -1, False, True) == [1, 1, 1, 1, 1]  # no dynamic mask: always
    # Every move contested: with four actions the robot must still move, with five it waits.
    assert allowed_moves(static[:4], 0b1111, -1, True, True) == [1, 1, 1, 1]
    assert allowed_moves(static, 0b1111, -1, True, True) == [0, 0, 0, 0, 1]
    assert allowed_moves(static, 0b0001, -1, True, True) == [0, 1, 1, 1, 1]


def test_no_reversal_counts_moves_only_and_a_wait_clears_it():
    # In a dead end (only `down` open) after moving up: the reversal is the only move, so it stays open.
    assert allowed_moves([0, 1, 0, 0, 1], 0, UP, True, True) == [0, 1, 0, 0, 0]
    assert allowed_moves([1, 1, 0, 0, 1], 0b0001, UP, True, True) == [0, 1, 0, 0, 1]  # up contested: back or wait
    # Open floor after moving up: down is forbidden; after a wait nothing is.
    assert allowed_moves([1, 1, 1, 1, 1], 0b0001, UP, True, True)[DOWN] == 0
    assert allowed_moves([1, 1, 1, 1, 1], 0b0001, WAIT, True, True)[DOWN] == 1


def test_a_waiting_robot_keeps_its_cell_and_pays_the_wait_cost():
    s = sim_at("R...\nD..G\n", wait_cost=1.0)
    cell = int(s.pos[0])
    assert s.step([WAIT]) == [-1.0]
    assert s.pos[0] == cell and s.active[0] and s.robot_at[cell] == 0 and s.occ[cell] == 1
    assert s.metrics[0].steps == 1 and s.metrics[0].collisions == 0
    free = sim_at("R...\nD..G\n")
    assert free.step([WAIT]) == [0.0]  # default: waiting costs time only through discounting


def test_moving_into_a_waiting_robot_is_a_collision():
    s = sim_at("RR..\nD..G\n")
    assert s.step([WAIT, LEFT]) == [-100.0, -100.0]
    assert all(m.outcome == CRASH_ROBOT for m in s.metrics)


def test_a_waiting_robot_beside_a_mover_is_safe():
    s = sim_at("RR..\nD..G\n")
    assert s.step([WAIT, RIGHT]) == [0.0, 0.0]
    assert list(s.active) == [True, True]
    s2 = sim_at("R.R.\nD..G\n")
    s2.step([WAIT, LEFT])  # robot 1 moves next to the waiting robot 0: no collision
    assert list(s2.active) == [True, True]


def test_a_wait_at_the_goal_earns_nothing():
    s = sim_at("R.G\nD..\n")
    s.legs[0] = [0, 1, 0]
    s.leg[0] = 1  # heading to the goal
    assert s.step([RIGHT]) == [0.0]
    assert s.step([RIGHT]) == [100.0]  # the delivery
    assert s.step([WAIT]) == [0.0] and s.metrics[0].deliveries == 1


def test_transfer_4_to_5_carries_the_moves_and_gives_the_wait_the_row_minimum():
    src = np.array([[10.0, 7.0, 2.0, 6.5], [-1.0, -2.0, -3.0, -4.0], [0.0, 0.0, 0.0, 0.0]])
    out = transfer_q(src, np.array([0, 1, 2]), np.zeros((3, 5)))
    assert out.shape == (3, 5)
    assert out[0].tolist() == [6.0, pytest.approx(4.2), 0.0, pytest.approx(3.9), 0.0]
    assert out[1].tolist() == [0.0] * 5  # nothing carried: wait = moves = initial
    assert (out[:, 4] == out[:, :4].min(axis=1)).all()
    same = transfer_q(src, np.array([0, 1, 2]), np.zeros((3, 4)))
    assert (out[:, :4] == same).all()  # the moves exactly as a 4 -> 4 transfer
    five = np.hstack([src, np.full((3, 1), 9.0)])
    assert transfer_q(five, np.array([0, 1, 2]), np.zeros((3, 5)))[0, 4] == pytest.approx(5.4)  # 5 -> 5 as usual
    with pytest.raises(ValueError, match="5-action table into a 4-action stage"):
        transfer_q(five, np.array([0, 1, 2]), np.zeros((3, 4)))
    assert widen(src, 5)[:, 4].tolist() == [2.0, -4.0, 0.0]
    with pytest.raises(ValueError, match="cannot carry"):
        widen(five, 4)


def test_faithful_and_tuned4_have_four_actions_tuned_waits_where_there_are_dynamic_obstacles():
    assert not FAITHFUL.wait and not TUNED4.wait and TUNED.wait
    assert [stage_action_count(TUNED, st) for st in (1, 2, 3, 4)] == [4, 4, 5, 5]
    assert stage_action_count(TUNED, 2, robots=2) == 5
    assert stage_action_count(TUNED4, 4) == stage_action_count(FAITHFUL, 4) == 4
    for hp, width in ((FAITHFUL, 4), (TUNED4, 4), (TUNED, 5)):
        res = CurriculumManager(hp=hp, seed=0).run(make_strategy("tl-cl", (5, 5, 5, 5)))
        assert res.tables.shape[2] == width


def test_tuned_curriculum_enters_stage_3_with_the_widening_rule():
    from curricula.stages import StageSpec

    mgr = CurriculumManager(hp=TUNED, seed=1)
    two = mgr.run(make_strategy("tl", (300, 1)))  # stage 3 (one robot, humans) then 4: both 5 actions
    assert two.tables.shape[2] == 5
    n = mgr.encoding.n_states
    prev = np.random.default_rng(0).normal(10.0, 5.0, size=(1, n, 4))
    for entry in ("transfer", "reuse"):
        got = mgr._enter(StageSpec(3, 1, entry), prev, False, 1, True, 5)
        assert got.shape == (1, n, 5)
        assert (got[0, :, 4] == got[0, :, :4].min(axis=1)).all()
    assert (mgr._enter(StageSpec(3, 1, "reuse"), prev, False, 1, True, 5)[0, :, :4] == prev[0]).all()


def _old_format_bytes(policy: Policy) -> bytes:
    """`policy` (4 actions) as a file of format 1: no n_actions, no wait fields."""
    meta = json.loads(json.dumps(policy.metadata))
    meta["format_version"] = 1
    meta.pop("n_actions")
    meta["hyperparameters"].pop("wait")
    meta["hyperparameters"].pop("wait_cost")
    return Policy(q_tables=policy.q_tables, metadata=meta, layout=policy.layout).to_bytes()


def test_an_old_four_action_policy_file_loads_and_evaluates():
    trained, _ = train_policy(default_layout(), episodes=SMALL, seed=0, hp=TUNED4)
    old = load_policy_bytes(_old_format_bytes(trained))
    assert old.metadata["format_version"] == 1
    assert old.n_actions == 4 and not old.wait and not old.hyperparameters.wait
    ev_old = evaluate(old, episodes=20, seed=0)
    ev_new = evaluate(load_policy_bytes(trained.to_bytes()), episodes=20, seed=0)
    assert ev_old == ev_new  # same tables, same world: the same episodes
    sim = FleetSim.new(default_layout(), old, 3, 2, seed=0)
    for _ in range(30):
        sim.tick([QueuedTask(1, 0, 1, 0, 3)] if sim.tick_count == 0 else [])


def test_policy_file_records_the_action_count_and_checks_it():
    trained, _ = train_policy(default_layout(), episodes=SMALL, seed=0)
    assert trained.metadata["format_version"] == FORMAT_VERSION == 2
    assert trained.metadata["n_actions"] == 5 and trained.q_tables.shape[2] == 5
    loaded = load_policy_bytes(trained.to_bytes())
    assert loaded.wait and loaded.hyperparameters.wait
    bad = json.loads(json.dumps(trained.metadata))
    bad["n_actions"] = 4
    with pytest.raises(PolicyError) as err:
        load_policy_bytes(Policy(trained.q_tables, bad, trained.layout).to_bytes())
    assert err.value.field == "q_tables"
    bad["n_actions"] = 7
    with pytest.raises(PolicyError) as err:
        load_policy_bytes(Policy(trained.q_tables, bad, trained.layout).to_bytes())
    assert err.value.field == "metadata.n_actions"
    bad = json.loads(json.dumps(trained.metadata))
    bad["hyperparameters"]["wait"] = False
    with pytest.raises(PolicyError) as err:
        load_policy_bytes(Policy(trained.q_tables, bad, trained.layout).to_bytes())
    assert err.value.field == "metadata.n_actions"
    bad = json.loads(json.dumps(trained.metadata))
    del bad["n_actions"]
    with pytest.raises(PolicyError) as err:
        load_policy_bytes(Policy(trained.q_tables, bad, trained.layout).to_bytes())
    assert err.value.field == "metadata.n_actions"


def test_greedy_evaluation_with_five_actions_waits_and_works():
    trained, _ = train_policy(default_layout(), seed=0)  # the thesis schedule: about a second
    ev = evaluate(trained, episodes=50, seed=0, rules=replace(default_rules(trained), loop_break=0))
    assert ev.success_rate > 0.9 and ev.collision_rate < 0.05
    from warehouse.qlearning import run_episodes

    env = WarehouseConfig(stage=4, wait=True)
    seen: list[int] = []
    run_episodes(trained.q_tables.copy(), [0, 1, 2], env, trained.hyperparameters, 20, np.random.default_rng(5),
                 learn=False, on_step=lambda sim, acts, rew: seen.extend(acts))
    assert WAIT in seen  # the learned policy does use the wait
    with pytest.raises(ValueError, match=r"WarehouseConfig.wait=False"):
        run_episodes(trained.q_tables.copy(), [0, 1, 2], replace(env, wait=False), trained.hyperparameters, 1,
                     np.random.default_rng(0), learn=False)


@pytest.mark.parametrize("planner", ["qtable", "qtable-greedy"])
def test_the_fleet_serves_five_action_tables_without_collisions(planner):
    trained, _ = train_policy(default_layout(), episodes=SMALL, seed=0)
    policy = load_policy_bytes(trained.to_bytes())
    sim = FleetSim.new(default_layout(), policy, 3, 2, seed=1, planner=planner)
    rng = np.random.default_rng(2)
    pending = [QueuedTask(i, int(rng.integers(3)), int(rng.integers(3)), 0, 3) for i in range(10)]
    for _ in range(400):
        cells_before = [r.cell for r in sim.robots]
        changes = sim.tick(pending[: sim.idle_robots()])
        taken = {c.task_id for c in changes if c.status == "assigned"}
        pending = [p for p in pending if p.id not in taken]
        cells = [r.cell for r in sim.robots]
        assert len(set(cells)) == len(cells)
        assert all(c not in set(sim.humans) for c in cells)
        assert len(cells_before) == len(cells)
    assert sim.collisions == 0


def test_env_and_flat_observation_follow_the_action_count():
    from warehouse.env import WarehouseEnv

    env = WarehouseEnv(WarehouseConfig(stage=4, wait=True), observation="dict")
    obs, _ = env.reset(seed=0)
    assert env.action_space("robot_0").n == 5
    assert obs["robot_0"]["action_mask"].shape == (5,) and obs["robot_0"]["action_mask"][WAIT] == 1
    _, _, terms, _, _ = env.step(dict.fromkeys(env.agents, WAIT))
    assert not any(terms.values())
    with pytest.raises(ValueError, match="expected 0–4"):
        env.step(dict.fromkeys(env.agents, 5))
    four, five = flat_layout(default_layout(), 2), flat_layout(default_layout(), 2, 5)
    assert five.size == four.size + 1
    flat = WarehouseEnv(WarehouseConfig(stage=4, wait=True), observation="flat")
    fobs, _ = flat.reset(seed=0)
    assert fobs["robot_0"].shape == (five.size,)


def _waiting_policy(text: str, robots: int):
    """Shortest-path move values (`initial_q_table`, "shortest-path") and a wait worth more than any
    move: a greedy robot waits whenever the dynamic mask lets it (a neighbour is contested)."""
    from warehouse.encoding import StateEncoding
    from warehouse.policy import make_policy
    from warehouse.qlearning import initial_q_table

    lay = parse_layout(text)
    enc = StateEncoding.for_layout(TUNED.encoding, lay)
    q = initial_q_table(enc, lay, "shortest-path", 100.0, TUNED.gamma, n_actions=5)
    q[:, WAIT] = 1000.0
    return make_policy(np.stack([q] * robots), lay, TUNED, strategy="tl-cl", schedule=(1, 1, 1, 1), seed=0,
                       robots=robots, humans=None, max_steps=120, stage_success=[0, 0, 0, 0], training_seconds=0.0)


# Two robots start side by side: each one's neighbour cell holds the other, so both may wait, and
# with this table both do, for ever (a mutual wait).
SIDE_BY_SIDE = "D.......G\n.........\nRR.......\n.........\nD.......G\n"


def test_a_mutual_wait_lasts_to_the_step_limit_without_wait_breaking():
    policy = _waiting_policy(SIDE_BY_SIDE, 2)
    ev = evaluate(policy, episodes=5, seed=0, rules=replace(default_rules(policy), wait_break=0, loop_break=0))
    assert ev.wait_break == 0 and ev.waits_broken == 0
    assert ev.success_rate == 0.0 and ev.truncation_rate == 1.0 and ev.mean_steps == 120


def test_wait_breaking_moves_a_robot_on_after_w_waits_and_counts_it():
    from warehouse.evaluation import WAIT_BREAK_TICKS

    policy = _waiting_policy(SIDE_BY_SIDE, 2)
    ev = evaluate(policy, episodes=5, seed=0, rules=replace(default_rules(policy), loop_break=0))
    assert ev.wait_break == WAIT_BREAK_TICKS > 0
    assert ev.waits_broken > 0
    assert ev.success_rate == 1.0 and ev.collision_rate == 0.0 and ev.truncation_rate == 0.0
    # Breaking after one wait instead of five: fewer ticks lost, and never more broken waits than waits.
    quick = evaluate(policy, episodes=5, seed=0, rules=replace(default_rules(policy), loop_break=0, wait_break=1))
    assert quick.success_rate == 1.0 and quick.mean_steps < ev.mean_steps


def test_break_wait_takes_the_best_allowed_move_only_after_w_waits():
    from warehouse import core

    nbrs = np.array([[-1, -1, -1, 1, 0], [-1, -1, 0, 2, 1], [-1, -1, 1, -1, 2]], np.int64)  # a 1x3 corridor
    tables = np.array([[[0.0, 0.0, 3.0, 2.0, 9.0]]])
    dist = np.array([[2, 1, 0]], np.int64)  # destination: cell 2
    masks = np.array([[0, 0, 1, 1, 1]], np.int8)
    args = (nbrs, tables, 0, 0, masks, 0, 1)
    assert core.break_wait(*args, WAIT, 4, 5, dist, 0) == WAIT  # not yet waited 5 ticks
    assert core.break_wait(*args, WAIT, 5, 5, dist, 0) == LEFT  # the higher Q-value
    assert core.break_wait(*args, RIGHT, 9, 5, dist, 0) == RIGHT  # a move is left alone
    tables[0, 0, LEFT] = 2.0
    assert core.break_wait(*args, WAIT, 5, 5, dist, 0) == RIGHT  # equal values: nearer the destination
    masks[0, :4] = 0
    assert core.break_wait(*args, WAIT, 50, 5, dist, 0) == WAIT  # no allowed move: the wait stays


def test_wait_breaking_rejects_negative_thresholds():
    # (That training ignores the rule is checked with loop breaking's in test_evaluation_generalises.py.)
    with pytest.raises(ValueError, match="wait_break"):
        GreedyRules(wait_break=-1)


def test_the_default_loop_break_follows_the_action_set():
    from warehouse.evaluation import LOOP_BREAK_VISITS, LOOP_BREAK_VISITS_WAIT, default_loop_break

    five = _waiting_policy(SIDE_BY_SIDE, 2)
    four = Policy(q_tables=five.q_tables[:, :, :4].copy(), metadata={**five.metadata, "n_actions": 4,
                  "hyperparameters": {**five.metadata["hyperparameters"], "wait": False}}, layout=five.layout)
    assert (default_loop_break(five), default_loop_break(four)) == (LOOP_BREAK_VISITS_WAIT, LOOP_BREAK_VISITS) == (8, 3)
    assert evaluate(five, episodes=1, seed=0).loop_break == 8
    assert evaluate(four, episodes=1, seed=0).loop_break == 3
