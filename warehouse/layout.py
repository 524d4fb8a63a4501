"""Warehouse layouts: the ASCII format, its validation and the frozen `Layout`.

A layout is a rectangle of characters, one row per line::

    .  free floor            #  shelf (static obstacle)
    D  operation desk        G  delivery goal
    R  robot start cell      H  human start cell

Blank lines at the start and end and trailing whitespace are ignored; lines
starting with ``;`` are comments. Desks and goals are numbered in reading
order (row by row, left to right), starting at 0. Robots, humans, desks and
goals stand on floor cells; only shelves block movement. Robot ``i`` belongs
to desk ``i mod len(desks)``.
"""

from __future__ import annotations

import hashlib
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources

import numpy as np

FREE, SHELF, DESK, GOAL, ROBOT, HUMAN = ".", "#", "D", "G", "R", "H"
LEGEND = {
    FREE: "free floor",
    SHELF: "shelf",
    DESK: "operation desk",
    GOAL: "delivery goal",
    ROBOT: "robot start",
    HUMAN: "human start",
}

Cell = tuple[int, int]
# Moves in action order: up, down, left, right.
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


class LayoutError(ValueError):
    """A layout that cannot be used; `line` and `column` are 1-based (0 = whole layout)."""

    def __init__(self, message: str, line: int = 0, column: int = 0, source: str = "") -> None:
        where = f"line {line}, column {column}: " if line and column else f"line {line}: " if line else ""
        super().__init__(f"{source + ': ' if source else ''}{where}{message}")
        self.line = line
        self.column = column
        self.reason = message


@dataclass(frozen=True)
class Layout:
    """A parsed, validated warehouse grid. Build it with `parse_layout`."""

    text: str
    """The canonical layout text (rows joined by newlines)."""
    height: int
    """Number of rows."""
    width: int
    """Number of columns."""
    shelves: frozenset[Cell]
    """Cells holding a shelf."""
    desks: tuple[Cell, ...]
    """Operation desks in reading order."""
    goals: tuple[Cell, ...]
    """Delivery goals in reading order."""
    robot_starts: tuple[Cell, ...]
    """Robot start cells in reading order."""
    human_starts: tuple[Cell, ...]
    """Human start cells in reading order."""
    name: str = field(default="custom", compare=False)
    """A label for messages and plots."""

    @cached_property
    def sha256(self) -> str:
        """Hex digest of the canonical text: the identity a policy is checked against."""
        return hashlib.sha256(self.text.encode()).hexdigest()

    @property
    def n_cells(self) -> int:
        return self.height * self.width

    @property
    def destinations(self) -> tuple[Cell, ...]:
        """Every place a robot is sent to: desks first, then goals."""
        return self.desks + self.goals

    def index(self, cell: Cell) -> int:
        """Flat cell index, row-major (the thesis's 'cell number')."""
        return cell[0] * self.width + cell[1]

    def cell(self, index: int) -> Cell:
        return divmod(index, self.width)

    @cached_property
    def shelf_mask(self) -> np.ndarray:
        """Boolean array over flat cell indices, True where a shelf stands."""
        mask = np.zeros(self.n_cells, dtype=bool)
        for c in self.shelves:
            mask[self.index(c)] = True
        mask.setflags(write=False)
        return mask

    @cached_property
    def dead_end_mask(self) -> np.ndarray:
        """Boolean array over flat cell indices, True on the free cells of dead ends: the cells taken away when free
        cells with at most one free four-neighbour are removed, again and again (pockets, corridors closed at one
        end and whatever hangs off the floor's cycles by a single cell). A robot there can only get out the way
        it came, so another robot behind it has to back out first."""
        free = ~self.shelf_mask.reshape(self.height, self.width)
        alive = free.copy()
        while True:
            p = np.pad(alive, 1)
            degree = p[:-2, 1:-1].astype(np.int8) + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:]
            leaves = alive & (degree <= 1)
            if not leaves.any():
                break
            alive &= ~leaves
        mask: np.ndarray = (free & ~alive).reshape(-1)
        mask.setflags(write=False)
        return mask

    @cached_property
    def neighbours(self) -> tuple[tuple[int, int, int, int], ...]:
        """For every flat cell, the flat cell each action leads to, or -1 off the grid."""
        return tuple((a, b, c, d) for a, b, c, d in self.neighbour_array.tolist())

    @cached_property
    def free_cells(self) -> tuple[int, ...]:
        """Flat indices of every cell without a shelf."""
        return tuple(i for i in range(self.n_cells) if not self.shelf_mask[i])

    @cached_property
    def neighbour_array(self) -> np.ndarray:
        """`neighbours` as a read-only (cells, 4) int64 array (-1 off the grid)."""
        idx = np.arange(self.n_cells, dtype=np.int64)
        r, c = idx // self.width, idx % self.width
        out = np.full((self.n_cells, len(MOVES)), -1, np.int64)
        for a, (dr, dc) in enumerate(MOVES):
            nr, nc = r + dr, c + dc
            ok = (nr >= 0) & (nr < self.height) & (nc >= 0) & (nc < self.width)
            out[ok, a] = (nr * self.width + nc)[ok]
        out.setflags(write=False)
        return out

    def distances_to(self, target: int) -> np.ndarray:
        """Shortest-path step counts from every cell to flat cell `target` around shelves (-1: unreachable);
        one compiled breadth-first search (`warehouse.distances.full_distances`)."""
        from warehouse.distances import full_distances

        if not 0 <= target < self.n_cells:
            raise ValueError(f"target: cell {target} is outside the {self.height} x {self.width} grid")
        dist: np.ndarray = full_distances(self.neighbour_array, self.shelf_mask, int(target))
        return dist

    def __str__(self) -> str:
        return self.text


def _bfs(layout: Layout, target: int) -> np.ndarray:
    """`Layout.distances_to` in plain Python (the reference the compiled search is tested against)."""
    dist = np.full(layout.n_cells, -1, dtype=np.int32)
    dist[target] = 0
    queue = deque([target])
    nbrs = layout.neighbours
    shelf = layout.shelf_mask
    while queue:
        i = queue.popleft()
        for j in nbrs[i]:
            if j >= 0 and dist[j] < 0 and not shelf[j]:
                dist[j] = dist[i] + 1
                queue.append(j)
    return dist


def parse_layout(text: str, name: str = "custom") -> Layout:
    """Parse and validate layout text; raise `LayoutError` naming the line and column at fault."""
    raw = text.splitlines()
    rows: list[tuple[int, str]] = []
    for lineno, line in enumerate(raw, start=1):
        stripped = line.rstrip()
        if stripped.startswith(";"):
            continue
        rows.append((lineno, stripped))
    while rows and not rows[0][1]:
        rows.pop(0)
    while rows and not rows[-1][1]:
        rows.pop()
    if not rows:
        raise LayoutError("the layout is empty")
    width = len(rows[0][1])
    shelves: set[Cell] = set()
    found: dict[str, list[Cell]] = {DESK: [], GOAL: [], ROBOT: [], HUMAN: []}
    first_at: dict[Cell, tuple[int, int]] = {}
    for r, (lineno, line) in enumerate(rows):
        if len(line) != width:
            raise LayoutError(
                f"row has {len(line)} cells but the first row has {width} (rows must all be the same width)",
                lineno,
                min(len(line), width) + 1,
            )
        for c, ch in enumerate(line):
            first_at[(r, c)] = (lineno, c + 1)
            if ch == SHELF:
                shelves.add((r, c))
            elif ch in found:
                found[ch].append((r, c))
            elif ch != FREE:
                known = ", ".join(f"'{k}' {v}" for k, v in LEGEND.items())
                raise LayoutError(f"unknown character {ch!r} (expected one of {known})", lineno, c + 1)
    if not found[DESK]:
        raise LayoutError("the layout has no operation desk ('D')")
    if not found[GOAL]:
        raise LayoutError("the layout has no delivery goal ('G')")
    canonical = "\n".join(line for _, line in rows)
    layout = Layout(
        text=canonical,
        height=len(rows),
        width=width,
        shelves=frozenset(shelves),
        desks=tuple(found[DESK]),
        goals=tuple(found[GOAL]),
        robot_starts=tuple(found[ROBOT]),
        human_starts=tuple(found[HUMAN]),
        name=name,
    )
    # Every desk, goal and start cell must be reachable from the first desk.
    dist = layout.distances_to(layout.index(layout.desks[0]))
    for kind, cells in (("goal", layout.goals), ("desk", layout.desks), ("robot start", layout.robot_starts)):
        for cell in cells:
            if dist[layout.index(cell)] < 0:
                at_line, at_col = first_at[cell]
                raise LayoutError(
                    f"this {kind} cannot be reached from the first desk (shelves block every path)", at_line, at_col
                )
    return layout


def load_layout(path: str) -> Layout:
    """Read a layout file; errors carry the file name.

    A file ending in ``.map`` is read as a MovingAI map, with desks, goals and
    start cells placed by the default rule of `warehouse.movingai`.
    """
    if str(path).lower().endswith(".map"):
        from warehouse.movingai import load_map_layout

        return load_map_layout(str(path))
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise LayoutError(f"cannot read the layout file: {exc.strerror}", source=str(path)) from None
    except UnicodeDecodeError:
        raise LayoutError("not a text file (layouts are UTF-8 text)", source=str(path)) from None
    try:
        return parse_layout(text, name=path)
    except LayoutError as exc:
        raise LayoutError(exc.reason, exc.line, exc.column, source=path) from None


def default_layout() -> Layout:
    """The 21×21 warehouse of thesis Table 11: 3 robots, 2 humans, 3 desks, 20 shelves, 3 goals."""
    return builtin_layout("default")


def builtin_layouts() -> list[str]:
    """Names of the layouts shipped in the package (``warehouse/layouts/*.txt`` without ``.txt``)."""
    folder = resources.files("warehouse").joinpath("layouts")
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".txt"))


def builtin_layout(name: str) -> Layout:
    """The shipped layout `name` (one of `builtin_layouts`), labelled with its name."""
    if name not in builtin_layouts():
        raise LayoutError(f"{name!r} is not a built-in layout ({', '.join(builtin_layouts())})")
    text = resources.files("warehouse").joinpath(f"layouts/{name}.txt").read_text()
    return parse_layout(text, name=name)


def resolve_layout(name_or_path: str | None, flag: str = "--layout") -> Layout:
    """A built-in layout by name (``default``, ``pockets_21``, ... see `builtin_layouts`), else a
    layout or MovingAI ``.map`` file by path; None or ``""``: the default layout.

    Every command that takes a layout resolves it here. A built-in name wins over a file of the
    same name in the working directory. Something that looks like a path (a folder separator or a
    file suffix) is read as a file, so a missing or unreadable file is reported as such (with its
    name); a bare word that is neither a built-in name nor a file is refused with a `LayoutError`
    naming `flag` and the built-in names.
    """
    if not name_or_path:
        return default_layout()
    if name_or_path in builtin_layouts():
        return builtin_layout(name_or_path)
    import os

    if os.path.exists(name_or_path) or os.sep in name_or_path or "/" in name_or_path \
            or os.path.splitext(name_or_path)[1]:
        return load_layout(name_or_path)
    raise LayoutError(f"{flag}: {name_or_path!r} is neither a built-in layout ({', '.join(builtin_layouts())}) "
                      "nor a layout file")


def generate_layout(
    width: int = 21,
    height: int = 21,
    *,
    desks: int = 3,
    goals: int = 3,
    robots: int = 3,
    humans: int = 2,
    shelf_length: int = 5,
    seed: int = 0,
) -> Layout:
    """A seeded warehouse: desks and robot starts along the top wall, rows of shelves with aisles below.

    Shelf units are `shelf_length` cells long, one cell deep, separated by
    three-cell aisles vertically and two-cell gaps horizontally; goals stand
    beside randomly chosen shelves, humans start on random floor cells.
    """
    if width < 7 or height < 9:
        raise LayoutError(f"a generated warehouse needs at least 7 columns and 9 rows, got {width}×{height}")
    if desks < 1 or goals < 1:
        raise LayoutError("a generated warehouse needs at least one desk and one goal")
    if max(desks, robots) > width:
        raise LayoutError(f"{max(desks, robots)} desks/robots do not fit along a {width}-cell wall")
    rng = np.random.default_rng(seed)
    grid = [[FREE] * width for _ in range(height)]
    for i in range(desks):
        grid[0][_spread(i, desks, width)] = DESK
    for i in range(robots):
        grid[1][_spread(i, robots, width)] = ROBOT
    # Shelf rows every 4th row from row 4, leaving the bottom two rows as a corridor.
    shelf_rows = list(range(4, height - 2, 4))
    unit = shelf_length + 2
    beside: list[Cell] = []
    for r in shelf_rows:
        c = 2
        while c + shelf_length <= width - 2:
            for k in range(shelf_length):
                grid[r][c + k] = SHELF
            beside.extend((r + 1, c + k) for k in range(shelf_length))
            c += unit
    candidates = [cell for cell in beside if grid[cell[0]][cell[1]] == FREE]
    if len(candidates) < goals:
        candidates = [(r, c) for r in range(3, height) for c in range(width) if grid[r][c] == FREE]
    _scatter(grid, candidates, goals, GOAL, rng)
    floor = [(r, c) for r in range(3, height) for c in range(width) if grid[r][c] == FREE]
    _scatter(grid, floor, humans, HUMAN, rng)
    return parse_layout("\n".join("".join(row) for row in grid), name=f"generated-{width}x{height}-s{seed}")


def _scatter(grid: list[list[str]], cells: list[Cell], n: int, char: str, rng: np.random.Generator) -> None:
    """Put `char` on `n` of `cells`, drawn without replacement."""
    if len(cells) < n:
        raise LayoutError(f"no room for {n} cells of {LEGEND[char]} in a {len(grid[0])}×{len(grid)} warehouse")
    for k in rng.choice(len(cells), size=n, replace=False):
        r, c = cells[int(k)]
        grid[r][c] = char


def _spread(i: int, n: int, width: int) -> int:
    return int(round((i + 0.5) * width / n - 0.5))


def with_robot_starts(layout: Layout, robots: int) -> Layout:
    """The same warehouse with exactly `robots` robot start cells.

    The first `robots` existing start cells are kept; each further robot *k*
    gets a start cell in its desk's column (desk *k* mod desks), on the first
    free floor cell below the desk and the start cells already there, so that
    reading order still numbers the robots in order and each starts near its
    own desk. Raises `LayoutError` when that cannot be done.
    """
    if robots < 1:
        raise LayoutError(f"robots: must be at least 1, got {robots}")
    grid = [list(row) for row in layout.text.split("\n")]
    for r, c in layout.robot_starts[robots:]:
        grid[r][c] = FREE
    wanted = list(layout.robot_starts[:robots])
    for k in range(len(wanted), robots):
        dr, dc = layout.desks[k % len(layout.desks)]
        r = dr + 1
        while r < layout.height and grid[r][dc] != FREE:
            r += 1
        if r >= layout.height:
            raise LayoutError(f"robots: no free floor below desk {k % len(layout.desks)} for robot {k}")
        grid[r][dc] = ROBOT
        wanted.append((r, dc))
    out = parse_layout("\n".join("".join(row) for row in grid), name=f"{layout.name}-r{robots}")
    if list(out.robot_starts) != wanted:
        raise LayoutError(f"robots: cannot add {robots} robot start cells in desk order to this layout")
    return out


class StaticGrid:
    """The static part of a layout the planners share: neighbours, shelves, cached shortest distances.

    `heuristic` keeps its rows (Python lists, for the pure-Python planners) least recently used first
    out, within the distance cache's budget (`warehouse.distances.default_cache_bytes`, counted at 8
    bytes an entry)."""

    def __init__(self, layout: Layout) -> None:
        from collections import OrderedDict

        from warehouse.distances import default_cache_bytes

        self.layout = layout
        self.nbrs: tuple[tuple[int, int, int, int], ...] = layout.neighbours
        self.blocked: list[bool] = layout.shelf_mask.tolist()
        self._dist: OrderedDict[int, list[int]] = OrderedDict()
        self.max_heuristics = max(1, default_cache_bytes() // (8 * max(1, layout.n_cells)))
        """Rows `heuristic` keeps."""

    def heuristic(self, goal: int) -> list[int]:
        """Shortest-path distance from every cell to `goal` around shelves (-1: unreachable)."""
        dist = self._dist.get(goal)
        if dist is None:
            dist = self.layout.distances_to(goal).tolist()
            self._dist[goal] = dist
            if len(self._dist) > self.max_heuristics:
                self._dist.popitem(last=False)
        else:
            self._dist.move_to_end(goal)
        return dist

    def check_cells(self, what: str, cells: Sequence[int]) -> None:
        n = self.layout.n_cells
        for i, c in enumerate(cells):
            if not 0 <= c < n or self.blocked[c]:
                raise ValueError(f"{what}[{i}]: cell {c} is not a floor cell of the layout")
