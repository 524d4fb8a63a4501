"""Write the hard benchmark layouts of `warehouse/layouts/` from the rules in docs/hard_layouts.md.

Run from the repository root: ``python scripts/make_hard_layouts.py [--check]``.
Every layout is built by a fixed rule (and, for goals and humans on the big
map, a seeded draw), so the files can be regenerated and compared; with
``--check`` nothing is written and the exit code says whether the files
match. The MovingAI-derived layout is made by `warehouse layout convert`
(see docs/hard_layouts.md), not here.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from warehouse.layout import DESK, FREE, GOAL, HUMAN, ROBOT, SHELF, parse_layout

Grid = list[list[str]]
OUT = Path(__file__).resolve().parent.parent / "warehouse" / "layouts"


def _grid(h: int, w: int) -> Grid:
    return [[FREE] * w for _ in range(h)]


def _put(grid: Grid, cells: list[tuple[int, int]], ch: str) -> None:
    for r, c in cells:
        if grid[r][c] != FREE:
            raise ValueError(f"cell {(r, c)} is {grid[r][c]!r}, cannot put {ch!r} there")
        grid[r][c] = ch


def pockets_21() -> tuple[str, Grid]:
    """21x21, Table 11's 3 robots / 2 humans / 3 desks / 3 goals; 1-wide aisles and dead-end pockets."""
    g = _grid(21, 21)
    # Rows 0-3: the desk area. Rows 4-18: shelf columns on every odd column, so
    # every aisle (even columns) is one cell wide; rows 19-20: a bottom corridor.
    for c in range(1, 21, 2):
        for r in range(4, 19):
            g[r][c] = SHELF
    # Dead-end pockets: three aisles closed at one end, one cut in the middle.
    g[18][2] = SHELF   # aisle 2: open at the top only, goal at its bottom
    g[15][18] = SHELF  # aisle 18: a pocket from the top, goal at its end; below it a pocket from the bottom
    g[11][10] = SHELF  # aisle 10: two pockets, rows 4-10 from the top and 12-18 from the bottom
    _put(g, [(0, 4), (0, 10), (0, 16)], DESK)
    _put(g, [(1, 4), (1, 10), (1, 16)], ROBOT)
    _put(g, [(17, 2), (10, 10), (14, 18)], GOAL)
    _put(g, [(12, 6), (20, 13)], HUMAN)
    return "; pockets_21: 21x21, 3 robots, 2 humans, 3 desks, 3 goals; 1-wide aisles, goals at dead ends", g


def aisles_31() -> tuple[str, Grid]:
    """31x31, desks on the left and right walls, 1-wide horizontal aisles between shelf rows."""
    g = _grid(31, 31)
    # Shelf rows on every odd row, columns 3-27 with one 1-wide cross aisle at column 15.
    for r in range(1, 31, 2):
        for c in range(3, 28):
            if c != 15:
                g[r][c] = SHELF
    # Two aisles end in a dead end at the cross aisle (a shelf cell closes them).
    g[10][14] = SHELF
    g[20][16] = SHELF
    _put(g, [(8, 0), (8, 30), (22, 0), (22, 30)], DESK)
    _put(g, [(8, 1), (8, 29), (22, 1), (22, 29), (24, 1), (24, 29)], ROBOT)
    _put(g, [(2, 20), (10, 8), (14, 24), (20, 22), (26, 6), (30, 15)], GOAL)
    _put(g, [(4, 15), (16, 10), (28, 20)], HUMAN)
    return "; aisles_31: 31x31, 6 robots, 3 humans, 4 desks (left and right walls), 6 goals; 1-wide aisles", g


def cross_41() -> tuple[str, Grid]:
    """41x41, two desks on each wall, 8 robots; four mirrored quadrants of 2-deep shelf rows."""
    n = 41
    q = _grid(20, 20)  # the top-left quadrant, rows/cols 0-19; row/col 20 is the cross corridor
    for r0 in (4, 7, 10, 13, 16):
        for r in (r0, r0 + 1):
            for c in range(4, 20):
                q[r][c] = SHELF
    for c in range(4, 20):
        q[19][c] = SHELF
    q[9][3] = SHELF   # aisle 9 reachable from the cross corridor only: a 16-cell dead end
    q[15][19] = SHELF  # aisle 15 reachable from the outer margin only
    g = _grid(n, n)
    for r in range(n):
        for c in range(n):
            qr, qc = min(r, n - 1 - r), min(c, n - 1 - c)
            if qr < 20 and qc < 20:
                g[r][c] = q[qr][qc]
    # Two desks per wall; robot k starts just inside desk k, so reading order matches (robot k -> desk k).
    _put(g, [(0, 12), (0, 28), (12, 0), (12, 40), (28, 0), (28, 40), (40, 12), (40, 28)], DESK)
    _put(g, [(1, 12), (1, 28), (12, 1), (12, 39), (28, 1), (28, 39), (39, 12), (39, 28)], ROBOT)
    _put(g, [(9, 12), (15, 28), (31, 8), (25, 33), (12, 15), (28, 25)], GOAL)
    _put(g, [(20, 10), (20, 30), (6, 20), (34, 20)], HUMAN)
    return "; cross_41: 41x41, 8 robots, 4 humans, 8 desks (two on each wall), 6 goals; 1-wide aisles, dead ends", g


def big_64() -> tuple[str, Grid]:
    """64x64, 10 desks on the top wall, 50 robots, 20 goals and 8 humans drawn with seed 64."""
    g = _grid(64, 64)
    blocks = [(2 + 10 * k, 10 + 10 * k) for k in range(6)]  # shelf blocks 9 long, 1-wide gaps between
    shelf_rows = [8 + 3 * k for k in range(18)]  # 2-deep block rows 8-9, 11-12, ..., 59-60
    for r0 in shelf_rows:
        for r in (r0, r0 + 1):
            for a, b in blocks:
                for c in range(a, b + 1):
                    g[r][c] = SHELF
    # Every third aisle is cut at one gap column, making a 9-cell dead end beside it.
    gaps = [11, 21, 31, 41, 51]
    aisles = [r0 + 2 for r0 in shelf_rows[:-1]]
    for k, r in enumerate(aisles):
        if k % 3 == 1:
            g[r][gaps[k % 5]] = SHELF
    desk_cols = [3 + 6 * k for k in range(10)]
    _put(g, [(0, c) for c in desk_cols], DESK)
    _put(g, [(r, c) for r in range(1, 6) for c in desk_cols], ROBOT)
    rng = np.random.default_rng(64)
    beside = [(r, c) for r in aisles for c in range(64)
              if g[r][c] == FREE and (g[r - 1][c] == SHELF or g[r + 1][c] == SHELF)]
    for k in rng.choice(len(beside), size=20, replace=False):
        _put(g, [beside[int(k)]], GOAL)
    floor = [(r, c) for r in range(7, 64) for c in range(64) if g[r][c] == FREE]
    for k in rng.choice(len(floor), size=8, replace=False):
        _put(g, [floor[int(k)]], HUMAN)
    return "; big_64: 64x64, 50 robots, 8 humans, 10 desks (top wall), 20 goals; 1-wide aisles, dead ends", g


def rooms_33() -> tuple[str, Grid]:
    """33x33, four rooms joined by 1-wide doorways; desks on the left and top walls; dead-end pockets."""
    g = _grid(33, 33)
    for k in range(33):  # the walls between the rooms: row 16 and column 16, two doorways each
        if k not in (8, 24):
            g[16][k] = SHELF
            g[k][16] = SHELF
    # In every room two shelf rows with 1-wide aisles; in the top-right and bottom-left room the
    # aisle between them is closed at one end (a dead-end pocket with a goal at its end).
    for r0, c0 in ((0, 0), (0, 17), (17, 0), (17, 17)):
        for dr in (4, 5, 9, 10):
            for dc in range(3, 13):
                g[r0 + dr][c0 + dc] = SHELF
    for r in range(6, 9):
        g[r][29] = SHELF  # top-right: rows 6-8 closed on the right ...
    for c in range(20, 29):
        g[7][c] = SHELF  # ... and split by a shelf row: two 1-wide, 9-deep pockets open on the left
    for r in range(23, 26):
        g[r][3] = SHELF  # bottom-left: the same, closed on the left, open on the right
    for c in range(4, 13):
        g[24][c] = SHELF
    _put(g, [(4, 0), (28, 0), (0, 28)], DESK)
    _put(g, [(3, 1), (5, 1), (27, 1), (29, 1), (1, 28)], ROBOT)
    _put(g, [(8, 28), (25, 4), (13, 8), (30, 26), (20, 24)], GOAL)
    _put(g, [(8, 16), (19, 10), (14, 22)], HUMAN)
    return ("; rooms_33: 33x33, 5 robots, 3 humans, 3 desks (left and top walls), 5 goals; four rooms, "
            "1-wide doorways, dead-end pockets", g)


def fishbone_48() -> tuple[str, Grid]:
    """48x48, a 2-wide central spine with 1-wide aisles off both sides, half of them dead ends;
    4 desks on the bottom wall, 16 robots."""
    n = 48
    g = _grid(n, n)
    rows = list(range(2, 41, 3))  # 2-deep shelf rows 2-3, 5-6, ..., 38-39; aisles on rows 4, 7, ..., 40
    for r0 in rows:
        for r in (r0, r0 + 1):
            for c in list(range(2, 22)) + list(range(26, 46)):
                g[r][c] = SHELF
    aisles = [r0 + 2 for r0 in rows[:-1]]
    # Every other aisle is closed at its outer end on both sides: reachable from the spine only.
    for k, r in enumerate(aisles):
        if k % 2 == 0:
            g[r][2] = SHELF
            g[r][45] = SHELF
    desk_cols = [6, 18, 29, 41]
    _put(g, [(47, c) for c in desk_cols], DESK)
    _put(g, [(r, c) for r in (44, 45, 46) for c in desk_cols] + [(43, c) for c in desk_cols], ROBOT)
    dead = [r for k, r in enumerate(aisles) if k % 2 == 0]
    through = [r for k, r in enumerate(aisles) if k % 2 == 1]
    _put(g, [(dead[1], 3), (dead[3], 44), (dead[4], 10), (dead[5], 36)], GOAL)
    _put(g, [(through[0], 12), (through[2], 33), (through[4], 5), (through[5], 40)], GOAL)
    _put(g, [(10, 23), (30, 24), (through[1], 15), (through[3], 30), (42, 10), (42, 38)], HUMAN)
    return ("; fishbone_48: 48x48, 16 robots, 6 humans, 4 desks (bottom wall), 8 goals; a 2-wide spine, "
            "1-wide aisles, half of them dead ends", g)


def ring_31() -> tuple[str, Grid]:
    """31x31, a 1-wide ring corridor round a shelf core, 1-wide dead-end spurs into the core and one
    cross aisle; desks on the bottom and right walls in an open strip, 6 robots."""
    n = 31
    g = [[SHELF] * n for _ in range(n)]
    for r in range(n):
        for c in range(n):
            if r >= 28 or c >= 28:
                g[r][c] = FREE  # the desk strips along the bottom and right walls
            elif r in (2, 26) and 2 <= c <= 26 or c in (2, 26) and 2 <= r <= 26:
                g[r][c] = FREE  # the ring, one cell wide
    for r, c in ((27, 8), (27, 20), (8, 27), (20, 27)):  # 1-cell doors from the ring to the strips
        g[r][c] = FREE
    for k in range(3, 11):
        g[9][k] = FREE  # spur from the ring's left side
        g[k][21] = FREE  # spur from its top
    for k in range(18, 26):
        g[21][k] = FREE  # spur from its right side
        g[k][9] = FREE  # spur from its bottom
    for c in range(3, 26):
        g[14][c] = FREE  # the cross aisle, open at both ends
    _put(g, [(30, 8), (30, 20), (8, 30), (20, 30)], DESK)
    _put(g, [(29, 8), (29, 20), (8, 29), (20, 29), (28, 12), (12, 28)], ROBOT)
    _put(g, [(9, 10), (10, 21), (21, 18), (18, 9), (14, 14), (2, 14)], GOAL)
    _put(g, [(26, 14), (14, 5), (2, 20)], HUMAN)
    return ("; ring_31: 31x31, 6 robots, 3 humans, 4 desks (bottom and right walls), 6 goals; a 1-wide ring "
            "round a shelf core, 1-wide dead-end spurs", g)


def lshape_45() -> tuple[str, Grid]:
    """45x45 L-shaped floor (the top-right quadrant is outside the building); desks on the top wall of
    the upright arm and on the right wall of the foot; 1-wide aisles, vertical in the upright arm and
    horizontal in the foot; 8 robots."""
    n = 45
    g = _grid(n, n)
    for r in range(22):
        for c in range(23, n):
            g[r][c] = SHELF  # outside the L
    for c in range(3, 20, 2):
        for r in range(3, 20):
            g[r][c] = SHELF  # upright arm: shelf columns, 1-wide aisles on the even columns
    g[19][8] = SHELF   # aisle 8 closed at its bottom: open at the top only
    g[3][14] = SHELF   # aisle 14 closed at its top: open at the bottom only
    for r0 in (24, 27, 30, 33, 36, 39):
        for r in (r0, r0 + 1):
            for c in range(3, 41):
                if c != 22:
                    g[r][c] = SHELF  # the foot: 2-deep shelf rows, 1-wide aisles, a cross aisle at 22
    g[32][3] = SHELF   # aisle 32 closed at both outer ends: reachable from the cross aisle only
    g[32][40] = SHELF
    _put(g, [(0, 6), (0, 16), (30, 44), (40, 44)], DESK)
    _put(g, [(1, 6), (1, 16), (2, 6), (2, 16), (29, 43), (31, 43), (39, 43), (41, 43)], ROBOT)
    _put(g, [(18, 8), (10, 12), (4, 14), (32, 10), (32, 35), (26, 30), (35, 6), (38, 20)], GOAL)
    _put(g, [(22, 10), (23, 35), (15, 16), (42, 22)], HUMAN)
    return ("; lshape_45: 45x45 L-shaped, 8 robots, 4 humans, 4 desks (top and right walls), 8 goals; "
            "1-wide aisles both ways, dead ends", g)


def blocks_56() -> tuple[str, Grid]:
    """56x56, 2-deep shelf blocks 8 long with 1-wide aisles and gaps; desks on the bottom and left
    walls; 30 robots; goals and humans drawn with seed 56."""
    n = 56
    g = _grid(n, n)
    blocks = [(4, 11), (13, 20), (22, 29), (31, 38), (40, 47)]  # gap columns 12, 21, 30, 39
    shelf_rows = list(range(3, 46, 3))  # 2-deep rows 3-4, 6-7, ..., 45-46; aisles on rows 5, 8, ..., 47
    for r0 in shelf_rows:
        for r in (r0, r0 + 1):
            for a, b in blocks:
                for c in range(a, b + 1):
                    g[r][c] = SHELF
    aisles = [r0 + 2 for r0 in shelf_rows[:-1]]
    for k, r in enumerate(aisles):
        if k % 3 == 1:
            g[r][3] = SHELF   # the aisle's first block segment: an 8-deep dead end from gap column 12
        elif k % 3 == 2:
            g[r][48] = SHELF  # the last segment: an 8-deep dead end from gap column 39
    _put(g, [(20, 0), (36, 0), (55, 10), (55, 22), (55, 34), (55, 46)], DESK)
    _put(g, [(r, c) for r in (50, 51, 52) for c in range(8, 48, 4)], ROBOT)
    rng = np.random.default_rng(56)
    beside = [(r, c) for r in aisles for c in range(n)
              if g[r][c] == FREE and (g[r - 1][c] == SHELF or g[r + 1][c] == SHELF)]
    for k in rng.choice(len(beside), size=16, replace=False):
        _put(g, [beside[int(k)]], GOAL)
    floor = [(r, c) for r in range(3, 48) for c in range(n) if g[r][c] == FREE]
    for k in rng.choice(len(floor), size=6, replace=False):
        _put(g, [floor[int(k)]], HUMAN)
    return ("; blocks_56: 56x56, 30 robots, 6 humans, 6 desks (bottom and left walls), 16 goals; "
            "1-wide aisles, dead ends", g)


def narrow_35() -> tuple[str, Grid]:
    """35x35, 1-wide vertical aisles between shelf columns, joined by 1-wide corridors at the top and
    bottom; desks on the top, right and bottom walls; 4 robots."""
    n = 35
    g = _grid(n, n)
    for c in range(1, n, 2):
        for r in range(3, 32):
            g[r][c] = SHELF  # shelf columns on the odd columns, aisles on the even ones
    for c in range(n):
        for r in (0, 1, 33, 34):
            g[r][c] = SHELF  # the outer rows: only the desk cells and the cells beside them are open
    for r in range(n):
        g[r][34] = SHELF
    for r, c in ((0, 10), (1, 10), (34, 24), (33, 24), (17, 34), (17, 33)):
        g[r][c] = FREE
    g[31][6] = SHELF   # aisle 6 closed at its bottom: open at the top only
    g[3][20] = SHELF   # aisle 20 closed at its top: open at the bottom only
    g[17][28] = SHELF  # aisle 28 cut in the middle: two pockets
    _put(g, [(0, 10), (17, 34), (34, 24)], DESK)
    _put(g, [(1, 10), (17, 33), (33, 24), (32, 5)], ROBOT)
    _put(g, [(30, 6), (4, 20), (16, 28), (25, 14)], GOAL)
    _put(g, [(2, 30), (20, 16)], HUMAN)
    return ("; narrow_35: 35x35, 4 robots, 2 humans, 3 desks (top, right and bottom walls), 4 goals; "
            "1-wide aisles and corridors, dead ends", g)


# --------------------------------------------------------------------------- tuning layouts
# Built for choosing the give-way rule of greedy play (docs/hard_layouts.md "Giving way"): small
# instances of the two failure modes of the layouts kept back (head-on meetings on a 1-wide ring,
# queues for dead-end 1-wide aisles). Rules may be tuned on these; they are not held out.


def tune_ring_17() -> tuple[str, Grid]:
    """17x17, a 1-wide ring corridor round a shelf core with two dead-end spurs and a through aisle."""
    g = [[SHELF] * 17 for _ in range(17)]
    for k in range(1, 16):  # the ring: rows 1 and 15, columns 1 and 15
        g[1][k] = g[15][k] = g[k][1] = g[k][15] = FREE
    for r in range(2, 8):  # a 6-deep spur down from the top of the ring at column 8
        g[r][8] = FREE
    for c in range(2, 7):  # a 5-deep spur in from the left of the ring at row 8
        g[8][c] = FREE
    for c in range(2, 15):  # a through aisle at row 11
        g[11][c] = FREE
    g[8][16] = g[16][5] = g[16][11] = FREE
    _put(g, [(8, 16), (16, 5), (16, 11)], DESK)
    _put(g, [(8, 15), (15, 5), (15, 11), (13, 15)], ROBOT)
    _put(g, [(7, 8), (8, 2), (11, 8), (1, 3)], GOAL)
    _put(g, [(11, 4)], HUMAN)
    return ("; tune_ring_17: 17x17 tuning layout, 4 robots, 1 human, 3 desks (right and bottom walls), 4 goals; "
            "a 1-wide ring, two dead-end spurs, a through aisle", g)


def tune_comb_25() -> tuple[str, Grid]:
    """25x25, a 2-wide spine with 8-deep dead-end 1-wide aisles off both sides, 12 robots below."""
    g = _grid(25, 25)
    for r in range(0, 19):
        for c in range(25):
            if c in (11, 12):
                continue  # the spine
            if r % 2 == 1 and (3 <= c <= 10 or 13 <= c <= 20):
                continue  # a dead-end aisle, closed at its outer end
            g[r][c] = SHELF
    _put(g, [(24, 4), (24, 12), (24, 20)], DESK)
    _put(g, [(20, c) for c in (3, 7, 16, 20)] + [(21, c) for c in (3, 7, 16, 20)]
         + [(22, c) for c in (3, 7, 16, 20)], ROBOT)
    _put(g, [(1, 3), (5, 20), (9, 6), (13, 16), (17, 3), (3, 17), (11, 20), (15, 8)], GOAL)
    _put(g, [(0, 11)], HUMAN)  # one human, at the top of the spine
    return ("; tune_comb_25: 25x25 tuning layout, 12 robots, 1 human, 3 desks (bottom wall), 8 goals; "
            "a 2-wide spine, 8-deep dead-end 1-wide aisles", g)


BUILDERS: dict[str, Callable[[], tuple[str, Grid]]] = {
    "pockets_21": pockets_21, "aisles_31": aisles_31, "cross_41": cross_41, "big_64": big_64,
    "rooms_33": rooms_33, "fishbone_48": fishbone_48, "ring_31": ring_31,
    "lshape_45": lshape_45, "blocks_56": blocks_56, "narrow_35": narrow_35,
    # tuning layouts (the give-way rule was chosen on these and on default .. big_64)
    "tune_ring_17": tune_ring_17, "tune_comb_25": tune_comb_25,
}


def render(name: str) -> str:
    header, grid = BUILDERS[name]()
    body = "\n".join("".join(row) for row in grid)
    parse_layout(body, name=name)  # raises on anything unreachable
    return f"{header}\n; made by scripts/make_hard_layouts.py (rules in docs/hard_layouts.md)\n{body}\n"


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale = []
    for name in BUILDERS:
        text = render(name)
        path = OUT / f"{name}.txt"
        if check:
            if not path.exists() or path.read_text(encoding="utf-8") != text:
                stale.append(str(path))
        else:
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    if stale:
        print("out of date: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
