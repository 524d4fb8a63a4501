"""MovingAI `.map` files (the MAPF benchmark format) to and from warehouse layouts.

The format (https://movingai.com/benchmarks/formats.html)::

    type octile
    height 63
    width 161
    map
    @@@@@@...
    @.....@..

``.``, ``G``, ``S`` and ``E`` are passable; ``@``, ``O``, ``T`` and ``W`` are
blocked (our shelves). A `.map` holds only the floor plan, so desks, goals
and start cells are placed on it by one documented, seeded rule
(`place_on_map`, the defaults of `MapPlacement`):

1. Only the largest 4-connected region of free cells is used (so everything
   placed is reachable from every desk).
2. **Desks** stand on the border line ``desk_side`` (``left`` by default):
   the first column (row for top/bottom) from that side holding free cells
   of the region, spread evenly over those cells in reading order.
3. **Robot starts** are one step inwards from the desks (robot *i* beside
   desk *i* mod desks): the free cell of the next line nearest to the desk's
   row (column), then the line after, until every robot has one.
4. **Goals** are drawn with ``numpy.random.default_rng(seed)`` without
   replacement among the region's cells beside a blocked cell (the aisle
   cells at the shelves, where items are picked) that are at least
   ``goal_margin`` lines away from the desk border; if there are too few,
   among every free cell that far away.
5. **Humans** are drawn with the same generator, afterwards, among the
   remaining free cells of the region at least ``goal_margin`` lines away.

With a `.scen` file (`read_scen`), robot starts are the start cells and goals
the goal cells of its first scenario lines instead (rules 3 and 4); desks and
humans follow rules 2 and 5.

**Marked maps.** Some maps mark where work happens (the League of Robot
Runners' warehouse maps): ``E`` emitter cells, where errands start, and
``S`` service cells beside the shelves, where items are picked or delivered;
both are free to travel. When a map has such marks (`MovingAIMap.marked`)
they replace rules 2 to 4:

2'. **Desks** are the ``E`` cells of the region (all of them; with a
    ``desks`` count, that many spread evenly over them in reading order).
    Without ``E`` cells, rule 2.
3'. **Robot starts** are drawn with ``numpy.random.default_rng(seed)``
    without replacement among the region's cells that are not desks
    (``robots``; default one per desk), as the League's instances place agents.
4'. **Goals** are the ``S`` cells of the region that hold no robot start
    (all of them; with a ``goals`` count, that many spread evenly over them in
    reading order). Without ``S`` cells, rule 4 (its margin counted from the
    desk border only when the desks came from rule 2).
5'. **Humans** are drawn with the same generator, afterwards, among the
    remaining cells of the region.

Writing a layout as `.map` keeps the floor plan only: shelves become ``@``,
everything else ``.`` (the format has no desks or goals).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from warehouse.layout import (
    DESK,
    FREE,
    GOAL,
    HUMAN,
    ROBOT,
    SHELF,
    Cell,
    Layout,
    LayoutError,
    parse_layout,
)

PASSABLE = frozenset(".GSE")
EMITTER, SERVICE = "E", "S"
"""The marks of a marked map: where errands start (our desks), where items are picked or delivered (our goals)."""
BLOCKED = frozenset("@OTW")
Side = Literal["left", "right", "top", "bottom"]
SIDES: tuple[Side, ...] = ("left", "right", "top", "bottom")


@dataclass(frozen=True)
class MapPlacement:
    """How desks, goals, robots and humans are put on a `.map` (see the module docstring)."""

    desks: int | None = None
    """None: 3 on a plain map, every ``E`` cell on a marked one."""
    goals: int | None = None
    """None: 3 on a plain map, every ``S`` cell (without a robot start) on a marked one."""
    robots: int | None = None
    """None: as many robots as desks."""
    humans: int = 2
    seed: int = 0
    desk_side: Side = "left"
    goal_margin: int = 3
    """Goals and humans keep at least this many lines away from the desk border."""


@dataclass(frozen=True)
class MovingAIMap:
    """A parsed `.map`: the grid of passable cells."""

    height: int
    width: int
    blocked: frozenset[Cell]
    map_type: str = "octile"
    emitters: frozenset[Cell] = frozenset()
    """``E`` cells (free): where errands start."""
    service: frozenset[Cell] = frozenset()
    """``S`` cells (free): pick or delivery points beside the shelves."""

    @property
    def marked(self) -> bool:
        """Whether the map marks its own desks or goals (``E`` or ``S`` cells)."""
        return bool(self.emitters or self.service)


def parse_map(text: str, source: str = "") -> MovingAIMap:
    """Parse MovingAI `.map` text; `LayoutError` with the line and column at fault."""
    lines = text.splitlines()
    header: dict[str, str] = {}
    lineno = 0
    while lineno < len(lines):
        raw = lines[lineno].strip()
        lineno += 1
        if not raw:
            continue
        if raw.lower() == "map":
            break
        key, _, value = raw.partition(" ")
        key = key.lower()
        if key not in ("type", "height", "width"):
            raise LayoutError(f"expected a header line 'type', 'height', 'width' or 'map', got {raw[:40]!r}",
                              lineno, 1, source)
        header[key] = value.strip()
        if key in ("height", "width") and not (value.strip().isdigit() and int(value) > 0):
            raise LayoutError(f"{key}: expected a positive whole number, got {value.strip()!r}",
                              lineno, len(key) + 2, source)
    else:
        raise LayoutError("no 'map' line: a MovingAI map has 'type', 'height', 'width', then 'map' and the rows",
                          lineno, 0, source)
    for key in ("height", "width"):
        if key not in header:
            raise LayoutError(f"the header has no '{key}' line", lineno, 0, source)
    height, width = int(header["height"]), int(header["width"])
    rows = lines[lineno:]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != height:
        at = lineno + len(rows) + 1 if len(rows) < height else lineno + height + 1
        raise LayoutError(f"height {height} in the header, but {len(rows)} map rows follow", at, 0, source)
    blocked: set[Cell] = set()
    marks: dict[str, set[Cell]] = {EMITTER: set(), SERVICE: set()}
    for r, row in enumerate(rows):
        row = row.rstrip("\r")
        at = lineno + r + 1
        if len(row) != width:
            raise LayoutError(f"row has {len(row)} cells but the header says width {width}", at,
                              min(len(row), width) + 1, source)
        for c, ch in enumerate(row):
            if ch in BLOCKED:
                blocked.add((r, c))
            elif ch in marks:
                marks[ch].add((r, c))
            elif ch not in PASSABLE:
                raise LayoutError(f"unknown map character {ch!r} (passable: . G S E; blocked: @ O T W)", at, c + 1,
                                  source)
    return MovingAIMap(height=height, width=width, blocked=frozenset(blocked), map_type=header.get("type", "octile"),
                       emitters=frozenset(marks[EMITTER]), service=frozenset(marks[SERVICE]))


def _largest_region(m: MovingAIMap) -> set[Cell]:
    seen: set[Cell] = set()
    best: set[Cell] = set()
    for r in range(m.height):
        for c in range(m.width):
            if (r, c) in m.blocked or (r, c) in seen:
                continue
            region = {(r, c)}
            queue = deque([(r, c)])
            seen.add((r, c))
            while queue:
                y, x = queue.popleft()
                for ny, nx in ((y - 1, x), (y + 1, x), (y, x - 1), (y, x + 1)):
                    if 0 <= ny < m.height and 0 <= nx < m.width and (ny, nx) not in m.blocked \
                            and (ny, nx) not in seen:
                        seen.add((ny, nx))
                        region.add((ny, nx))
                        queue.append((ny, nx))
            if len(region) > len(best):
                best = region
    return best


def _depth(cell: Cell, side: Side, m: MovingAIMap) -> int:
    """How far `cell` is from the `side` border, in lines."""
    r, c = cell
    return {"left": c, "right": m.width - 1 - c, "top": r, "bottom": m.height - 1 - r}[side]


def _along(cell: Cell, side: Side) -> int:
    """The coordinate along the `side` border."""
    return cell[0] if side in ("left", "right") else cell[1]


def _spread_pick(cells: list[Cell], n: int) -> list[Cell]:
    return [cells[int(round((i + 0.5) * len(cells) / n - 0.5))] for i in range(n)]


def place_on_map(
    m: MovingAIMap,
    placement: MapPlacement = MapPlacement(),
    *,
    robot_starts: list[Cell] | None = None,
    goals: list[Cell] | None = None,
    name: str = "movingai",
) -> Layout:
    """A warehouse `Layout` on the floor plan `m`, by the rule of the module docstring."""
    p = placement
    if p.desk_side not in SIDES:
        raise LayoutError(f"desk side: expected one of {', '.join(SIDES)}, got {p.desk_side!r}")
    emitters = m.emitters
    n_desks = p.desks if p.desks is not None else (len(emitters) if emitters else 3)
    n_robots = n_desks if p.robots is None else p.robots
    for what, n, least in (("desks", n_desks, 1), ("goals", 1 if p.goals is None else p.goals, 1),
                           ("robots", n_robots, 0), ("humans", p.humans, 0)):
        if n < least:
            raise LayoutError(f"{what}: must be at least {least}, got {n}")
    region = _largest_region(m)
    if not region:
        raise LayoutError("the map has no free cell")
    grid = [[SHELF if (r, c) in m.blocked else FREE for c in range(m.width)] for r in range(m.height)]
    side = p.desk_side
    by_depth: dict[int, list[Cell]] = {}
    for free in region:
        by_depth.setdefault(_depth(free, side, m), []).append(free)
    depths = sorted(by_depth)
    marked_desks = sorted(emitters & region)
    if marked_desks:
        if len(marked_desks) < n_desks:
            raise LayoutError(f"desks: {n_desks} but the map marks {len(marked_desks)} E cells in its largest region")
        desks = _spread_pick(marked_desks, n_desks)
    else:
        border = sorted(by_depth[depths[0]], key=lambda cl: _along(cl, side))
        if len(border) < n_desks:
            raise LayoutError(f"desks: {n_desks} do not fit on the {side} border line ({len(border)} free cells)")
        desks = _spread_pick(border, n_desks)
    taken = set(desks)
    for r, c in desks:
        grid[r][c] = DESK
    rng = np.random.default_rng(p.seed)
    if robot_starts is None and marked_desks:
        pool = [cl for cl in sorted(region) if cl not in taken]
        if len(pool) < n_robots:
            raise LayoutError(f"robots: {n_robots} do not fit on the {len(pool)} free cells beside the desks")
        robot_starts = sorted(pool[int(k)] for k in rng.choice(len(pool), size=n_robots, replace=False))
        taken.update(robot_starts)
    elif robot_starts is None:
        robot_starts = []
        for i in range(n_robots):
            dr, dc = desks[i % n_desks]
            along = _along((dr, dc), side)
            cell: Cell | None = None
            for d in depths[1:]:
                options = [cl for cl in by_depth[d] if cl not in taken]
                if options:
                    cell = min(options, key=lambda cl: (abs(_along(cl, side) - along), _along(cl, side)))
                    break
            if cell is None:
                raise LayoutError(f"robots: no free cell left for robot {i} beside the desks")
            robot_starts.append(cell)
            taken.add(cell)
    else:
        taken.update(robot_starts)
    margin = 0 if marked_desks else p.goal_margin
    inner = [cl for cl in sorted(region) if _depth(cl, side, m) >= margin and cl not in taken]
    marked_goals = sorted((m.service & region) - taken) if goals is None else []
    if marked_goals:
        n_goals = len(marked_goals) if p.goals is None else p.goals
        if len(marked_goals) < n_goals:
            raise LayoutError(f"goals: {n_goals} but the map marks {len(marked_goals)} S cells free of robots "
                              "in its largest region")
        goals = _spread_pick(marked_goals, n_goals)
    elif goals is None:
        n_goals = 3 if p.goals is None else p.goals
        beside = [cl for cl in inner if any((ny, nx) in m.blocked for ny, nx in
                                            ((cl[0] - 1, cl[1]), (cl[0] + 1, cl[1]), (cl[0], cl[1] - 1),
                                             (cl[0], cl[1] + 1)))]
        pool = beside if len(beside) >= n_goals else inner
        if len(pool) < n_goals:
            raise LayoutError(f"goals: no room for {n_goals} goals on this map")
        goals = [pool[int(k)] for k in rng.choice(len(pool), size=n_goals, replace=False)]
    for cell in goals:
        if cell in m.blocked:
            raise LayoutError(f"goal at row {cell[0]}, column {cell[1]} is a blocked cell")
    taken.update(goals)
    rest = [cl for cl in inner if cl not in taken]
    if len(rest) < p.humans:
        raise LayoutError(f"humans: no room for {p.humans} humans on this map")
    humans = [rest[int(k)] for k in rng.choice(len(rest), size=p.humans, replace=False)] if p.humans else []
    for char, cells in ((GOAL, goals), (ROBOT, robot_starts), (HUMAN, humans)):
        for r, c in cells:
            if grid[r][c] != FREE:
                raise LayoutError(f"two things placed on row {r}, column {c}")
            grid[r][c] = char
    layout = parse_layout("\n".join("".join(row) for row in grid), name=name)
    if len(layout.robot_starts) != len(robot_starts):
        raise LayoutError("robots: two robots on one cell")
    return layout


def read_scen(text: str, m: MovingAIMap, source: str = "") -> list[tuple[Cell, Cell]]:
    """(start, goal) cells, row and column, of a MovingAI `.scen` file's lines (``version 1`` format)."""
    out: list[tuple[Cell, Cell]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.lower().startswith("version"):
            continue
        parts = line.split("\t") if "\t" in line else line.split()
        if len(parts) < 8:
            raise LayoutError("expected 'bucket map width height start-x start-y goal-x goal-y optimal'",
                              lineno, 1, source)
        try:
            w, h, sx, sy, gx, gy = (int(x) for x in parts[2:8])
        except ValueError:
            raise LayoutError("width, height and the coordinates must be whole numbers", lineno, 1, source) from None
        if (w, h) != (m.width, m.height):
            raise LayoutError(f"scenario is for a {w}x{h} map, the map is {m.width}x{m.height}", lineno, 1, source)
        for x, y in ((sx, sy), (gx, gy)):
            if not (0 <= x < w and 0 <= y < h) or (y, x) in m.blocked:
                raise LayoutError(f"cell x={x}, y={y} is off the map or blocked", lineno, 1, source)
        out.append(((sy, sx), (gy, gx)))
    return out


def load_map_layout(
    path: str, placement: MapPlacement = MapPlacement(), scen: str | None = None
) -> Layout:
    """Read a `.map` file (and optionally a `.scen`) and place a warehouse on it."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise LayoutError(f"cannot read the map file: {exc.strerror}", source=path) from None
    m = parse_map(text, source=path)
    robot_starts = goals = None
    if scen is not None:
        try:
            with open(scen, encoding="utf-8") as fh:
                pairs = read_scen(fh.read(), m, source=scen)
        except OSError as exc:
            raise LayoutError(f"cannot read the scenario file: {exc.strerror}", source=scen) from None
        n_desks = 3 if placement.desks is None else placement.desks
        n_robots = n_desks if placement.robots is None else placement.robots
        n_goals = 3 if placement.goals is None else placement.goals
        if len(pairs) < max(n_robots, n_goals):
            raise LayoutError(f"{len(pairs)} scenario lines, need {max(n_robots, n_goals)}", source=scen)
        robot_starts = list(dict.fromkeys(s for s, _ in pairs))[:n_robots]
        goals = list(dict.fromkeys(g for _, g in pairs if g not in robot_starts))[:n_goals]
    return place_on_map(m, placement, robot_starts=robot_starts, goals=goals, name=path)


def layout_to_map(layout: Layout) -> str:
    """The floor plan of `layout` as MovingAI `.map` text (shelves ``@``, all else ``.``)."""
    rows = ["".join("@" if (r, c) in layout.shelves else "." for c in range(layout.width))
            for r in range(layout.height)]
    return f"type octile\nheight {layout.height}\nwidth {layout.width}\nmap\n" + "\n".join(rows) + "\n"
