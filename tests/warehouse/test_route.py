"""The section-3.1 planner: reward terms, validation, and the thesis's qualitative results on Maps 1-4."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from warehouse.route import (
    Priorities,
    RouteConfig,
    RouteError,
    builtin_maps,
    closest_obstacles,
    load_map,
    parse_grid,
    parse_priorities,
    path_metrics,
    plan_route,
    safety_reward,
)

LENGTH_ENERGY = Priorities(length=2, safety=0, energy=1.5, min_dist=3, obstacles=10)
ALL_THREE = Priorities(length=2, safety=1, energy=2, min_dist=3, obstacles=10)


def corner_goal(name: str) -> tuple[int, int]:
    grid = load_map(name)
    return grid.height - 1, grid.width - 1


@pytest.mark.parametrize(
    ("text", "field"),
    [("length=-1", "length"), ("safety=nan", "safety"), ("energy=inf", "energy"), ("speed=1", "speed"),
     ("length=2,length=3", "length"), ("length", "length"), ("safety=abc", "safety"), ("", "at least one")],
)
def test_bad_priorities_name_the_field(text: str, field: str) -> None:
    with pytest.raises(RouteError, match=field):
        parse_priorities(text)


@pytest.mark.parametrize("min_dist", [0.0, -1.0, math.nan])
def test_min_dist_must_be_positive(min_dist: float) -> None:
    with pytest.raises(RouteError, match="min_dist"):
        Priorities(min_dist=min_dist)


def test_obstacles_must_be_a_positive_integer() -> None:
    with pytest.raises(RouteError, match="obstacles"):
        Priorities(obstacles=0)


def test_unnamed_priorities_weigh_zero() -> None:
    p = parse_priorities("safety=1.5", min_dist=2, obstacles=4)
    assert (p.length, p.safety, p.energy, p.min_dist, p.obstacles) == (0.0, 1.5, 0.0, 2, 4)


def test_movingai_header_and_obstacle_symbols() -> None:
    grid = parse_grid("type octile\nheight 2\nwidth 3\nmap\n.@.\nT.G\n", "m")
    assert grid.free.tolist() == [[True, False, True], [False, True, True]]
    with pytest.raises(RouteError, match="row 1 has 2 cells"):
        parse_grid("...\n..\n", "m")


def test_cells_outside_or_on_obstacles_are_refused() -> None:
    grid = load_map("map1")
    with pytest.raises(RouteError, match="goal 30,30 is outside"):
        plan_route(grid, (30, 30))
    with pytest.raises(RouteError, match="start 19,0 is an obstacle"):
        plan_route(grid, (19, 19), (19, 0))


def test_closest_obstacles_match_a_brute_force_count() -> None:
    rng = np.random.default_rng(3)
    free = rng.random((13, 17)) > 0.25
    grid = parse_grid("\n".join("".join("." if f else "#" for f in row) for row in free))
    got = closest_obstacles(grid, 6)
    obstacles = np.argwhere(~free)
    for r in range(free.shape[0]):
        for c in range(free.shape[1]):
            d = np.sort(np.hypot(obstacles[:, 0] - r, obstacles[:, 1] - c))[:6]
            assert np.allclose(got[r, c], d)


def test_safety_reward_is_eq_3_2() -> None:
    # One obstacle at distance 1 and one at sqrt(2) from cell (1, 1), nothing else within reach.
    grid = parse_grid("#....\n.....\n..#..\n.....\n.....\n")
    dists = closest_obstacles(grid, 2)
    r = safety_reward(dists, Priorities(safety=2.0, min_dist=3.0, obstacles=2))
    expected = -2.0 * (3.0 - math.sqrt(2)) - 2.0 * (3.0 - math.sqrt(2))  # both obstacles sqrt(2) away
    assert r[1, 1] == pytest.approx(expected)
    assert r[4, 4] == pytest.approx(-2.0 * (3.0 - math.hypot(2, 2)))  # the far one is beyond MinDist
    assert safety_reward(dists, Priorities(safety=0.0))[1, 1] == 0.0


def test_path_metrics_count_length_turns_and_distance() -> None:
    grid = parse_grid("....\n....\n...#\n")
    dists = closest_obstacles(grid, 1)
    length, obstacle, turns = path_metrics([(0, 0), (0, 1), (1, 2), (2, 2)], dists)
    assert length == pytest.approx(2 + math.sqrt(2))
    assert turns == 2
    assert obstacle == pytest.approx(np.mean([math.hypot(2, 3), math.hypot(2, 2), math.hypot(1, 1), 1.0]))


def test_same_seed_same_policy() -> None:
    grid = load_map("map2")
    a = plan_route(grid, (19, 19), (0, 0), ALL_THREE, RouteConfig(episodes=20_000, seed=4))
    b = plan_route(grid, (19, 19), (0, 0), ALL_THREE, RouteConfig(episodes=20_000, seed=4))
    assert np.array_equal(a.policy, b.policy) and a.path == b.path


def test_the_built_in_maps_are_the_thesis_four() -> None:
    assert builtin_maps() == ["map1", "map2", "map3", "map4"]


@pytest.mark.parametrize("name", ["map1", "map2", "map3", "map4"])
def test_both_priority_sets_reach_the_goal_from_every_free_cell(name: str) -> None:
    grid = load_map(name)
    for priorities in (LENGTH_ENERGY, ALL_THREE):
        result = plan_route(grid, corner_goal(name), (0, 0), priorities)
        assert result.reached
        assert result.coverage == 1.0
        assert result.path[0] == (0, 0) and result.path[-1] == corner_goal(name)


def test_map1_the_safe_set_leaves_the_corridor_for_the_clear_way() -> None:
    # Fig. 27: length and energy go down the diagonal corridor; with safety the route runs along the
    # top and down the right side: longer, and farther from the obstacles.
    grid = load_map("map1")
    short = plan_route(grid, (19, 19), (0, 0), LENGTH_ENERGY)
    safe = plan_route(grid, (19, 19), (0, 0), ALL_THREE)
    assert safe.path_length > short.path_length
    assert safe.obstacle_distance > short.obstacle_distance + 1.0
    corridor = {(r, c) for r in range(4, 15) for c in range(4, 15) if abs(r - c) <= 1}
    assert len(corridor & set(short.path)) >= 8
    assert not corridor & set(safe.path)


def test_energy_weight_straightens_the_route() -> None:
    grid = parse_grid("\n".join(["." * 12] * 12))
    turning = plan_route(grid, (11, 6), (0, 0), Priorities(length=2, energy=0), RouteConfig(seed=1))
    straight = plan_route(grid, (11, 6), (0, 0), Priorities(length=2, energy=8), RouteConfig(seed=1))
    assert straight.reached and turning.reached
    assert straight.turns <= 1
    assert straight.turns <= turning.turns


def test_cli_json_and_errors(tmp_path: object) -> None:
    cmd = [sys.executable, "-m", "warehouse.cli", "route", "map1", "--goal", "19,19", "--start", "0,0",
           "--priorities", "length=2,safety=1,energy=2", "--episodes", "30000", "--json"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    data = json.loads(out.stdout)
    for key in ("reached", "path_length", "obstacle_distance", "turns", "seconds", "coverage"):
        assert key in data
    assert data["priorities"] == {"length": 2.0, "safety": 1.0, "energy": 2.0, "min_dist": 3.0, "obstacles": 10}
    bad = subprocess.run([*cmd[:-1], "--min-dist", "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "min_dist must be a finite number > 0" in bad.stderr
    bad = subprocess.run([*cmd[:5], "--goal", "19"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--goal must be ROW,COL" in bad.stderr
