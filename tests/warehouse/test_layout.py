import numpy as np
import pytest

from warehouse.layout import LayoutError, default_layout, generate_layout, parse_layout


def test_default_layout_matches_thesis_table_11():
    lay = default_layout()
    assert (lay.height, lay.width) == (21, 21)
    assert len(lay.robot_starts) == 3
    assert len(lay.human_starts) == 2
    assert len(lay.desks) == 3
    assert len(lay.shelves) == 20
    assert len(lay.goals) == 3
    # desks along one wall
    assert {r for r, _ in lay.desks} == {0}


def test_reading_order_and_destinations():
    lay = parse_layout("G.D\n...\nD.G\n")
    assert lay.desks == ((0, 2), (2, 0))
    assert lay.goals == ((0, 0), (2, 2))
    assert lay.destinations == lay.desks + lay.goals


def test_comments_blank_lines_and_trailing_space_ignored():
    lay = parse_layout("\n; a comment\nD.G  \n...\n\n")
    assert (lay.height, lay.width) == (2, 3)


@pytest.mark.parametrize(
    ("text", "line", "column", "words"),
    [
        ("D.G\n.x.\n", 2, 2, "unknown character 'x'"),
        ("D.G\n..\n", 2, 3, "row has 2 cells"),
        ("...\n.G.\n", 0, 0, "no operation desk"),
        ("...\n.D.\n", 0, 0, "no delivery goal"),
        ("D#.\n##.\n..G\n", 0, 0, None),  # reachable: D(0,0) is enclosed -> goal unreachable
    ],
)
def test_bad_layouts_name_line_and_column(text, line, column, words):
    with pytest.raises(LayoutError) as exc:
        parse_layout(text)
    if words is not None:
        assert words in str(exc.value)
        assert exc.value.line == line and exc.value.column == column
        if line:
            assert f"line {line}" in str(exc.value)


def test_unreachable_goal_is_located():
    with pytest.raises(LayoutError) as exc:
        parse_layout("D....\n.....\n###..\n#G#..\n")
    assert "goal cannot be reached" in str(exc.value)
    assert (exc.value.line, exc.value.column) == (4, 2)


def test_more_robots_than_start_cells_is_refused():
    from warehouse.sim import WarehouseConfig

    with pytest.raises(LayoutError, match="robots: 5 robots but the layout has only 3"):
        WarehouseConfig(stage=4, robots=5)


def test_distances_go_around_shelves():
    lay = parse_layout("D#G\n...\n")
    d = lay.distances_to(lay.index((0, 2)))
    assert d[lay.index((0, 0))] == 4
    assert d[lay.index((0, 1))] == -1  # the shelf itself


def test_generator_is_seeded_and_valid():
    a = generate_layout(40, 32, desks=4, goals=6, robots=8, humans=5, seed=3)
    b = generate_layout(40, 32, desks=4, goals=6, robots=8, humans=5, seed=3)
    c = generate_layout(40, 32, desks=4, goals=6, robots=8, humans=5, seed=4)
    assert a.text == b.text and a.text != c.text
    assert (a.height, a.width) == (32, 40)
    assert (len(a.desks), len(a.goals), len(a.robot_starts), len(a.human_starts)) == (4, 6, 8, 5)
    assert len(a.shelves) > 0
    big = generate_layout(64, 64, desks=8, goals=16, robots=50, humans=10, seed=0)
    assert len(big.robot_starts) == 50


def test_layout_round_trips_through_text():
    lay = default_layout()
    assert parse_layout(lay.text).sha256 == lay.sha256


def test_with_robot_starts_keeps_desk_order():
    from warehouse.layout import with_robot_starts

    lay = default_layout()
    seven = with_robot_starts(lay, 7)
    assert len(seven.robot_starts) == 7
    for k, (r, c) in enumerate(seven.robot_starts):
        assert c == lay.desks[k % 3][1] and r > 0
    assert with_robot_starts(lay, 2).robot_starts == lay.robot_starts[:2]
    assert seven.shelves == lay.shelves and seven.goals == lay.goals


def test_dead_ends_are_what_leaf_pruning_takes_away():
    lay = parse_layout("D....\n.#.#.\n.#.#.\n.###.\n....G\n")
    assert {lay.cell(i) for i in np.flatnonzero(lay.dead_end_mask)} == {(1, 2), (2, 2)}  # the pocket; the ring stays
    assert not default_layout().dead_end_mask.any()
    assert not lay.dead_end_mask.flags.writeable
