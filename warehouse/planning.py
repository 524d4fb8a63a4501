"""Classical baseline: prioritised planning with space-time A* over a reservation table.

Owns the baseline fleet's collision-free routes, offline (`PrioritizedPlanner.plan`)
and online among walking humans (`BaselineController`, behind the planner protocol as
``baseline`` in `warehouse.planners`; deliveries run in the one world loop,
`warehouse.lifelong.run_deliveries`).

Cost model. A robot's route is a list of flat cells, one per tick; every tick
it either moves to a 4-neighbour or waits in place, and both cost one tick, so
a state's cost is its time ``t``. The heuristic is the exact shortest-path
distance around shelves (one BFS per goal, cached), which is consistent.

Complexity, with C free cells and a horizon of H ticks:

* one space-time A* search has at most (H+1)·C states, each generated once
  and pushed on the heap once with up to 5 successors: O(H·C·log(H·C)) time
  and O(H·C) memory in the worst case (a robot boxed in until the horizon).
  With no conflicts the exact heuristic and deepest-first tie-breaking make it
  expand only the d+1 states of a shortest path: O(d·log d);
* reservation look-ups are O(1) dict/set probes keyed (cell, t);
* `PrioritizedPlanner.plan` runs one search per robot, plus one full replan
  per restart (at most ``restarts`` reorderings, then at most n robots
  declared stuck): O((restarts + n)·n) searches in the worst case;
* `BaselineController.actions` runs one windowed search per robot per tick
  (H = ``window``) and a conflict pass of at most n rounds of O(n).

Prioritised planning is incomplete: a robot may find no route around the
routes of the robots planned before it. `plan` then retries with that robot
first and, failing that, leaves it waiting at its start (a permanent obstacle
for the others) and names it in `PrioritizedPlanner.unreached`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from heapq import heappop, heappush

from warehouse.layout import Layout, StaticGrid

HUMAN = -2
"""Owner recorded for a cell reserved because a human stands on it."""
FOREVER = 1 << 30
"""Time of the last reservation of a cell held from some tick on."""

Neighbours = tuple[tuple[int, int, int, int], ...]


class ReservationTable:
    """Cells and moves already taken in space-time, keyed by flat cell and tick.

    ``vertex[(cell, t)]``: who stands on `cell` at tick `t`.
    ``edges[(a, b, t)]``: who moves from `a` to `b` between ticks `t` and `t + 1`
    (a robot moving ``b -> a`` then would swap with it).
    ``holds[cell]``: the tick from which a robot stays on `cell` for good.
    ``last[cell]``: the last tick `cell` is reserved (`FOREVER` when held), so
    "may a robot stop here for good from tick t" is one probe.
    """

    __slots__ = ("vertex", "edges", "holds", "last")

    def __init__(self) -> None:
        self.vertex: dict[tuple[int, int], int] = {}
        self.edges: dict[tuple[int, int, int], int] = {}
        self.holds: dict[int, int] = {}
        self.last: dict[int, int] = {}

    def copy(self) -> ReservationTable:
        out = ReservationTable()
        out.vertex = dict(self.vertex)
        out.edges = dict(self.edges)
        out.holds = dict(self.holds)
        out.last = dict(self.last)
        return out

    def reserve_cell(self, cell: int, t: int, owner: int) -> None:
        self.vertex[(cell, t)] = owner
        if self.last.get(cell, -1) < t:
            self.last[cell] = t

    def reserve_move(self, source: int, target: int, t: int, owner: int) -> None:
        self.edges[(source, target, t)] = owner

    def hold(self, cell: int, t: int, owner: int) -> None:
        """`owner` stays on `cell` from tick `t` on."""
        self.holds[cell] = min(t, self.holds.get(cell, FOREVER))
        self.vertex[(cell, t)] = owner
        self.last[cell] = FOREVER

    def reserve_path(self, path: Sequence[int], owner: int, hold_end: bool = True) -> None:
        """Reserve a route from tick 0; with `hold_end` its last cell stays taken for good."""
        for t, cell in enumerate(path):
            self.reserve_cell(cell, t, owner)
            if t and path[t - 1] != cell:
                self.reserve_move(path[t - 1], cell, t - 1, owner)
        if hold_end and path:
            self.hold(path[-1], len(path) - 1, owner)

    def is_free(self, cell: int, t: int) -> bool:
        held = self.holds.get(cell)
        return (cell, t) not in self.vertex and (held is None or t < held)


def space_time_astar(
    start: int,
    goal: int,
    heuristic: Sequence[int] | None,
    nbrs: Neighbours,
    blocked: Sequence[bool],
    table: ReservationTable,
    horizon: int,
    window: int | None = None,
    cell_cost: Sequence[int] | None = None,
    turn: float = 0.0,
    heading: int = -1,
) -> list[int] | None:
    """Shortest route from `start` (tick 0) to `goal` that respects `table`; None if none within `horizon`.

    The route ends on the first tick from which the robot may stay on `goal`
    for good. `heuristic[c]` is the distance from `c` to `goal` (-1:
    unreachable). With `goal` < 0 the robot is parking: any cell it may keep
    for good will do, nearest first (no heuristic needed). With a `window`
    (windowed HCA*) the search also stops at tick `window`, scoring a route
    ending there on `window` + its remaining distance, so it always returns
    a route unless the robot is boxed in at tick 1.

    With `cell_cost` (non-negative whole ticks per cell) every tick spent on cell c, moving there or
    waiting there, costs ``1 + cell_cost[c]`` instead of 1: the cheapest route, not the shortest
    (the distance heuristic stays admissible).

    With `turn` > 0 (ticks per quarter turn, the energy priority's K_t / 2 in units of K_d,
    `warehouse.planners.route_costs`) a move that changes the robot's heading also costs `turn` per quarter
    turn (a half turn twice that); waiting keeps the heading. The search state is then (tick, cell, heading),
    `heading` the robot's heading at tick 0 (an index into `nbrs`' action order, -1: none, so its first move
    turns by nothing). With `turn` 0 the search is the plain one, state (tick, cell).
    """
    if isinstance(turn, bool) or not isinstance(turn, int | float) or not math.isfinite(turn) or turn < 0:
        raise ValueError(f"space_time_astar: turn must be a finite number >= 0, got {turn!r}")
    if turn > 0:
        if isinstance(heading, bool) or not isinstance(heading, int) or not -1 <= heading < 4:
            raise ValueError(f"space_time_astar: heading must be -1 or an action 0-3, got {heading!r}")
        return _astar_turns(start, goal, heuristic, nbrs, blocked, table, horizon, window, cell_cost,
                            float(turn), heading)
    return _astar(start, goal, heuristic, nbrs, blocked, table, horizon, window, cell_cost)


def _begin(start: int, goal: int, heuristic: Sequence[int] | None, blocked: Sequence[bool], table: ReservationTable,
           horizon: int, window: int | None) -> tuple[bool, int, int] | None:
    """What both searches of `space_time_astar` start from: whether the robot parks (no goal), the last tick
    searched and the start's heuristic; None when no route can exist (the goal unreachable, blocked, or held
    for good without a window)."""
    park = goal < 0
    if not park:
        if heuristic is None:
            raise ValueError("space_time_astar: a goal needs a heuristic")
        if heuristic[start] < 0 or blocked[goal]:
            return None
        if window is None and goal in table.holds:
            return None
    limit = horizon if window is None else min(horizon, window)
    return park, limit, 0 if park or heuristic is None else heuristic[start]


def _astar(start: int, goal: int, heuristic: Sequence[int] | None, nbrs: Neighbours,
                    blocked: Sequence[bool], table: ReservationTable, horizon: int, window: int | None,
                    cell_cost: Sequence[int] | None) -> list[int] | None:
    """`space_time_astar`: A* over (tick, cell) keeping each state's cheapest cost so far, a state closed when
    popped. Without `cell_cost` every tick costs 1, so a state's cost is its tick and the first route found to it
    is kept (ties in the heap: lower f, then lower h, then earlier tick, then lower cell)."""
    begun = _begin(start, goal, heuristic, blocked, table, horizon, window)
    if begun is None:
        return None
    park, limit, h0 = begun
    h = heuristic
    vertex, edges, holds, last = table.vertex, table.edges, table.holds, table.last
    n_cells = len(nbrs)
    parent: dict[int, int] = {start: -1}
    best: dict[int, int] = {start: 0}
    closed: set[int] = set()
    heap: list[tuple[int, int, int, int, int]] = [(h0, h0, 0, 0, start)]
    while heap:
        _, _, t, g, cell = heappop(heap)
        key = t * n_cells + cell
        if key in closed:
            continue
        closed.add(key)
        if (park or cell == goal) and t > last.get(cell, -1):
            return _route(parent, cell, t, n_cells)
        if t >= limit:
            if window is not None and t >= window:
                return _route(parent, cell, t, n_cells)
            continue
        nt = t + 1
        base = nt * n_cells
        for nxt in (cell, *nbrs[cell]):
            if nxt < 0 or blocked[nxt]:
                continue
            nkey = base + nxt
            if nkey in closed or (nxt, nt) in vertex:
                continue
            held = holds.get(nxt)
            if held is not None and held <= nt:
                continue
            if nxt != cell and (nxt, cell, t) in edges:
                continue
            hn = 0 if park or h is None else h[nxt]
            if hn < 0:
                continue
            ng = g + 1 if cell_cost is None else g + 1 + int(cell_cost[nxt])
            if nkey in best and best[nkey] <= ng:
                continue
            best[nkey] = ng
            parent[nkey] = cell
            heappush(heap, (ng + hn, hn, nt, ng, nxt))
    return None


QUARTERS = ((0, 2, 1, 1), (2, 0, 1, 1), (1, 1, 0, 2), (1, 1, 2, 0))
"""Quarter turns from heading h (row) to move a (column), both in action order up, down, left, right (the table
`warehouse.planners.route_costs.QUARTER_TURNS`, kept here so this module imports no planner)."""


def _astar_turns(start: int, goal: int, heuristic: Sequence[int] | None, nbrs: Neighbours,
                 blocked: Sequence[bool], table: ReservationTable, horizon: int, window: int | None,
                 cell_cost: Sequence[int] | None, turn: float, heading: int) -> list[int] | None:
    """`space_time_astar` with turn costs: A* over (tick, cell, heading), the same rules as `_astar` (reservations,
    holds, swaps, the window, parking), a state's cost its ticks plus its cell costs plus its turns' costs (a float),
    closed when popped; ties in the heap: lower f, then lower h, then earlier tick, then lower cell, then heading."""
    begun = _begin(start, goal, heuristic, blocked, table, horizon, window)
    if begun is None:
        return None
    park, limit, h0 = begun
    h = heuristic
    vertex, edges, holds, last = table.vertex, table.edges, table.holds, table.last
    n_cells = len(nbrs)
    key0 = start * 5 + heading + 1
    parent: dict[int, int] = {key0: -1}
    best: dict[int, float] = {key0: 0.0}
    closed: set[int] = set()
    heap: list[tuple[float, int, int, float, int, int]] = [(float(h0), h0, 0, 0.0, start, heading)]
    while heap:
        _, _, t, g, cell, hd = heappop(heap)
        key = (t * n_cells + cell) * 5 + hd + 1
        if key in closed:
            continue
        closed.add(key)
        if ((park or cell == goal) and t > last.get(cell, -1)) or (t >= limit and window is not None
                                                                  and t >= window):
            out = [cell]
            while parent[key] >= 0:
                key = parent[key]
                out.append(key // 5 % n_cells)
            out.reverse()
            return out
        if t >= limit:
            continue
        nt = t + 1
        base = nt * n_cells
        for a, nxt in enumerate((cell, *nbrs[cell])):
            if nxt < 0 or blocked[nxt]:
                continue
            nhd = hd if a == 0 else a - 1
            nkey = (base + nxt) * 5 + nhd + 1
            if nkey in closed or (nxt, nt) in vertex:
                continue
            held = holds.get(nxt)
            if held is not None and held <= nt:
                continue
            if nxt != cell and (nxt, cell, t) in edges:
                continue
            hn = 0 if park or h is None else h[nxt]
            if hn < 0:
                continue
            ng = g + 1.0 + (0.0 if cell_cost is None else float(cell_cost[nxt]))
            if a and hd >= 0:
                ng += turn * QUARTERS[hd][a - 1]
            if nkey in best and best[nkey] <= ng:
                continue
            best[nkey] = ng
            parent[nkey] = key
            heappush(heap, (ng + hn, hn, nt, ng, nxt, nhd))
    return None


def _route(parent: dict[int, int], cell: int, t: int, n_cells: int) -> list[int]:
    out = [cell]
    while t > 0:
        cell = parent[t * n_cells + cell]
        t -= 1
        out.append(cell)
    out.reverse()
    return out


_Grid = StaticGrid
"""The static part shared by planner and controller (see `warehouse.layout.StaticGrid`)."""


class PrioritizedPlanner:
    """Offline prioritised planning: robots in priority order, each by space-time A* around the earlier ones.

    Robots may wait in place. Vertex reservations forbid two robots on one
    cell at one tick, edge reservations forbid swaps, and a robot that has
    arrived holds its goal for good (a later route may not pass through it,
    and a robot may only stop where no earlier route passes later).
    """

    def __init__(self, layout: Layout, max_horizon: int | None = None, restarts: int = 3) -> None:
        self.grid = _Grid(layout)
        self.layout = layout
        self.max_horizon = max_horizon if max_horizon is not None else max(64, 4 * (layout.height + layout.width))
        """Latest tick a route may reach its goal at."""
        self.restarts = restarts
        """How often a failed robot is moved to the front of the order before it is left waiting."""
        self.unreached: list[int] = []
        """Robots of the last `plan` left waiting at their start (no route was found)."""

    def plan(
        self,
        starts: list[int],
        goals: list[int],
        reserved: ReservationTable | None = None,
        order: Sequence[int] | None = None,
    ) -> list[list[int]]:
        """Collision-free routes from `starts` to `goals` (flat cells), tick 0 = the starts.

        `reserved` holds space-time cells and moves already taken (it is not
        changed); `order` is the priority order (default: robot index).
        Every route has the same length (the makespan + 1): a robot that has
        arrived stays on its goal. A robot for which no route exists waits at
        its start throughout and is listed in `unreached`.
        """
        if len(starts) != len(goals):
            raise ValueError(f"plan: {len(starts)} starts but {len(goals)} goals")
        if len(set(starts)) != len(starts):
            raise ValueError("plan: two robots share a start cell")
        self.grid.check_cells("starts", starts)
        self.grid.check_cells("goals", goals)
        n = len(starts)
        prio = list(order) if order is not None else list(range(n))
        if sorted(prio) != list(range(n)):
            raise ValueError("plan: order must be a permutation of the robot indices")
        stuck: set[int] = set()
        restarts = self.restarts
        g = self.grid
        while True:
            table = reserved.copy() if reserved is not None else ReservationTable()
            for j in stuck:
                table.hold(starts[j], 0, j)
            routes: dict[int, list[int]] = {}
            failed = -1
            for i in prio:
                if i in stuck:
                    routes[i] = [starts[i]]
                    continue
                route = space_time_astar(
                    starts[i], goals[i], g.heuristic(goals[i]), g.nbrs, g.blocked, table, self.max_horizon
                )
                if route is None:
                    failed = i
                    break
                table.reserve_path(route, i)
                routes[i] = route
            if failed < 0:
                break
            if restarts > 0 and prio[0] != failed:
                restarts -= 1
                prio.remove(failed)
                prio.insert(0, failed)
            else:
                stuck.add(failed)
        self.unreached = sorted(stuck)
        length = max(len(r) for r in routes.values()) if routes else 1
        return [routes[i] + [routes[i][-1]] * (length - len(routes[i])) for i in range(n)]


class BaselineController:
    """Online baseline for a live warehouse: replan every tick, act on the first step.

    Each tick every robot is planned by windowed space-time A* (``window``
    ticks ahead) in priority order: robots with a destination by index, then
    robots without one, which park out of the others' way. Humans' current
    cells are obstacles for the next tick (where they go later is unknown,
    so the next tick's replan handles it). A final pass turns into a wait
    every move that would enter a cell another robot stays on or moves into
    this tick, swap with another robot, or enter a human or shelf, so the
    fleet's own moves never collide whatever the plans say. Following a
    robot that leaves its cell on the same tick is allowed.
    """

    def __init__(self, layout: Layout, window: int = 24) -> None:
        if window < 1:
            raise ValueError(f"window: must be at least 1, got {window}")
        self.grid = _Grid(layout)
        self.layout = layout
        self.window = window
        """Planning horizon in ticks; beyond it robots are not coordinated."""

    def plans(self, robot_cells: list[int], destinations: list[int], human_cells: list[int],
              cell_cost: Sequence[int] | None = None, turn: float = 0.0,
              headings: Sequence[int] | None = None,
              heuristics: dict[int, Sequence[int]] | None = None) -> list[list[int]]:
        """This tick's windowed routes (tick 0 = now) per robot, before the conflict pass.

        `destinations[i]` is the flat cell robot `i` heads for, or -1 when it
        has none (it then stays put unless in the way). A robot with
        `robot_cells[i]` < 0 is off the floor and gets an empty route.
        `cell_cost`: extra ticks per tick spent on each cell (`space_time_astar`; None: none). `turn`: ticks per
        quarter turn, `headings[i]` robot `i`'s heading (`space_time_astar`; None: every robot -1). `heuristics`: per
        destination the heuristic to use instead of the shortest distance (with `cell_cost`, the cheapest cost to
        go, so a route ending at the window is scored on what is left to pay, not on the distance alone).
        """
        if headings is not None and len(headings) != len(robot_cells):
            raise ValueError(f"plans: {len(robot_cells)} robots but {len(headings)} headings")
        if len(robot_cells) != len(destinations):
            raise ValueError(f"actions: {len(robot_cells)} robots but {len(destinations)} destinations")
        g = self.grid
        table = ReservationTable()
        for h in human_cells:
            table.reserve_cell(h, 1, HUMAN)
        n = len(robot_cells)
        on_floor = [i for i in range(n) if robot_cells[i] >= 0]
        busy = [i for i in on_floor if destinations[i] >= 0 and destinations[i] != robot_cells[i]]
        busy_set = set(busy)
        rest = [i for i in on_floor if i not in busy_set]
        routes: list[list[int]] = [[] for _ in range(n)]
        for i in busy + rest:
            cell, dest = robot_cells[i], destinations[i]
            heur = None if dest < 0 else heuristics[dest] if heuristics is not None and dest in heuristics \
                else g.heuristic(dest)
            hd = -1 if headings is None else int(headings[i])
            route = space_time_astar(cell, dest, heur, g.nbrs, g.blocked, table, self.window, self.window, cell_cost,
                                     turn, hd)
            if route is None and dest >= 0:
                route = space_time_astar(cell, -1, None, g.nbrs, g.blocked, table, self.window, self.window,
                                         cell_cost, turn, hd)
            if route is None:
                route = [cell]  # boxed in: wait
            table.reserve_path(route, i)
            routes[i] = route
        return routes

    def actions(self, robot_cells: list[int], destinations: list[int], human_cells: list[int]) -> list[int | None]:
        """Per robot an action 0-3 (up, down, left, right) or None (wait) for this tick."""
        routes = self.plans(robot_cells, destinations, human_cells)
        nxt = [r[1] if len(r) > 1 else c for r, c in zip(routes, robot_cells, strict=True)]
        nxt = resolve_moves(robot_cells, nxt, human_cells, self.grid.nbrs, self.grid.blocked)
        out: list[int | None] = []
        for cell, target in zip(robot_cells, nxt, strict=True):
            out.append(None if cell < 0 or target == cell else self.grid.nbrs[cell].index(target))
        return out


def resolve_moves(
    cells: Sequence[int],
    targets: Sequence[int],
    human_cells: Sequence[int],
    nbrs: Neighbours,
    blocked: Sequence[bool],
) -> list[int]:
    """Turn into waits the moves that would collide; earlier robots win ties.

    A move is kept only if its target is a 4-neighbour on the floor, holds no
    human, is the next cell of no other robot and is not a swap. Waits are
    always safe (humans never step onto robots), and each round only turns
    moves into waits, so at most n rounds are needed. Robots with a negative
    cell are off the floor and ignored.
    """
    humans = set(human_cells)
    nxt = list(targets)
    for i, c in enumerate(cells):
        if c < 0:
            continue
        t = nxt[i]
        if t != c and (t < 0 or t not in nbrs[c] or blocked[t] or t in humans):
            nxt[i] = c
    at = {c: i for i, c in enumerate(cells) if c >= 0}
    while True:
        taken: dict[int, int] = {}
        for i, c in enumerate(cells):
            if c >= 0 and nxt[i] == c:
                taken[c] = i
        reverted = False
        for i, c in enumerate(cells):
            t = nxt[i]
            if c < 0 or t == c:
                continue
            j = at.get(t)
            if t in taken or (j is not None and nxt[j] == c):
                nxt[i] = c
                reverted = True
            else:
                taken[t] = i
        if not reverted:
            return nxt
