"""Route metrics on hand-made tiny cases: known path, known turns, known distances."""

import math

import numpy as np
import pytest

from warehouse.path_metrics import METRIC_KEYS, PathMetrics, cell_obstacle_distance, turn_quarters


def _grid(h: int = 5, w: int = 5, walls: tuple[tuple[int, int], ...] = ()) -> np.ndarray:
    free = np.ones((h, w), bool)
    for r, c in walls:
        free[r, c] = False
    return free


def _cell(r: int, c: int, w: int = 5) -> int:
    return r * w + c


def test_an_l_shaped_path_with_a_wait_and_a_reversal():
    m = PathMetrics(_grid(), robots=1)
    # right, right, wait, down (90°: 1), down, up (180°: 2): 5 cells, 3 quarter turns
    for cell in [(0, 0), (0, 1), (0, 2), (0, 2), (1, 2), (2, 2), (1, 2)]:
        m.update([_cell(*cell)])
    s = m.summary(deliveries=1)
    assert s["path_length_mean"] == 5.0
    assert s["turns_per_delivery"] == 3.0
    assert s["human_distance_mean"] is None and s["human_distance_min"] is None
    assert s["ticks_near_humans"] == 0
    assert s["obstacle_distance_mean"] is None  # no obstacle on the map
    assert list(s) == list(METRIC_KEYS)


def test_a_wait_keeps_the_heading():
    m = PathMetrics(_grid(), robots=1)
    for cell in [(0, 0), (0, 1), (0, 1), (0, 1), (0, 2)]:
        m.update([_cell(*cell)])
    assert m.turns == 0.0 and m.length == 2.0


def test_deliveries_divide_and_none_without_deliveries():
    m = PathMetrics(_grid(), robots=2)
    m.update([_cell(0, 0), _cell(4, 4)])
    m.update([_cell(0, 1), _cell(3, 4)], deliveries=1)
    m.update([_cell(1, 1), _cell(3, 4)], deliveries=1)
    s = m.summary()
    assert s["path_length_mean"] == 1.5  # three cells over two deliveries
    assert s["turns_per_delivery"] == 0.5  # robot 0 turned once
    assert PathMetrics(_grid(), robots=1).summary()["path_length_mean"] is None


def test_human_distances_are_euclidean_and_near_is_strict():
    m = PathMetrics(_grid(), robots=2, min_dist=3)
    # robot 0 at (0,0), human at (0,3): distance 3, not near; robot 1 at (4,4): sqrt(1 + 1) to (3,3)
    m.update([_cell(0, 0), _cell(4, 4)], humans=[_cell(0, 3), _cell(3, 3)])
    assert m.nearest_human.tolist() == pytest.approx([3.0, math.sqrt(2)])
    assert m.near.tolist() == [False, True]
    m.update([_cell(0, 1), _cell(4, 4)], humans=[_cell(0, 3), _cell(3, 3)])
    s = m.summary()
    assert s["ticks_near_humans"] == 3  # robot 1 twice, robot 0 at distance 2 once
    assert s["human_distance_min"] == pytest.approx(math.sqrt(2))
    assert s["human_distance_mean"] == pytest.approx((3 + 2 + 2 * math.sqrt(2)) / 4)


def test_the_route_counters_restart_per_robot():
    m = PathMetrics(_grid(), robots=2)
    m.update([_cell(0, 0), _cell(4, 0)], humans=[_cell(2, 2)])
    m.update([_cell(0, 1), _cell(4, 1)], humans=[_cell(2, 2)])
    m.update([_cell(1, 1), _cell(4, 1)], humans=[_cell(2, 2)])
    r0 = m.take_route(0)
    assert (r0.length, r0.turns) == (2.0, 1.0)
    assert r0.human_min == pytest.approx(math.sqrt(2))
    again = m.take_route(0)
    assert (again.length, again.turns, again.human_min) == (0.0, 0.0, None)
    r1 = m.take_route(1)
    assert r1.length == 1.0 and r1.human_min == pytest.approx(math.sqrt(4 + 1))
    with pytest.raises(ValueError, match="robot"):
        m.take_route(2)


def test_obstacle_distance_is_the_mean_over_the_n_closest_obstacles():
    free = _grid(1, 5, walls=((0, 0), (0, 4)))
    per_cell = cell_obstacle_distance(free, 2)
    assert per_cell[0, 1] == pytest.approx((1 + 3) / 2)
    assert per_cell[0, 2] == pytest.approx(2.0)
    m = PathMetrics(free, robots=1, obstacles=2)
    m.update([1])
    m.update([2])
    assert m.summary()["obstacle_distance_mean"] == pytest.approx((2.0 + 2.0) / 2)
    # with one obstacle counted the cell (0, 1) is 1 from the nearest
    one = PathMetrics(free, robots=1, obstacles=1)
    one.update([1])
    assert one.summary()["obstacle_distance_mean"] == 1.0


def test_inactive_robots_are_not_measured_and_a_new_episode_is_no_move():
    m = PathMetrics(_grid(), robots=2)
    m.update([_cell(0, 0), _cell(4, 4)], humans=[_cell(4, 3)], active=[True, False])
    assert m.near.tolist() == [False, False]
    assert m.robot_ticks == 1 and m.near_ticks == 0
    m.start_episode()
    m.update([_cell(3, 3), _cell(0, 0)], humans=[_cell(4, 3)])
    assert m.length == 0.0  # the reset moved nobody
    assert m.near_ticks == 1


def test_diagonal_moves_count_their_length_and_half_turns():
    assert turn_quarters((0, 1), (1, 1)) == pytest.approx(0.5)
    assert turn_quarters((0, 1), (0, -1)) == pytest.approx(2.0)
    m = PathMetrics(_grid(), robots=1)
    for cell in [(0, 0), (1, 1), (1, 2)]:
        m.update([_cell(*cell)])
    assert m.length == pytest.approx(1 + math.sqrt(2)) and m.turns == pytest.approx(0.5)


@pytest.mark.parametrize("kwargs,field", [({"min_dist": 0}, "min_dist"), ({"min_dist": float("nan")}, "min_dist"),
                                          ({"obstacles": 0}, "obstacles"), ({"robots": -1}, "robots")])
def test_bad_settings_name_the_field(kwargs, field):
    args = {"robots": 1, **kwargs}
    with pytest.raises(ValueError, match=field):
        PathMetrics(_grid(), **args)


def test_bad_ticks_name_the_argument_and_change_nothing():
    m = PathMetrics(_grid(), robots=2)
    m.update([0, 1])
    with pytest.raises(ValueError, match="robots: expected 2"):
        m.update([0])
    with pytest.raises(ValueError, match="humans: cell 25"):
        m.update([0, 1], humans=[25])
    with pytest.raises(ValueError, match="deliveries"):
        m.update([0, 1], deliveries=-1)
    assert m.robot_ticks == 2 and m.length == 0.0


def test_a_whole_episode_at_once_is_the_same_as_tick_by_tick():
    rng = np.random.default_rng(4)
    free = _grid(6, 6, walls=((2, 2), (3, 3)))
    cells = np.flatnonzero(free.ravel())
    pos = [rng.choice(cells, 3) for _ in range(40)]
    hum = [rng.choice(cells, 2) for _ in range(40)]
    act = [rng.random(3) < 0.8 for _ in range(40)]
    one, many = PathMetrics(free, 3), PathMetrics(free, 3)
    one.start_episode()
    for p, h, a in zip(pos, hum, act, strict=True):
        one.update(p, h, active=a)
    many.update_episode(np.array(pos), np.array(hum), np.array(act))
    assert one.summary(5) == many.summary(5)
    assert one.route_length.tolist() == many.route_length.tolist()
    assert one.near.tolist() == many.near.tolist()
    with pytest.raises(ValueError, match="humans: expected 40 ticks"):
        many.update_episode(np.array(pos), np.array(hum[:3]))
