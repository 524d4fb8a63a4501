"""`warehouse layout check|show|generate|convert` and MovingAI .map files."""

from pathlib import Path

import pytest

from warehouse.cli import main
from warehouse.layout import LayoutError, generate_layout, load_layout, parse_layout
from warehouse.movingai import MapPlacement, layout_to_map, load_map_layout, parse_map, place_on_map

DATA = Path(__file__).resolve().parents[1] / "data" / "maps"
SHARED_MAP = Path(__file__).resolve().parents[2] / ".." / "shared" / "maps" / "warehouse-10-20-10-2-1.map"


def test_generate_matches_generate_layout(tmp_path, capsys):
    out = tmp_path / "g.txt"
    assert main(["layout", "generate", "--width", "31", "--height", "25", "--desks", "4", "--goals", "5",
                 "--robots", "6", "--humans", "3", "--shelf-length", "4", "--seed", "7", "--out", str(out)]) == 0
    expected = generate_layout(31, 25, desks=4, goals=5, robots=6, humans=3, shelf_length=4, seed=7)
    assert load_layout(str(out)).text == expected.text
    assert main(["layout", "generate"]) == 0
    assert capsys.readouterr().out.strip().endswith(generate_layout().text.splitlines()[-1])


def test_generate_refuses_bad_parameters(capsys):
    assert main(["layout", "generate", "--width", "3"]) == 2
    assert "at least 7 columns" in capsys.readouterr().err


def test_check_reports_line_and_column(tmp_path, capsys):
    bad = tmp_path / "bad.txt"
    bad.write_text("D.G\n.?.\n")
    assert main(["layout", "check", str(bad)]) == 2
    assert "line 2, column 2" in capsys.readouterr().err
    good = tmp_path / "good.txt"
    good.write_text(generate_layout().text)
    assert main(["layout", "check", str(good)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ok:") and "21 rows x 21 columns" in out


@pytest.mark.parametrize(("name", "line", "column", "needle"), [
    ("bad_char.map", 6, 2, "unknown map character 'X'"),
    ("bad_width.map", 6, 4, "row has 3 cells but the header says width 4"),
])
def test_malformed_map_files_name_line_and_column(name, line, column, needle):
    with pytest.raises(LayoutError) as exc:
        load_layout(str(DATA / name))
    assert (exc.value.line, exc.value.column) == (line, column) and needle in str(exc.value)


@pytest.mark.parametrize(("text", "needle"), [
    ("type octile\nheight x\nwidth 2\nmap\n..\n", "height: expected a positive whole number"),
    ("type octile\nheight 2\nwidth 2\n..\n..\n", "expected a header line"),
    ("type octile\nheight 3\nwidth 2\nmap\n..\n..\n", "height 3 in the header, but 2 map rows follow"),
    ("type octile\nwidth 2\nmap\n..\n", "no 'height' line"),
])
def test_malformed_headers(text, needle):
    with pytest.raises(LayoutError, match=needle):
        parse_map(text)


def test_the_placement_rule_on_a_small_map():
    layout = load_layout(str(DATA / "small.map"))
    assert (layout.height, layout.width) == (7, 12)
    # Desks on the left border line (column 1), spread over its free cells; robots one step inside.
    assert layout.desks == ((1, 1), (3, 1), (5, 1))
    assert layout.robot_starts == ((1, 2), (3, 2), (5, 2))
    assert len(layout.goals) == 3 and len(layout.human_starts) == 2
    m = parse_map((DATA / "small.map").read_text())
    for r, c in layout.goals:  # beside a blocked cell, at least 3 columns from the desk border
        assert c >= 3 and any(n in m.blocked for n in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)))
    for _r, c in layout.human_starts:
        assert c >= 3
    # Seeded: the same seed gives the same layout, another seed another draw of goals.
    assert load_map_layout(str(DATA / "small.map")).text == layout.text
    others = {place_on_map(m, MapPlacement(seed=s)).goals for s in range(6)}
    assert len(others) > 1


def test_desk_side_and_counts():
    m = parse_map((DATA / "small.map").read_text())
    layout = place_on_map(m, MapPlacement(desks=2, goals=4, robots=4, humans=0, desk_side="top"))
    assert all(r == 1 for r, _ in layout.desks) and len(layout.desks) == 2
    assert all(r == 2 for r, _ in layout.robot_starts) and len(layout.robot_starts) == 4
    assert len(layout.goals) == 4 and not layout.human_starts
    with pytest.raises(LayoutError, match="desks: 30 do not fit"):
        place_on_map(m, MapPlacement(desks=30))


def test_a_scen_gives_robot_starts_and_goals():
    layout = load_map_layout(str(DATA / "small.map"), MapPlacement(desks=2, goals=2, robots=2),
                             scen=str(DATA / "small.scen"))
    # .scen coordinates are x (column), y (row).
    assert set(layout.robot_starts) == {(1, 2), (5, 2)}
    assert set(layout.goals) == {(3, 6), (1, 10)}


def test_only_the_largest_region_is_used():
    text = "type octile\nheight 3\nwidth 9\nmap\n.@.......\n@@.......\n.@.......\n"
    layout = place_on_map(parse_map(text), MapPlacement(desks=1, goals=1, humans=0, goal_margin=1))
    assert layout.desks == ((1, 2),)  # the two lone cells of column 0 are skipped


def test_the_shared_benchmark_map():
    if not SHARED_MAP.exists():
        pytest.skip("../shared/maps is not available")
    layout = load_layout(str(SHARED_MAP))
    assert (layout.height, layout.width) == (63, 161)
    assert layout.n_cells - len(layout.shelves) == 5699
    assert all(c == 1 for _, c in layout.desks) and all(c == 2 for _, c in layout.robot_starts)
    big = load_map_layout(str(SHARED_MAP), MapPlacement(desks=10, goals=50, robots=20, humans=5))
    assert (len(big.desks), len(big.goals), len(big.robot_starts), len(big.human_starts)) == (10, 50, 20, 5)


def test_convert_both_ways(tmp_path, capsys):
    src = tmp_path / "g.txt"
    src.write_text(generate_layout(25, 17, seed=3).text)
    out_map = tmp_path / "g.map"
    assert main(["layout", "convert", str(src), "--out", str(out_map)]) == 0
    m = parse_map(out_map.read_text())
    assert m.blocked == parse_layout(src.read_text()).shelves and (m.height, m.width) == (17, 25)
    back = tmp_path / "back.txt"
    assert main(["layout", "convert", str(out_map), "--out", str(back), "--desks", "2", "--humans", "0"]) == 0
    again = load_layout(str(back))
    assert again.shelves == m.blocked and len(again.desks) == 2
    assert main(["layout", "convert", str(src), "--out", str(tmp_path / "x.txt")]) == 2
    assert "one side must be a .map" in capsys.readouterr().err


def test_layout_to_map_keeps_the_floor_plan():
    layout = generate_layout()
    text = layout_to_map(layout)
    assert text.startswith("type octile\nheight 21\nwidth 21\nmap\n")
    assert parse_map(text).blocked == layout.shelves


def test_train_and_show_accept_a_map(tmp_path, capsys):
    out = tmp_path / "p.npz"
    assert main(["train", "--layout", str(DATA / "small.map"), "--episodes", "3,3,3,3", "--max-steps", "30",
                 "--out", str(out), "--quiet"]) == 0
    assert "(7x12)" in capsys.readouterr().out
    assert main(["evaluate", str(out), "--episodes", "3", "--layout", str(DATA / "small.map")]) == 0
    assert main(["layout", "show", str(DATA / "small.map")]) == 0
    assert "\n############\n#DRHH" in capsys.readouterr().out


MARKED = ("type octile\nheight 5\nwidth 8\nmap\n"
          "E......E\n"
          ".S@@@@S.\n"
          ".S@@@@S.\n"
          "......@.\n"
          "..E..@.@\n")


def test_a_marked_map_uses_its_own_desks_and_goals():
    m = parse_map(MARKED)
    assert m.marked and m.emitters == {(0, 0), (0, 7), (4, 2)} and len(m.service) == 4
    layout = place_on_map(m, MapPlacement(robots=5, humans=1, seed=3))
    assert layout.desks == ((0, 0), (0, 7), (4, 2))  # every E cell, reading order
    assert len(layout.robot_starts) == 5 and not set(layout.robot_starts) & set(layout.desks)
    assert (4, 6) not in layout.robot_starts  # the lone cell outside the largest region is never used
    # goals: every S cell that holds no robot start
    assert set(layout.goals) == set(m.service) - set(layout.robot_starts)
    again = place_on_map(m, MapPlacement(robots=5, humans=1, seed=3))
    assert again.text == layout.text
    assert place_on_map(m, MapPlacement(robots=5, humans=1, seed=4)).robot_starts != layout.robot_starts
    two = place_on_map(m, MapPlacement(desks=2, goals=1, robots=2, humans=0))
    assert two.desks == ((0, 0), (4, 2)) and len(two.goals) == 1 and set(two.goals) <= m.service


def test_a_marked_map_refuses_more_desks_or_goals_than_marked():
    m = parse_map(MARKED)
    with pytest.raises(LayoutError, match="desks: 4 but the map marks 3 E cells"):
        place_on_map(m, MapPlacement(desks=4))
    with pytest.raises(LayoutError, match="goals: 9 but the map marks"):
        place_on_map(m, MapPlacement(goals=9, robots=1, humans=0))


def test_convert_a_marked_map(tmp_path, capsys):
    src = tmp_path / "m.map"
    src.write_text(MARKED)
    out = tmp_path / "m.txt"
    assert main(["layout", "convert", str(src), "--out", str(out), "--robots", "4", "--humans", "0"]) == 0
    assert "3 desks" in capsys.readouterr().out
    lay = load_layout(str(out))
    assert len(lay.desks) == 3 and len(lay.robot_starts) == 4 and len(lay.goals) == 4 - len(
        set(lay.robot_starts) & parse_map(MARKED).service)
