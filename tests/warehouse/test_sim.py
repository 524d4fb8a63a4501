import pickle

import numpy as np
import pytest

from warehouse import core
from warehouse.layout import parse_layout
from warehouse.sim import (
    CRASH_HUMAN,
    CRASH_ROBOT,
    CRASH_STATIC,
    SUCCESS,
    WarehouseConfig,
    WarehouseSim,
)

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def sim_at(text, stage, robots=None, humans=None, **kw):
    cfg = WarehouseConfig(layout=parse_layout(text), stage=stage, robots=robots, humans=humans, **kw)
    s = WarehouseSim(cfg)
    s.reset(seed=0)
    return s


def place(sim, i, cell, dest_leg=None):
    sim.place(i, cell)


def test_stage1_off_grid_stays_without_penalty_and_shelves_absent():
    s = sim_at("D#G\n...\n", stage=1)
    s.legs[0] = [1]  # goal
    place(s, 0, (0, 0))
    assert s.step([UP]) == [0.0]
    assert s.pos[0] == 0 and s.active[0]
    s.step([RIGHT])  # through the shelf cell: stage 1 has no obstacles
    assert s.pos[0] == 1
    assert s.step([RIGHT]) == [100.0]
    assert s.metrics[0].outcome == SUCCESS and not s.active[0]


@pytest.mark.parametrize("action,cell", [(UP, (0, 0)), (RIGHT, (0, 0))])
def test_stage2_shelf_or_wall_is_a_collision(action, cell):
    s = sim_at("D#G\n...\n", stage=2)
    s.legs[0] = [1]
    place(s, 0, cell)
    assert s.step([action]) == [-100.0]
    assert s.metrics[0].outcome == CRASH_STATIC
    assert s.metrics[0].collisions == 1
    assert s.done


def test_stage3_moving_into_a_human_is_a_collision():
    s = sim_at("D..G\n.H..\n", stage=3, human_motion="static")
    s.legs[0] = [1]
    place(s, 0, (0, 1))
    assert s.step([DOWN]) == [-100.0]
    assert s.metrics[0].outcome == CRASH_HUMAN


def test_two_robots_entering_one_cell_collide():
    s = sim_at("R.R\nD.G\n", stage=4)
    r = s.step([RIGHT, LEFT])
    assert r == [-100.0, -100.0]
    assert all(m.outcome == CRASH_ROBOT for m in s.metrics)


def test_two_robots_swapping_cells_collide():
    s = sim_at("RR.\nD.G\n", stage=4)
    assert s.step([RIGHT, LEFT]) == [-100.0, -100.0]
    assert all(m.outcome == CRASH_ROBOT for m in s.metrics)


def test_following_a_robot_is_not_a_collision():
    s = sim_at("RR..\nD..G\n", stage=4)
    assert s.step([RIGHT, RIGHT]) == [0.0, 0.0]
    assert list(s.active) == [True, True]


def test_stage4_desk_reward_only_after_goal():
    # Robot starts on its desk: goal first (+K), then back at the desk (+K) ends it.
    s = sim_at("D.G\n...\n", stage=4, robots=1, random_starts=True)
    place(s, 0, (0, 0))
    s.leg[0] = 1
    s.legs[0] = [0, 1, 0]
    assert s.step([RIGHT]) == [0.0]
    assert s.step([RIGHT]) == [100.0]
    assert s.metrics[0].deliveries == 1 and s.active[0]
    assert s.step([LEFT]) == [0.0]
    assert s.step([LEFT]) == [100.0]
    assert s.metrics[0].outcome == SUCCESS


def test_picking_at_the_desk_gives_no_reward():
    s = sim_at("D.G\nR..\n", stage=4)
    assert s.legs[0].tolist() == [0, 1, 0] and s.leg[0] == 0
    assert s.step([UP]) == [0.0]
    assert s.leg[0] == 1


def test_time_limit_truncates():
    s = sim_at("D....G\nR.....\n", stage=4, max_steps=2)
    s.step([RIGHT])
    s.step([LEFT])
    assert s.done and s.truncated
    assert s.metrics[0].outcome == 0


def test_humans_never_enter_shelves_desks_or_robots():
    cfg = WarehouseConfig(stage=4, human_move_prob=1.0, max_steps=10_000)
    s = WarehouseSim(cfg)
    s.reset(seed=1)
    lay = s.layout
    desks = {lay.index(d) for d in lay.desks}
    rng = np.random.default_rng(0)
    for _ in range(500):
        if s.done:
            s.reset()
        s.step([int(a) for a in rng.integers(4, size=s.n_robots)])
        robots = set(s.robot_cells())
        for h in s.humans:
            assert not lay.shelf_mask[h] and h not in desks and h not in robots
        assert len(set(s.humans)) == len(s.humans)


def test_same_seed_same_episode():
    def roll(seed):
        s = WarehouseSim(WarehouseConfig(stage=4))
        s.reset(seed=seed)
        rng = np.random.default_rng(5)
        out = []
        while not s.done:
            out.append((tuple(s.step([int(a) for a in rng.integers(4, size=3)])), tuple(s.pos), tuple(s.humans)))
        return out

    assert roll(3) == roll(3)
    assert roll(3) != roll(4)


def test_occupancy_bits_see_humans_and_higher_priority_robots():
    s = sim_at("R.R\n...\nD.G\n", stage=4)
    # cell (0,1) lies between robot 0 and robot 1: robot 1 yields to robot 0, not the reverse.
    assert s.occupancy_bits(1) & (1 << LEFT)
    assert not s.occupancy_bits(0) & (1 << RIGHT)


@pytest.mark.parametrize("stage,robots,random_starts", [(3, 1, False), (3, 4, False), (4, 3, True)])
def test_no_robot_starts_on_a_human_or_another_robot(stage, robots, random_starts):
    s = WarehouseSim(WarehouseConfig(stage=stage, robots=robots, random_starts=random_starts))
    for seed in range(600):
        s.reset(seed=seed)
        cells = s.robot_cells()
        assert len(set(cells)) == len(cells)
        assert not set(cells) & set(s.humans)


@pytest.mark.parametrize("stage,random_starts", [(1, False), (3, False), (4, False), (4, True)])
def test_a_reset_that_runs_short_of_draws_is_redone_the_same(stage, random_starts):
    # A reset first draws a small block of raw outputs; one that reads past it is redone from the
    # same generator position with the full reserve. Starved of draws (a first block of one
    # output), every reset takes that second path and must give what a normal reset gives.
    cfg = WarehouseConfig(stage=stage, robots=3, humans=2, random_starts=random_starts)
    normal, starved = WarehouseSim(cfg), WarehouseSim(cfg)
    starved._reset_guess = 1
    normal.reset(seed=7)
    starved.reset(seed=7)
    for _ in range(20):
        normal.reset()
        starved.reset()
        for field in ("pos", "active", "leg", "legs", "humans", "occ", "robot_at"):
            np.testing.assert_array_equal(getattr(normal.state, field), getattr(starved.state, field), field)
        assert normal.rng.bit_generator.state == starved.rng.bit_generator.state
        np.testing.assert_array_equal(normal.human_rng.raw, starved.human_rng.raw)
    assert normal.rng.integers(1 << 30) == starved.rng.integers(1 << 30)


@pytest.mark.parametrize("stage,humans,lifelong", [(1, 0, False), (3, 2, False), (4, 2, False), (4, 0, True)])
def test_resets_that_read_ahead_of_their_own_generator_draw_as_resets_that_do_not(stage, humans, lifelong):
    # A sim's own generator (made by a reset from an int seed) is read ahead of: its resets take raw
    # outputs from a block drawn in advance and number the humans' child streams themselves. A
    # generator handed out (`sim.rng`) is drawn from directly at every reset. Both must give the same
    # episodes, and the handed-out generator must be where the direct draws would have left it.
    cfg = WarehouseConfig(stage=stage, robots=3, humans=humans, lifelong=lifelong)
    ahead, direct = WarehouseSim(cfg), WarehouseSim(cfg)
    ahead.reset(seed=11)
    direct.reset(seed=11)
    handed = direct.rng  # from now on direct's resets draw from it directly
    assert direct._ahead is None and not direct._unspawned
    for episode in range(300):  # more than one block drawn ahead (4,096 raw outputs)
        ahead.reset()
        direct.reset()
        for field in ("pos", "active", "leg", "legs", "humans", "occ", "robot_at"):
            np.testing.assert_array_equal(getattr(ahead.state, field), getattr(direct.state, field), field)
        np.testing.assert_array_equal(ahead.human_rng.raw, direct.human_rng.raw)
        if episode % 50 == 0:  # a few ticks too: the humans walk on the same streams
            for _ in range(3):
                actions = [0] * cfg.n_robots
                assert ahead.step(actions) == direct.step(actions)
                np.testing.assert_array_equal(ahead.state.humans, direct.state.humans)
    assert ahead._unspawned == 301  # the first reset (seeded) and 300 more, none spawned yet
    own = ahead.rng  # puts it in step
    assert own.bit_generator.state == handed.bit_generator.state
    assert own.bit_generator.seed_seq.n_children_spawned == handed.bit_generator.seed_seq.n_children_spawned == 301
    assert own.integers(1 << 30, size=5).tolist() == handed.integers(1 << 30, size=5).tolist()
    assert own.spawn(1)[0].integers(1 << 30) == handed.spawn(1)[0].integers(1 << 30)


def test_a_pickled_sim_continues_its_own_generator_exactly():
    cfg = WarehouseConfig(stage=4, robots=3, humans=2)
    sim = WarehouseSim(cfg)
    sim.reset(seed=3)
    for _ in range(5):
        sim.reset()
    copy = pickle.loads(pickle.dumps(sim))
    for _ in range(5):
        sim.reset()
        copy.reset()
        np.testing.assert_array_equal(sim.state.pos, copy.state.pos)
        np.testing.assert_array_equal(sim.human_rng.raw, copy.human_rng.raw)
    assert sim.rng.bit_generator.state == copy.rng.bit_generator.state


@pytest.mark.parametrize("stage,random_starts", [(3, False), (4, True)])
def test_a_reset_that_reads_past_the_draws_at_hand_is_redone_the_same(monkeypatch, stage, random_starts):
    # The own generator's resets keep `_reset_guess` raw outputs at hand, drawn ahead `_AHEAD` at a
    # time; one that reads past them is done again from the same position with the full reserve.
    # Starved (one output at hand, one drawn at a time), every reset takes that path.
    import warehouse.sim as sim_module

    cfg = WarehouseConfig(stage=stage, robots=3, humans=2, random_starts=random_starts)
    normal, starved = WarehouseSim(cfg), WarehouseSim(cfg)
    normal.reset(seed=7)
    assert normal.rng is not None  # handed out: normal's resets draw from it directly
    monkeypatch.setattr(sim_module, "_AHEAD", 1)
    starved._reset_guess = 1
    draws = []
    draw_ahead = starved._draw_ahead
    starved._draw_ahead = lambda r, need: (draws.append(need), draw_ahead(r, need))[1]
    starved.reset(seed=7)
    for _ in range(30):
        normal.reset()
        starved.reset()
        assert starved._own_rng and starved._ahead is not None
        for field in ("pos", "active", "leg", "legs", "humans", "occ", "robot_at"):
            np.testing.assert_array_equal(getattr(normal.state, field), getattr(starved.state, field), field)
    assert core.reset_reserve(3) in draws  # it did run short and was redone
    assert normal.rng.bit_generator.state == starved.rng.bit_generator.state
    assert normal.rng.integers(1 << 30) == starved.rng.integers(1 << 30)
