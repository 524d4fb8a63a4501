"""PIBT in pure Python (`warehouse.pibt`) against the compiled one (`warehouse.pibt_kernels`).

    .venv/bin/python -m benchmarks.pibt_speed [--ticks 60] [--repeat 3] [--pool 512] [--cache-ticks 300] [--csv out.csv]
        [--skip-compile]
    .venv/bin/python -m benchmarks.pibt_speed --fleet big_64 movingai_warehouse_100 my.txt:1000 [--fleet-ticks 300]
        [--planner pibt] [--seed 0] [--csv out.csv]

One lifelong tick of plain PIBT (`PibtKernels.step` on arrays): distance preferences
(ties at random), the PIBT step with the `Priorities` values, and the priority update; a robot
on its goal gets the next goal from a fixed pool of `--pool` random floor cells. Every variant
runs the same ticks from the same seed, and the run checks they end on the same cells.

* ``python``: `warehouse.pibt` (`distance_preferences`, `pibt_step`, `Priorities`);
* ``lists``: `warehouse.pibt_kernels`' functions of the same signatures (lists in, lists out);
* ``arrays``: `PibtKernels.step`, the same tick on numpy arrays in one compiled call.

Times are CPU seconds of this process (`time.process_time`: the machine may be shared), the
best of `--repeat` runs. Distances are warmed up first (Python's per-goal cache and the compiled
LRU cache both hold the whole pool), so the figures are the steady per-tick cost; what a goal outside the cache
costs (one BFS over the floor) is printed per map. Maps: POGEMA's warehouse (`wfi_warehouse`
of the LMAPF benchmark's 03-warehouse, '#' blocked) at 32, 64, 128 and 192 robots, and the
MovingAI 161 × 63 warehouse at 1,000. Then what bounding the distance cache costs: the
1,000 robots with goals anywhere on the MovingAI floor (more distinct goals than the cache
holds), `PibtKernels.step` per tick and BFS runs per tick at the default bound and a smaller
one. Also the first-compile time of the kernels: a fresh interpreter with an empty
NUMBA_CACHE_DIR making its first call of each, then one with the cache filled.

``--fleet``: whole served fleets instead (`FleetSim` on a never-empty task queue, humans walking:
a ``warehouse evaluate --lifelong`` run, `warehouse.lifelong.run_lifelong`), each layout (a
built-in name or a layout / MovingAI file, ``:N`` for N robots, default the layout's own) with
the planner on the compiled kernels and on the Python reference (``compiled_pibt``). Printed: wall
ms per tick (the whole tick) and the planner's ms per tick, and the deliveries; the run checks
both variants end on the same cells with the same deliveries.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from warehouse import pibt
from warehouse import pibt_kernels as pk
from warehouse.layout import Layout
from warehouse.movingai import parse_map

SHARED = Path(__file__).resolve().parents[2] / "shared"
"""The shared data folder beside the checkout (``../shared``), as for the other benchmarks' maps."""
POGEMA_MAPS = SHARED / "benchmarks/pogema-lmapf/03-warehouse/maps.yaml"
MOVINGAI_MAP = SHARED / "maps/warehouse-10-20-10-2-1.map"
RUNS = (("wfi_warehouse", 32), ("wfi_warehouse", 64), ("wfi_warehouse", 128), ("wfi_warehouse", 192),
        ("warehouse-10-20-10-2-1", 1000))

FIRST_CALLS = """
import time
t = time.process_time()
import numpy as np
from warehouse import pibt, pibt_kernels as pk
from warehouse.layout import default_layout
grid = pibt.PibtGrid(default_layout())
free = list(grid.layout.free_cells)
pos, goals = free[:4], free[-4:]
prefs = pk.distance_preferences(grid, pos, goals, np.random.default_rng(0))
pk.distance_preferences(grid, pos, goals, None, [grid.distances(g) for g in goals])
pk.q_preferences(grid, pos, np.zeros((4, 5)), goals=goals, near_tie=0.9)
pk.pibt_step(grid, pos, prefs, [1.0, 0.5, 0.25, 0.0])
pk.PibtKernels.for_grid(grid).step(np.array(pos), np.array(goals), np.zeros(4, np.int64), np.zeros(4))
print(time.process_time() - t)
"""


def _layout(name: str, free: np.ndarray) -> Layout:
    h, w = free.shape
    text = "\n".join("".join("." if free[r, c] else "#" for c in range(w)) for r in range(h))
    shelves = frozenset((r, c) for r in range(h) for c in range(w) if not free[r, c])
    return Layout(text=text, height=h, width=w, shelves=shelves, desks=(), goals=(), robot_starts=(),
                  human_starts=(), name=name)


def load_map(name: str) -> Layout:
    """The POGEMA warehouse ('#' blocked, every other character free) or the MovingAI map."""
    if name == "wfi_warehouse":
        rows = yaml.safe_load(POGEMA_MAPS.read_text())[name].splitlines()
        return _layout(name, np.array([[ch != "#" for ch in row] for row in rows]))
    m = parse_map(MOVINGAI_MAP.read_text(), source=str(MOVINGAI_MAP))
    free = np.ones((m.height, m.width), bool)
    for r, c in m.blocked:
        free[r, c] = False
    return _layout(name, free)


def _instance(lay: Layout, robots: int, pool_size: int, seed: int) -> tuple[list[int], list[int], list[int]]:
    rng = np.random.default_rng(seed)
    free = np.array(lay.free_cells)
    if robots >= len(free):
        raise SystemExit(f"{lay.name}: {robots} robots need more than {len(free)} floor cells")
    starts = [int(c) for c in rng.choice(free, size=robots, replace=False)]
    pool = [int(c) for c in rng.choice(free, size=min(pool_size, len(free)), replace=False)]
    goals = [pool[int(k)] for k in rng.integers(0, len(pool), robots)]
    return starts, goals, pool


def _next(pool: list[int], i: int, tick: int) -> int:
    return pool[(i * 7919 + tick * 104729) % len(pool)]


def run_python(grid: pibt.PibtGrid, starts: list[int], goals: list[int], pool: list[int], ticks: int,
               seed: int, compiled: bool) -> tuple[float, float, list[int]]:
    """(ms per tick, ms per tick in the two calls `distance_preferences` + `pibt_step`, final cells)."""
    dp = pk.distance_preferences if compiled else pibt.distance_preferences
    step = pk.pibt_step if compiled else pibt.pibt_step
    rng = np.random.default_rng(seed)
    pos, goals = list(starts), list(goals)
    prio = pibt.Priorities(len(pos))
    calls = 0.0
    t = time.process_time()
    for tick in range(ticks):
        values = prio.values()
        c = time.process_time()
        pos = step(grid, pos, dp(grid, pos, goals, rng), values)
        calls += time.process_time() - c
        arrived = [p == g for p, g in zip(pos, goals, strict=True)]
        prio.update(arrived)
        goals = [_next(pool, i, tick) if hit else g for i, (hit, g) in enumerate(zip(arrived, goals, strict=True))]
    return (time.process_time() - t) / ticks * 1e3, calls / ticks * 1e3, pos


def run_arrays(grid: pibt.PibtGrid, starts: list[int], goals: list[int], pool: list[int], ticks: int,
               seed: int) -> tuple[float, list[int]]:
    kernels = pk.PibtKernels.for_grid(grid)
    rng = np.random.default_rng(seed)
    n = len(starts)
    pos, goal = np.array(starts, np.int64), np.array(goals, np.int64)
    waiting = np.zeros(n, np.int64)
    tie = np.array(pibt.Priorities(n).tie)
    pool_arr = np.array(pool, np.int64)
    index = np.arange(n, dtype=np.int64)
    t = time.process_time()
    for tick in range(ticks):
        pos, waiting = kernels.step(pos, goal, waiting, tie, rng)
        hit = pos == goal
        goal[hit] = pool_arr[(index[hit] * 7919 + tick * 104729) % len(pool)]
    return (time.process_time() - t) / ticks * 1e3, pos.tolist()


def cache_cost(grid: pibt.PibtGrid, robots: int, ticks: int, seed: int, max_tables: int | None
               ) -> tuple[float, float, int, int]:
    """Lifelong ticks of `PibtKernels.step` with goals anywhere on the floor (every floor cell in the
    pool) and a cache of at most `max_tables` rows, filled with the first goals by an untimed tick:
    (CPU ms per tick, BFS runs per tick, bound, rows held at the end)."""
    kernels = pk.PibtKernels(grid, max_tables)
    pk.PibtKernels._by_grid[grid] = kernels
    lay = grid.layout
    starts, goals, pool = _instance(lay, robots, len(lay.free_cells), seed)
    run_arrays(grid, starts, goals, pool, 1, seed)  # compile outside the clock
    kernels.bfs_runs = 0
    ms, _ = run_arrays(grid, starts, goals, pool, ticks, seed)
    return ms, kernels.bfs_runs / ticks, kernels.max_tables, kernels.table.shape[0]


def bfs_cost(grid: pibt.PibtGrid, goal: int, reps: int = 20) -> tuple[float, float]:
    """CPU ms of one shortest-distance table: compiled BFS (a cache miss) and `Layout.distances_to`."""
    kernels = pk.PibtKernels(grid, max_tables=1)
    kernels.distances(goal)
    t = time.process_time()
    for k in range(reps):
        kernels.distances(grid.layout.free_cells[k])  # a new goal each time: the one row is replaced
    compiled = (time.process_time() - t) / reps * 1e3
    t = time.process_time()
    grid.layout.distances_to(goal)
    return compiled, (time.process_time() - t) * 1e3


def first_compile() -> tuple[float, float]:
    """CPU seconds of the first calls in a fresh interpreter: empty NUMBA_CACHE_DIR, then filled."""
    root = Path(__file__).resolve().parents[1]
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for _ in range(2):
            done = subprocess.run([sys.executable, "-c", FIRST_CALLS], env=env, cwd=root, capture_output=True,
                                  text=True, check=True)
            out.append(float(done.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def load_kernels() -> None:
    """Call every kernel the PIBT planners use once (the jam rule's costs too), so loading them is not timed."""
    from warehouse.layout import default_layout

    grid = pibt.PibtGrid(default_layout())
    free = list(grid.layout.free_cells)
    pos, goals = free[:4], free[-4:]
    prefs = pk.distance_preferences(grid, pos, goals, np.random.default_rng(0))
    pk.distance_preferences(grid, pos, goals, None, list(grid.costs(goals, np.zeros(grid.layout.n_cells, np.int64))))
    pk.q_preferences(grid, pos, np.zeros((4, 5)), goals=goals, near_tie=0.9)
    pk.pibt_step(grid, pos, prefs, [1.0, 0.5, 0.25, 0.0])
    pk.PibtKernels.for_grid(grid).step(np.array(pos), np.array(goals), np.zeros(4, np.int64), np.zeros(4))


def fleet_run(layout: Layout, robots: int, planner: str, ticks: int, seed: int, compiled: bool
              ) -> tuple[float, float, int, list[int]]:
    """(wall ms per tick, planner ms per tick, deliveries, final cells) of one lifelong fleet run."""
    from warehouse.fleet import FleetSim
    from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, run_world

    def world() -> tuple[FleetSim, TaskWorld]:
        sim = FleetSim.new(layout, None, robots, len(layout.human_starts), seed=seed, planner=planner,
                           compiled_pibt=compiled)
        return sim, TaskWorld(sim, TaskQueue(stream=TaskStream(layout, seed)))

    sim, w = world()
    run_world(w, sim.planner_object, 2)  # load the kernels outside the clock
    sim, w = world()
    times = run_world(w, sim.planner_object, ticks)
    return (1000.0 * sum(times.tick_seconds) / ticks, 1000.0 * sum(times.plan_seconds) / ticks,
            sum(r.deliveries for r in sim.robots), [r.cell for r in sim.robots])


def fleet_main(specs: list[str], planner: str, ticks: int, seed: int, csv_path: str | None) -> int:
    from benchmarks.harness import read_layout
    from warehouse.layout import with_robot_starts

    load_kernels()
    header = ("layout", "floor", "robots", "humans", "planner", "ticks", "compiled_tick_ms", "compiled_plan_ms",
              "python_tick_ms", "python_plan_ms", "plan_x", "deliveries")
    print("wall ms per tick (whole tick) and planner ms per tick, compiled kernels vs the Python reference")
    print(" ".join(f"{h:>16}" for h in header))
    rows = []
    for spec in specs:
        name, _, count = spec.partition(":")
        layout = read_layout(name, "--fleet")
        if count and not count.isdigit():
            raise SystemExit(f"--fleet {spec}: the robot count after ':' must be a whole number")
        robots = int(count) if count else len(layout.robot_starts)
        if robots > len(layout.robot_starts):
            layout = with_robot_starts(layout, robots)
        c_tick, c_plan, c_del, c_cells = fleet_run(layout, robots, planner, ticks, seed, True)
        p_tick, p_plan, p_del, p_cells = fleet_run(layout, robots, planner, ticks, seed, False)
        if (c_del, c_cells) != (p_del, p_cells):
            raise SystemExit(f"--fleet {spec}: the compiled and Python fleets ended differently")
        row = (layout.name, len(layout.free_cells), robots, len(layout.human_starts), planner, ticks,
               round(c_tick, 3), round(c_plan, 3), round(p_tick, 3), round(p_plan, 3), round(p_plan / c_plan, 1),
               c_del)
        rows.append(row)
        print(" ".join(f"{v:>16}" for v in row), flush=True)
    if csv_path:
        with open(csv_path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=60, help="timed lifelong ticks per run (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per variant, the best counts (default 3)")
    ap.add_argument("--pool", type=int, default=512, help="distinct goal cells (default 512)")
    ap.add_argument("--cache-ticks", type=int, default=300, help="ticks of the cache-cost runs (default 300)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", help="also write the table to this CSV file")
    ap.add_argument("--skip-compile", action="store_true", help="do not measure the first-compile time")
    ap.add_argument("--fleet", nargs="+", metavar="LAYOUT[:ROBOTS]",
                    help="time whole lifelong fleets on these layouts instead (compiled vs Python PIBT)")
    ap.add_argument("--fleet-ticks", type=int, default=300, help="ticks per fleet run (default 300)")
    ap.add_argument("--planner", choices=("pibt",), default="pibt",
                    help="the fleet's planner (qtable needs a policy trained on each layout)")
    args = ap.parse_args(argv)
    if args.fleet:
        if args.fleet_ticks < 1:
            ap.error("--fleet-ticks: need at least 1")
        return fleet_main(args.fleet, args.planner, args.fleet_ticks, args.seed, args.csv)
    if min(args.ticks, args.pool, args.repeat, args.cache_ticks) < 1:
        ap.error("--ticks, --repeat, --pool and --cache-ticks: need at least 1")
    if not args.skip_compile:
        cold, warm = first_compile()
        print(f"first calls of every kernel in a fresh interpreter: {cold:.1f} CPU s with an empty "
              f"NUMBA_CACHE_DIR, {warm:.2f} CPU s from the cache")
    grids: dict[str, pibt.PibtGrid] = {}
    rows = []
    header = ("map", "cells", "floor", "robots", "py_tick_ms", "py_calls_ms", "lists_calls_ms", "arrays_tick_ms",
              "lists_x", "arrays_x")
    print("py_tick: a whole tick in Python; py_calls / lists_calls: its distance_preferences + pibt_step calls,\n"
          "Python / compiled with the same signatures; arrays_tick: PibtKernels.step, the whole tick;\n"
          "lists_x = py_calls / lists_calls, arrays_x = py_tick / arrays_tick")
    print(" ".join(f"{h:>14}" for h in header))
    for name, robots in RUNS:
        if name not in grids:
            grids[name] = pibt.PibtGrid(load_map(name))
            grid = grids[name]
            miss, py_bfs = bfs_cost(grid, grid.layout.free_cells[0])
            kernels = pk.PibtKernels.for_grid(grid)
            print(f"{name}: one BFS table (a goal outside the cache) {miss:.3f} ms compiled, {py_bfs:.2f} ms "
                  f"in Python; cache bound {kernels.max_tables} tables x {4 * grid.layout.n_cells} bytes")
        grid = grids[name]
        starts, goals, pool = _instance(grid.layout, robots, args.pool, args.seed)
        for g in pool:  # warm both distance caches with the whole pool
            grid.distances(g)
        pk.PibtKernels.for_grid(grid).distance_rows(np.array(pool, np.int64))
        run_python(grid, starts, goals, pool, 1, args.seed, compiled=True)  # compile outside the clock
        run_arrays(grid, starts, goals, pool, 1, args.seed)
        py = [run_python(grid, starts, goals, pool, args.ticks, args.seed, False) for _ in range(args.repeat)]
        li = [run_python(grid, starts, goals, pool, args.ticks, args.seed, True) for _ in range(args.repeat)]
        ar = [run_arrays(grid, starts, goals, pool, args.ticks, args.seed) for _ in range(args.repeat)]
        py_ms, py_calls = min(r[0] for r in py), min(r[1] for r in py)
        li_calls = min(r[1] for r in li)
        ar_ms = min(r[0] for r in ar)
        if not py[0][2] == li[0][2] == ar[0][1]:
            raise SystemExit(f"{name}, {robots} robots: the compiled runs ended on other cells than Python's")
        lay = grid.layout
        row = (name, lay.n_cells, len(lay.free_cells), robots, round(py_ms, 3), round(py_calls, 3),
               round(li_calls, 3), round(ar_ms, 3), round(py_calls / li_calls, 1), round(py_ms / ar_ms, 1))
        rows.append(row)
        print(" ".join(f"{v:>14}" for v in row))
    grid = grids[RUNS[-1][0]]
    print(f"{RUNS[-1][0]}, {RUNS[-1][1]} robots, goals anywhere on the floor, {args.cache_ticks} ticks "
          "(PibtKernels.step; what the bounded distance cache costs):")
    for bound in (None, 1024):
        ms, per_tick, tables, held = cache_cost(grid, RUNS[-1][1], args.cache_ticks, args.seed, bound)
        print(f"  bound {tables} rows: {held} rows held ({held * 4 * grid.layout.n_cells / 2**20:.0f} MiB), "
              f"{ms:.3f} ms per tick, {per_tick:.1f} BFS per tick")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
