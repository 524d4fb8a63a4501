"""The hard benchmark layouts shipped in `warehouse/layouts/`: they load, and every delivery route exists."""

import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from warehouse.layout import Layout, parse_layout

ROOT = Path(__file__).resolve().parents[2]
HARD = {
    # name: (height, width, robots, humans, desks, goals)
    "pockets_21": (21, 21, 3, 2, 3, 3),
    "aisles_31": (31, 31, 6, 3, 4, 6),
    "cross_41": (41, 41, 8, 4, 8, 6),
    "big_64": (64, 64, 50, 8, 10, 20),
    "movingai_warehouse": (63, 161, 8, 4, 4, 8),
    "movingai_warehouse_100": (63, 161, 100, 4, 10, 20),
    "rooms_33": (33, 33, 5, 3, 3, 5),
    "fishbone_48": (48, 48, 16, 6, 4, 8),
    "ring_31": (31, 31, 6, 3, 4, 6),
    "lshape_45": (45, 45, 8, 4, 4, 8),
    "blocks_56": (56, 56, 30, 6, 6, 16),
    "narrow_35": (35, 35, 4, 2, 3, 4),
    # tuning layouts (docs/hard_layouts.md "Giving way"): the give-way rule was chosen on these
    "tune_ring_17": (17, 17, 4, 1, 3, 4),
    "tune_comb_25": (25, 25, 12, 1, 3, 8),
}


def _load(name: str) -> Layout:
    text = resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text()
    return parse_layout(text, name=name)


@pytest.mark.parametrize("name", sorted(HARD))
def test_hard_layout_loads_with_its_counts(name):
    lay = _load(name)
    assert (lay.height, lay.width, len(lay.robot_starts), len(lay.human_starts), len(lay.desks),
            len(lay.goals)) == HARD[name]


@pytest.mark.parametrize("name", sorted(HARD))
def test_every_desk_goal_desk_route_and_every_robot_desk_route_exists(name):
    lay = _load(name)
    for d in lay.desks:
        dist = lay.distances_to(lay.index(d))
        for g in lay.goals:
            assert dist[lay.index(g)] > 0, f"{name}: goal {g} unreachable from desk {d}"
            back = lay.distances_to(lay.index(g))
            assert back[lay.index(d)] == dist[lay.index(g)]
    for i, start in enumerate(lay.robot_starts):
        desk = lay.desks[i % len(lay.desks)]
        assert lay.distances_to(lay.index(desk))[lay.index(start)] >= 0, f"{name}: robot {i} cannot reach its desk"


def _dead_ends(lay: Layout) -> int:
    """Floor cells with exactly one floor neighbour."""
    n = 0
    for i in lay.free_cells:
        if sum(1 for j in lay.neighbours[i] if j >= 0 and not lay.shelf_mask[j]) == 1:
            n += 1
    return n


def _narrow_cells(lay: Layout) -> int:
    """Floor cells with shelves or walls on both sides along one axis (1-wide passages)."""
    def blocked(j: int) -> bool:
        return j < 0 or bool(lay.shelf_mask[j])

    return sum(1 for i in lay.free_cells
               if (blocked(lay.neighbours[i][0]) and blocked(lay.neighbours[i][1]))
               or (blocked(lay.neighbours[i][2]) and blocked(lay.neighbours[i][3])))


@pytest.mark.parametrize("name", ["pockets_21", "aisles_31", "cross_41", "big_64", "fishbone_48", "ring_31",
                                  "lshape_45", "blocks_56", "narrow_35", "tune_ring_17", "tune_comb_25"])
def test_hard_layouts_have_dead_ends_and_one_wide_aisles(name):
    lay = _load(name)
    assert _dead_ends(lay) >= 2
    assert _narrow_cells(lay) >= lay.n_cells // 10


def test_rooms_are_joined_by_one_wide_doorways_and_have_dead_end_pockets():
    lay = _load("rooms_33")
    assert _dead_ends(lay) >= 2
    doorways = [(16, 8), (16, 24), (8, 16), (24, 16)]
    assert all(not lay.shelf_mask[lay.index(d)] for d in doorways)
    assert sum(1 for k in range(33) if not lay.shelf_mask[lay.index((16, k))]) == 2  # the wall's two doorways
    assert {c for _, c in lay.desks} == {0, 28} and {r for r, _ in lay.desks} == {0, 4, 28}  # left and top walls


def test_desks_on_different_walls():
    assert {c for _, c in _load("aisles_31").desks} == {0, 30}
    desks = _load("cross_41").desks
    walls = {("top" if r == 0 else "bottom" if r == 40 else "left" if c == 0 else "right") for r, c in desks}
    assert walls == {"top", "bottom", "left", "right"}


def test_the_ring_tuning_layout_is_a_one_wide_ring():
    lay = _load("tune_ring_17")
    ring = [(1, k) for k in range(1, 16)] + [(15, k) for k in range(1, 16)] + [(k, 1) for k in range(1, 16)] + [
        (k, 15) for k in range(1, 16)]
    assert all(not lay.shelf_mask[lay.index(c)] for c in ring)
    assert all(lay.shelf_mask[lay.index((2, k))] for k in range(2, 15) if k != 8)  # inside the top of the ring: shelves


def test_generated_layouts_match_their_rules():
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_hard_layouts.py"), "--check"],
                         capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize(("name", "desks", "goals", "robots", "humans"), [
    ("movingai_warehouse", 4, 8, 8, 4), ("movingai_warehouse_100", 10, 20, 100, 4)])
def test_movingai_layouts_are_the_documented_placement(name, desks, goals, robots, humans):
    from warehouse.movingai import MapPlacement, load_map_layout

    # tests/data/maps holds a copy of ../shared/maps/warehouse-10-20-10-2-1.map (the MAPF benchmark's map).
    placed = load_map_layout(str(ROOT / "tests" / "data" / "maps" / "warehouse-10-20-10-2-1.map"),
                             MapPlacement(desks=desks, goals=goals, robots=robots, humans=humans, seed=0))
    assert placed.text == _load(name).text
