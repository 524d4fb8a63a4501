"""Step limits from the map (`warehouse.limits`)."""

from importlib import resources

import pytest

from warehouse.layout import LayoutError, default_layout, generate_layout, parse_layout
from warehouse.limits import DEFAULT_FLOOR, default_max_steps, longest_route


def test_default_layout_keeps_the_thesis_limit():
    lay = default_layout()
    route = longest_route(lay)
    # Robot 0 starts one step below desk 0 at (0, 4); its farthest goal is (12, 15): 23 steps away.
    assert route.lead == 1
    assert route.steps == 1 + 2 * 23
    assert default_max_steps(lay) == DEFAULT_FLOOR == 200


def test_hand_computed_corridor():
    lay = parse_layout("D....G\nR.....\n")
    route = longest_route(lay)
    assert (route.steps, route.lead, route.goal) == (1 + 2 * 5, 1, 0)
    assert default_max_steps(lay, floor=1) == 33
    assert default_max_steps(lay, factor=2.0, floor=1) == 22
    # Random starts: the farthest cell from the desk, (1, 5), is 6 steps away.
    assert longest_route(lay, starts="random").steps == 6 + 10


def test_big_map_limit_follows_the_longest_route():
    text = resources.files("warehouse").joinpath("layouts/big_64.txt").read_text()
    lay = parse_layout(text, name="big_64")
    route = longest_route(lay)
    desk = lay.desks[route.robot % len(lay.desks)]
    dist = lay.distances_to(lay.index(desk))
    # The bound is attained: no robot/goal pair is longer.
    for i, start in enumerate(lay.robot_starts):
        d = lay.distances_to(lay.index(lay.desks[i % len(lay.desks)]))
        for g in lay.goals:
            assert d[lay.index(start)] + 2 * d[lay.index(g)] <= route.steps
    assert route.steps == dist[lay.index(lay.robot_starts[route.robot])] + 2 * dist[lay.index(lay.goals[route.goal])]
    limit = default_max_steps(lay)
    assert limit == 3 * route.steps > 200
    assert default_max_steps(lay, starts="random") > limit


def test_generated_41_matches_the_issue_scale():
    # The 41x41 generated warehouse with 8 robots needed more than 200 steps (328 worked).
    assert default_max_steps(generate_layout(41, 41, robots=8)) >= 328


def test_bad_arguments_are_named():
    lay = default_layout()
    with pytest.raises(LayoutError, match="robots: 5 robots but the layout has only 3"):
        longest_route(lay, robots=5)
    assert longest_route(lay, robots=5, starts="random").steps > 0
    with pytest.raises(ValueError, match="factor"):
        default_max_steps(lay, factor=0)
    with pytest.raises(ValueError, match="floor"):
        default_max_steps(lay, floor=0)
    with pytest.raises(ValueError, match="starts"):
        longest_route(lay, starts="anywhere")  # type: ignore[arg-type]
