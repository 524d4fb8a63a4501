"""What the route metrics (`warehouse.path_metrics`) cost a lifelong fleet's tick.

    .venv/bin/python -m benchmarks.route_metrics_cost [--fleet ../shared/maps/warehouse-10-20-10-2-1.map:1000 ...]
        [--ticks 100]
        [--planner pibt] [--seed 0] [--csv out/benchmarks/route_metrics_cost.csv]

For each layout (a built-in name or a layout / MovingAI file, ``:N`` for N robots, default the layout's
own), one lifelong fleet (`warehouse.lifelong.TaskWorld` on a never-empty task queue, humans walking)
runs `--ticks` ticks with the route metrics fed every tick. Printed: wall ms per whole tick (the metrics
included), ms per tick of `PathMetrics.update` alone and of the list of robot cells it is fed, and their
share of the tick. A second fleet of the same seed without the metrics checks that measuring changed
no move (the same cells and deliveries at the end). Figures are wall times on a possibly shared machine:
the manifest beside the CSV records the load average.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from benchmarks.harness import (
    ROOT,
    Session,
    machine_line,
    parser,
    positive_int,
    print_table,
    read_layout,
)

MAP = ROOT.parent / "shared/maps/warehouse-10-20-10-2-1.map"
"""The MovingAI 161 x 63 warehouse in the shared data folder beside the checkout."""


def fleet_cost(spec: str, planner: str, ticks: int, seed: int) -> dict[str, Any]:
    """One layout's row: tick and metrics times (ms per tick) and the deliveries."""
    from warehouse.fleet import FleetSim
    from warehouse.layout import with_robot_starts
    from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, route_metrics, run_world
    from warehouse.movingai import MapPlacement, load_map_layout

    name, _, count = spec.partition(":")
    if count and not count.isdigit():
        raise SystemExit(f"--fleet {spec}: the robot count after ':' must be a whole number")
    if name.endswith(".map"):  # a MovingAI floor plan: desks, goals, robots and humans placed on it
        layout = load_map_layout(name, MapPlacement(desks=20, goals=40, robots=int(count) if count else None,
                                                    humans=20))
    else:
        layout = read_layout(name, "--fleet")
    robots = int(count) if count else len(layout.robot_starts)
    if robots > len(layout.robot_starts):
        layout = with_robot_starts(layout, robots)
    humans = len(layout.human_starts)

    def fleet(measured: bool) -> tuple[FleetSim, TaskWorld, Any]:
        sim = FleetSim.new(layout, None, robots, humans, seed=seed, planner=planner)  # type: ignore[arg-type]
        metrics = route_metrics(layout, robots) if measured else None
        return sim, TaskWorld(sim, TaskQueue(stream=TaskStream(layout, seed)), metrics), metrics

    sim, world, _ = fleet(True)
    run_world(world, sim.planner_object, 2)  # load the kernels outside the clock
    sim, world, metrics = fleet(True)
    spent = [0.0, 0.0]
    update = metrics.update

    def timed(cells: Any, people: Any = (), deliveries: int = 0, active: Any = None) -> None:
        t0 = time.perf_counter()
        update(cells, people, deliveries, active)
        spent[0] += time.perf_counter() - t0

    metrics.update = timed
    times = run_world(world, sim.planner_object, ticks)
    for _ in range(ticks):  # the cell list the world builds for the metrics every tick
        t0 = time.perf_counter()
        [r.cell for r in sim.robots]
        spent[1] += time.perf_counter() - t0
    plain, plain_world, _ = fleet(False)
    run_world(plain_world, plain.planner_object, ticks)
    if [r.cell for r in plain.robots] != [r.cell for r in sim.robots]:
        raise SystemExit(f"--fleet {spec}: the fleet with the metrics ended elsewhere than the one without")
    tick_ms = 1000.0 * sum(times.tick_seconds) / ticks
    update_ms = 1000.0 * spent[0] / ticks
    cells_ms = 1000.0 * spent[1] / ticks
    return {"layout": layout.name, "robots": robots, "humans": humans, "planner": planner, "ticks": ticks,
            "tick_ms": round(tick_ms, 3), "update_ms": round(update_ms, 4), "cells_ms": round(cells_ms, 4),
            "share_pct": round(100.0 * (update_ms + cells_ms) / tick_ms, 2),
            "deliveries": sum(r.deliveries for r in sim.robots),
            **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in metrics.summary().items()}}


def main(argv: list[str] | None = None) -> int:
    ap = parser(__doc__, csv_default="out/benchmarks/route_metrics_cost.csv")
    ap.add_argument("--fleet", nargs="+", metavar="LAYOUT[:ROBOTS]", default=[str(MAP) + ":1000"],
                    help="layouts to run; a .map file gets 20 desks, 40 goals, the robots and 20 humans placed on it "
                         "(default: the MovingAI warehouse-10-20-10-2-1.map with 1000 robots)")
    ap.add_argument("--ticks", type=positive_int, default=100, help="timed ticks per fleet (default 100)")
    ap.add_argument("--planner", choices=("pibt", "baseline"), default="pibt", help="who moves the robots (default pibt)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fleet and its tasks (default 0)")
    args = ap.parse_args(argv)
    session = Session(argv)
    print(machine_line())
    rows = [fleet_cost(spec, args.planner, args.ticks, args.seed) for spec in args.fleet]
    print_table(rows)
    session.write_csv(args.csv, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
