"""Simulation at scale: planning time, first tick, throughput and memory against fleet size.

    .venv/bin/python -m benchmarks.scale                       # the docs' table (minutes; 10,000 robots included)
    .venv/bin/python -m benchmarks.scale --cases movingai:10,100 --ticks 20 --out ''   # a quick look

Each case is one lifelong run of the served fleet's world (`warehouse.lifelong`: `FleetSim` fed by
the never-empty task queue, seed 0) on a map of ``../shared/maps`` converted by `warehouse layout
convert`'s rule (`warehouse.movingai.place_on_map`):

* ``movingai``: ``warehouse-10-20-10-2-1.map`` (161 x 63), 50 desks on the left border, 500 goals
  beside the shelves (seed 0), robots one line inside the desks, no humans;
* ``lorr``: the League of Robot Runners' ``lorr-warehouse_long_corridor_large.map`` (500 x 140), its
  own marks: every ``E`` cell a desk, every ``S`` cell without a robot a goal, robots drawn among the
  cells that are not desks (seed 0), no humans.

``qtable`` needs a policy trained on the map (``--policy movingai=FILE``, e.g. `warehouse train` on the layout
``warehouse layout convert warehouse-10-20-10-2-1.map --robots 1000 --desks 50 --goals 500 --humans 0
--seed 0`` writes); its cases run on that policy's own layout (its first N robot starts), whatever the
fleet's size, and only on the map the policy was trained on: a Q-table has a row per cell and
destination, which on the LoRR map (38,643 free cells) would not fit in memory.

Every case runs in a fresh Python process (``--one``), so the first tick is what a new process
pays (loading the compiled kernels from numba's on-disk cache, the first distance rows) and the
peak resident memory (``ru_maxrss``) is that case's own. Per tick it records the wall time of the
whole tick (`world_tick`), the planner's part of it (the rest is the world: arrivals, the stall rule,
the move rule, dispatch, bookkeeping), the process's CPU time over the tick and over the planner's part; medians and 95th percentiles are
over the ticks after the first. The distance cache's hit rate, searches and milliseconds per
search (`warehouse.distances.DistanceCache.stats`) come from the same run. On a shared machine
wall times move with the load (the manifest records it; CPU time moves less).

``--out DIR`` writes ``scale.csv``, ``manifest.json`` (command, commit, date, load) and
``scale.png`` (the planner's ms and deliveries per tick against robots, one line per planner and map),
the files `warehouse.report`'s ``scaling`` block renders. With ``--add`` the run's rows join those
already in ``DIR/scale.csv`` (a row of the same map, planner and robots is replaced) and the manifest
lists every run's command, so a long table can be measured in several shorter runs.

``gpibt`` plans with one cost-to-go map per robot while those fit in
`warehouse.planners.gpibt.MAP_BYTES`, and from the shared distance rows beyond
(`GpibtConfig.maps`, ``auto``): on these maps per-robot maps up to 1,000
robots on the MovingAI map, shared maps on the LoRR map.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.harness import ROOT, Session, git_commit, load_average, print_table

MAPS_DIR = ROOT.parent / "shared" / "maps"
MAPS = {"movingai": "warehouse-10-20-10-2-1.map", "lorr": "lorr-warehouse_long_corridor_large.map"}
DEFAULT_CASES = "movingai:10,30,100,300,1000;lorr:2500,5000,10000"
DEFAULT_PLANNERS = "pibt,gpibt,wppl,baseline"
DEFAULT_CAPS = "baseline=100,wppl=1000"
"""Space-time A* replans every robot every tick: at 100 robots it already spends tens of times PIBT's time; ``wppl``
(by iteration count in the fleet) runs gpibt's rollout over a window plus its LNS, so it stays on the MovingAI map."""
COLUMNS = ("map", "planner", "robots", "ticks", "setup_s", "first_tick_ms", "tick_ms_median", "tick_ms_p95",
           "plan_ms_median", "plan_cpu_ms_median", "world_ms_median", "cpu_ms_median", "deliveries", "deliveries_per_tick",
           "peak_rss_mib", "cache_hit_rate", "bfs_searches", "bfs_ms_per_goal", "cache_mib")


def placement(name: str, robots: int) -> Any:
    """The documented placement of map `name` for `robots` robots."""
    from warehouse.movingai import MapPlacement

    if name == "movingai":
        return MapPlacement(desks=50, goals=500, robots=robots, humans=0, seed=0)
    return MapPlacement(robots=robots, humans=0, seed=0)


def _p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))]


class _CpuTimed:
    """A planner whose `step_cells` also records the process's CPU seconds it took (`cpu`, one per call)."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.cpu: list[float] = []

    @property
    def last(self) -> Any:
        return self.planner.last

    def step_cells(self, *args: Any) -> Any:
        c0 = time.process_time()
        out = self.planner.step_cells(*args)
        self.cpu.append(time.process_time() - c0)
        return out


def run_case(map_path: str, name: str, planner: str, robots: int, ticks: int, policy_path: str | None = None
             ) -> dict[str, Any]:
    """One case in this process (module docstring); the row of the CSV."""
    import resource

    from warehouse.distances import DistanceCache
    from warehouse.fleet import FleetSim
    from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, world_tick
    from warehouse.movingai import load_map_layout

    t0 = time.perf_counter()
    policy = None
    if policy_path is not None:
        from warehouse.policy import load_policy

        policy = load_policy(policy_path)
        layout = policy.layout
    else:
        layout = load_map_layout(map_path, placement(name, robots))
    sim = FleetSim.new(layout, policy, robots, 0, seed=0, planner=planner)
    world = TaskWorld(sim, TaskQueue(stream=TaskStream(layout, 0)))
    setup = time.perf_counter() - t0
    tick_ms, plan_ms, cpu_ms = [], [], []
    timed = _CpuTimed(sim.planner_object)
    for _ in range(ticks):
        w0, c0 = time.perf_counter(), time.process_time()
        plan = world_tick(world, timed)  # type: ignore[arg-type]
        tick_ms.append(1000.0 * (time.perf_counter() - w0))
        cpu_ms.append(1000.0 * (time.process_time() - c0))
        plan_ms.append(1000.0 * plan)
    rest = slice(1, None) if ticks > 1 else slice(0, None)
    deliveries = sum(r.deliveries for r in sim.robots)
    stats = DistanceCache.for_layout(layout).stats()
    return {
        "map": name, "planner": planner, "robots": robots, "ticks": ticks, "setup_s": round(setup, 2),
        "first_tick_ms": round(tick_ms[0], 1),
        "tick_ms_median": round(statistics.median(tick_ms[rest]), 2), "tick_ms_p95": round(_p95(tick_ms[rest]), 2),
        "plan_ms_median": round(statistics.median(plan_ms[rest]), 2),
        "plan_cpu_ms_median": round(1000.0 * statistics.median(timed.cpu[rest]), 2),
        "world_ms_median": round(statistics.median([a - b for a, b in zip(tick_ms[rest], plan_ms[rest],
                                                                            strict=True)]), 2),
        "cpu_ms_median": round(statistics.median(cpu_ms[rest]), 2),
        "deliveries": deliveries, "deliveries_per_tick": round(deliveries / ticks, 3),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "cache_hit_rate": round(float(stats["hit_rate"]), 4), "bfs_searches": int(stats["misses"]),
        "bfs_ms_per_goal": round(float(stats["bfs_ms_per_goal"]), 3), "cache_mib": round(float(stats["mib"]), 1),
    }


def parse_cases(text: str) -> list[tuple[str, int]]:
    """``map:N,N;map:N`` as (map, robots) pairs; ValueError naming the part at fault."""
    out = []
    for part in filter(None, (p.strip() for p in text.split(";"))):
        name, _, counts = part.partition(":")
        if name not in MAPS:
            raise ValueError(f"--cases: unknown map {name!r} in {part!r} (known: {', '.join(MAPS)})")
        for c in counts.split(","):
            if not c.strip().isdigit() or int(c) < 1:
                raise ValueError(f"--cases: {c.strip()!r} in {part!r} is not a robot count >= 1")
            out.append((name, int(c)))
    if not out:
        raise ValueError("--cases: no case given (form: movingai:10,100;lorr:2500)")
    return out


def parse_caps(text: str) -> dict[str, int]:
    """``planner=N,...``: the most robots each planner runs with."""
    caps = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        planner, _, n = part.partition("=")
        if not n.isdigit():
            raise ValueError(f"--caps: {part!r} is not PLANNER=ROBOTS")
        caps[planner] = int(n)
    return caps


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """The planner's ms (median tick) and deliveries per tick against robots, log-log, one line per map and planner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for key in dict.fromkeys((r["map"], r["planner"]) for r in rows):
        group = sorted((r for r in rows if (r["map"], r["planner"]) == key), key=lambda r: int(r["robots"]))
        xs = [int(r["robots"]) for r in group]
        label = f"{key[1]} ({key[0]})"
        a.plot(xs, [max(float(r["plan_ms_median"]), 1e-2) for r in group], marker="o", label=label)
        b.plot(xs, [max(float(r["deliveries_per_tick"]), 1e-3) for r in group], marker="o", label=label)
    a.axhline(1000, color="grey", linestyle=":", linewidth=1)
    for ax, title in ((a, "planner ms per tick (median)"), (b, "deliveries per tick")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("robots")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _short(commit: str | None) -> str:
    """A commit as the docs' manifests give it: 7 hex digits, ``-dirty`` kept."""
    if not commit:
        return "unknown"
    head, dirty, _ = commit.partition("-dirty")
    return head[:7] + dirty


def _added(out: Path, rows: list[dict[str, Any]], manifest: dict[str, Any]
           ) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """``--add``: the rows of ``out/scale.csv`` not measured again, then `rows`; the manifests joined (commands,
    commits and loads in run order, the latest date, the wall seconds summed)."""
    import csv

    path = out / "scale.csv"
    if not path.exists():
        return rows, manifest
    with open(path, newline="", encoding="utf-8") as fh:
        old = list(csv.DictReader(fh))
    fresh = {(r["map"], r["planner"], str(r["robots"])) for r in rows}
    kept: list[dict[str, Any]] = [r for r in old if (r["map"], r["planner"], r["robots"]) not in fresh]
    before = json.loads((out / "manifest.json").read_text()) if (out / "manifest.json").exists() else {}
    if before:
        commits = list(dict.fromkeys([*str(before["commit"]).split("; "), str(manifest["commit"])]))
        manifest = {**manifest, "command": f"{before['command']}; {manifest['command']}", "commit": "; ".join(commits),
                    "load": f"{before['load']}; {manifest['load']}",
                    "wall_seconds": int(before.get("wall_seconds", 0)) + int(manifest["wall_seconds"])}
    return [*kept, *rows], manifest


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=DEFAULT_CASES, help=f"map:robots,... cases (default: {DEFAULT_CASES})")
    ap.add_argument("--planners", default=DEFAULT_PLANNERS, help=f"planners (default: {DEFAULT_PLANNERS})")
    ap.add_argument("--caps", default=DEFAULT_CAPS, help=f"the most robots a planner runs with (default: {DEFAULT_CAPS})")
    ap.add_argument("--ticks", type=int, default=100, help="ticks per MovingAI case (default: 100)")
    ap.add_argument("--ticks-lorr", type=int, default=20, help="ticks per LoRR case (default: 20)")
    ap.add_argument("--maps", default=str(MAPS_DIR), help=f"folder of the maps (default: {MAPS_DIR})")
    ap.add_argument("--out", default="docs/results/scaling", help="folder for scale.csv, manifest.json and "
                    "scale.png; '' writes nothing (default: docs/results/scaling)")
    ap.add_argument("--add", action="store_true", help="add the rows to the scale.csv already in --out, replacing "
                    "those of the same map, planner and robots (default: off, a new table)")
    ap.add_argument("--policy", help="MAP=FILE: the policy the qtable planner runs on that map (required with "
                    "qtable; the cases of other maps skip qtable; default: none)")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # map:planner:robots:ticks, run here, print the JSON row
    args = ap.parse_args(argv)
    policy_map, _, policy_file = (args.policy or "").partition("=")
    if args.policy and (policy_map not in MAPS or not policy_file):
        ap.error(f"--policy: expected MAP=FILE with MAP one of {', '.join(MAPS)}, got {args.policy!r}")
    if args.policy and not Path(policy_file).is_file():
        ap.error(f"--policy: {policy_file} does not exist")
    if args.one:
        name, planner, robots, ticks = args.one.split(":")
        print(json.dumps(run_case(str(Path(args.maps) / MAPS[name]), name, planner, int(robots), int(ticks),
                                  policy_file if planner == "qtable" else None)))
        return 0
    try:
        cases = parse_cases(args.cases)
        caps = parse_caps(args.caps)
    except ValueError as exc:
        ap.error(str(exc))
    for name in dict.fromkeys(n for n, _ in cases):
        if not (Path(args.maps) / MAPS[name]).exists():
            ap.error(f"--maps: {Path(args.maps) / MAPS[name]} does not exist")
    session = Session(argv, module="benchmarks.scale")
    commit = _short(git_commit())  # before this run writes its own files into the checkout
    rows: list[dict[str, Any]] = []
    env = dict(os.environ)
    for planner in filter(None, (p.strip() for p in args.planners.split(","))):
        for name, robots in cases:
            if robots > caps.get(planner, 1 << 62) or (planner == "qtable" and name != policy_map):
                continue
            ticks = args.ticks if name == "movingai" else args.ticks_lorr
            cmd = [sys.executable, "-m", "benchmarks.scale", "--maps", args.maps, "--one",
                   f"{name}:{planner}:{robots}:{ticks}", *(["--policy", args.policy] if args.policy else [])]
            done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=False)
            if done.returncode != 0:
                print(done.stderr, file=sys.stderr)
                raise SystemExit(f"case {name}:{planner}:{robots} failed (exit {done.returncode})")
            row = json.loads(done.stdout.strip().splitlines()[-1])
            row["load"] = round(load_average()[0], 2)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print_table(rows, [*COLUMNS[:3], "first_tick_ms", "tick_ms_median", "plan_ms_median", "world_ms_median",
                       "deliveries_per_tick", "peak_rss_mib"])
    if args.out:
        out = ROOT / args.out if not Path(args.out).is_absolute() else Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        start, end = session.load_start[0], load_average()[0]
        manifest = {"command": session.command, "commit": commit, "date": session.started.date().isoformat(),
                    "load": f"{start:.2f}-{end:.2f}", "wall_seconds": round(time.time() - session.started.timestamp())}
        if args.add:
            rows, manifest = _added(out, rows, manifest)
        session.write_csv(out / "scale.csv", rows, [*COLUMNS, "load"])
        (out / "scale.manifest.json").unlink(missing_ok=True)  # the report's manifest.json below says it all
        (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
        plot(rows, out / "scale.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
