"""The trade-off of the priorities (thesis 3.1 in the warehouse): throughput against route figures.

For every layout, priority set and seed: with a planner that needs a policy (``qtable``, the default, PIBT
on the Q-values; ``qtable-greedy``) train the tuned configuration (`warehouse train` defaults, the map's
schedule) with the set's weights and serve the policy; with one that needs none (``pibt``, ``gpibt``,
``baseline``) give the planner the set as its route costs (`warehouse.planners.route_costs`). Run the
fleet for `--ticks` ticks of lifelong deliveries in the one world loop (`warehouse.lifelong.run_world` on a
`TaskWorld`) and measure with `warehouse.path_metrics.PathMetrics` every tick:
deliveries per 100 ticks, path length and turns per delivery, mean and minimum distance to the nearest
human, robot-ticks within MinDist of a human, mean distance to the ten closest obstacles.

The sets: ``none`` (the rewards of eqs. 3.20-3.22), ``length``, ``length+energy``, ``length+safety``,
``all three``, ``length+clearance`` (``length+safety`` with the humans' reach `REACH` for routing,
`Priorities.human_reach`), ``length+detour`` (``length`` with the time budget `DETOUR` for keeping away from
people, `Priorities.human_detour`, and its price per tick `warehouse.planners.detour.DETOUR_PRICE`, which
``--detour-price`` overrides), ``safety K`` for the rising K_s of the trade-off curve (``length`` and K_s = K),
``clearance R`` for the reaches tried and ``detour B`` for the budgets tried. The weights (`WEIGHTS`) and the
reach were chosen on the tuning layouts `TUNING` (``--tune`` runs the study there), the budget and its price on
`DETOUR_TUNING`, never on the reported ones. Writes ``priority_tradeoff.csv`` (one row per layout, set and seed),
``manifest.json`` and ``tradeoff.png`` (deliveries per 100 ticks against mean distance to the nearest
human as K_s rises, one line per layout) to ``--out``.

Run: ``python -m experiments.priority_tradeoff --out docs/results/priority_tradeoff``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from warehouse.route import Priorities

REPORTED = ("default", "pockets_21", "aisles_31", "movingai_warehouse")
"""The layouts reported: the default, two hard layouts and the MovingAI map (as a built-in layout)."""
TUNING = ("tune_ring_17", "tune_comb_25")
"""The layouts the weights were chosen on (`--tune`)."""
MIN_DIST = 3.0
OBSTACLES = 10
HUMAN_WEIGHT = 10.0
"""W, chosen on `TUNING` with K_s (what matters is K_s x W: a person's cost near a robot)."""
WEIGHTS = {"length": 0.5, "energy": 0.5, "safety": 0.5}
"""K_d, K_t and K_s of the sets: K_t and K_s (with W) chosen on `TUNING` with planner ``pibt`` (3 seeds each:
K_t 0.5 of 0.5 and 0.9, K_s x W 5 of 5, 10 and 15, the most near-human ticks saved with no throughput lost);
K_d set, not tuned."""
REACH = 4.0
"""The humans' reach of the ``length+clearance`` set (`Priorities.human_reach`, cells), with K_s of `WEIGHTS`:
chosen on `TUNING` with planner ``pibt`` among `REACH_TUNING` (sets ``clearance R``, 3 seeds each): the most of the
safety goal's three parts met there (on tune_ring_17 all three; larger reaches cost throughput or distance)."""
REACH_TUNING = (4.0, 5.0, 6.0, 8.0)
"""The reaches tried on `TUNING`."""
DETOUR = 1.25
"""The time budget of the ``length+detour`` set (`Priorities.human_detour`): with its price
(`warehouse.planners.detour.DETOUR_PRICE`) chosen on `DETOUR_TUNING` with planner ``pibt`` (10 seeds each; sets
``detour B`` with ``--detour-price``): the largest mean distance to people with the mean throughput kept."""
DETOUR_TUNING = (*TUNING, "rooms_33", "narrow_35", "ring_31", "lshape_45")
"""The layouts the budget and its price were chosen on: `TUNING` and four more the study does not report."""
DETOUR_BUDGETS = (1.1, 1.25, 1.5)
"""The budgets tried on `DETOUR_TUNING` (sets ``detour B``)."""
SAFETY_CURVE = (0.25, 0.5, 1.0, 2.0)
"""K_s of the trade-off curve (with ``length``); 0 is the ``length`` set itself."""
TRAINED = ("qtable", "qtable-greedy")
"""Planners that run on a policy trained with the set's priorities."""
UNTRAINED = ("pibt", "gpibt", "baseline")
"""Planners that need no policy: the set's priorities are their route costs."""
COLUMNS = ("layout", "set", "k_d", "k_s", "k_t", "reach", "detour", "detour_price", "seed", "robots", "humans", "ticks", "planner", "deliveries",
           "deliveries_per_100", "path_length_mean", "turns_per_delivery", "human_distance_mean",
           "human_distance_min", "ticks_near_humans", "obstacle_distance_mean", "train_seconds")


def priority_sets(weights: dict[str, float] = WEIGHTS, curve: tuple[float, ...] = SAFETY_CURVE) -> dict[str, Priorities | None]:
    """The sets of the study by name (None: no priorities)."""
    kd, kt, ks = weights["length"], weights["energy"], weights["safety"]

    def make(length: float, safety: float, energy: float, reach: float | None = None,
             detour: float | None = None) -> Priorities:
        return Priorities(length, safety, energy, MIN_DIST, OBSTACLES, HUMAN_WEIGHT, reach, detour)

    sets: dict[str, Priorities | None] = {
        "none": None, "length": make(kd, 0.0, 0.0), "length+energy": make(kd, 0.0, kt),
        "length+safety": make(kd, ks, 0.0), "all three": make(kd, ks, kt),
        "length+clearance": make(kd, ks, 0.0, REACH), "length+detour": make(kd, 0.0, 0.0, detour=DETOUR),
    }
    for k in curve:
        if k != ks:
            sets[f"safety {k:g}"] = make(kd, k, 0.0)
    for r in REACH_TUNING:
        sets[f"clearance {r:g}"] = make(kd, ks, 0.0, r)
    for b in DETOUR_BUDGETS:
        sets[f"detour {b:g}"] = make(kd, 0.0, 0.0, detour=b)
    return sets


def measure(layout: Any, policy: Any, planner: str, ticks: int, seed: int,
            priorities: Priorities | None = None, references: dict[str, list[int]] | None = None,
            observe: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """`ticks` ticks of lifelong deliveries of `policy`'s fleet (the layout's robots and humans; no policy for
    the planners that need none, which then take `priorities` themselves), measured. `references`: named sets
    of cells (flat indices) whose mean distance to the nearest human over the same ticks is reported too, as
    ``NAME_human_distance_mean``. `observe(sim)` is called with the fleet whenever it is measured (before the
    first tick and after every tick)."""
    from warehouse.fleet import FleetSim
    from warehouse.lifelong import TaskQueue, TaskStream, TaskWorld, run_world
    from warehouse.path_metrics import PathMetrics

    robots, humans = len(layout.robot_starts), len(layout.human_starts)
    options: dict[str, Any] = {} if priorities is None or policy is not None else {"priorities": priorities}
    sim = FleetSim.new(layout, policy, robots, humans, seed=seed, planner=planner, **options)
    metrics = PathMetrics.for_layout(layout, robots, min_dist=MIN_DIST, obstacles=OBSTACLES)
    refs = {name: (cells, PathMetrics.for_layout(layout, len(cells), min_dist=MIN_DIST, obstacles=OBSTACLES))
            for name, cells in (references or {}).items()}
    done = [0]

    def feed(delivered: int = 0) -> None:
        metrics.update([r.cell for r in sim.robots], sim.humans, deliveries=delivered)
        for cells, ref in refs.values():
            ref.update(cells, sim.humans)
        if observe is not None:
            observe(sim)

    feed()

    def on_tick(_t: int) -> None:
        total = sum(r.deliveries for r in sim.robots)
        feed(total - done[0])
        done[0] = total

    run_world(TaskWorld(sim, TaskQueue(stream=TaskStream(layout, seed))), sim.planner_object, ticks, on_tick=on_tick)
    out = {"robots": robots, "humans": humans, "deliveries": done[0], "deliveries_per_100": 100.0 * done[0] / ticks}
    out.update(metrics.summary())
    for name, (_cells, ref) in refs.items():
        out[f"{name}_human_distance_mean"] = ref.summary()["human_distance_mean"]
    return out


def run_one(layout_name: str, label: str, priorities: Priorities | None, seed: int, ticks: int,
            planner: str) -> dict[str, Any]:
    from curricula.train import train_policy
    from warehouse.layout import resolve_layout
    from warehouse.planners import detour

    layout = resolve_layout(layout_name)
    start = time.perf_counter()
    policy = None
    if planner in TRAINED:
        policy, _ = train_policy(layout, "tl-cl", seed=seed, priorities=priorities)
    seconds = time.perf_counter() - start
    row: dict[str, Any] = {
        "layout": layout_name, "set": label, "k_d": priorities.length if priorities else 0.0,
        "k_s": priorities.safety if priorities else 0.0, "k_t": priorities.energy if priorities else 0.0,
        "reach": priorities.reach if priorities else MIN_DIST,
        "detour": priorities.human_detour if priorities and priorities.human_detour is not None else "",
        "detour_price": detour.DETOUR_PRICE if priorities and priorities.human_detour is not None else "",
        "seed": seed, "ticks": ticks, "planner": planner,
        "train_seconds": round(seconds, 2),
    }
    row.update(measure(layout, policy, planner, ticks, seed, priorities))
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    """Deliveries per 100 ticks against mean distance to the nearest human as K_s rises, per layout."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for name in dict.fromkeys(r["layout"] for r in rows):
        curve: dict[float, list[dict[str, Any]]] = {}
        for r in rows:
            if r["layout"] == name and r["set"] in ("length", "length+safety") or (
                    r["layout"] == name and str(r["set"]).startswith("safety ")):
                curve.setdefault(float(r["k_s"]), []).append(r)
        points = []
        for ks in sorted(curve):
            group = [r for r in curve[ks] if r["human_distance_mean"] not in (None, "")]
            if not group:
                continue
            x = sum(float(r["human_distance_mean"]) for r in group) / len(group)
            y = sum(float(r["deliveries_per_100"]) for r in group) / len(group)
            points.append((ks, x, y))
        if not points:
            continue
        line = ax.plot([p[1] for p in points], [p[2] for p in points], marker="o", label=name)[0]
        for ks, x, y in points:
            ax.annotate(f"{ks:g}", (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                        color=line.get_color())
    ax.set_xlabel("mean distance to the nearest human (cells)")
    ax.set_ylabel("deliveries per 100 ticks")
    ax.set_title("Safety weight K_s (labels) against throughput")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_seeds_for(parser: argparse.ArgumentParser, text: str) -> dict[str, int]:
    """``--seeds-for LAYOUT=N,...`` as a dict (a usage error naming the item that is not ``LAYOUT=N``, N >= 1)."""
    seeds_for: dict[str, int] = {}
    for item in (x for x in text.split(",") if x):
        key, _, value = item.partition("=")
        if not value.isdigit() or int(value) < 1:
            parser.error(f"--seeds-for: {item!r} is not LAYOUT=N with N >= 1")
        seeds_for[key] = int(value)
    return seeds_for


def fleet_study_options(parser: argparse.ArgumentParser, out: str) -> None:
    """The options of the studies that rerun the trade-off study's fleets without a policy (`human_reference`,
    `human_distance_bound`): ``--out`` (default `out`), ``--layouts``, ``--planners``, ``--seeds``,
    ``--seeds-for`` and ``--ticks``."""
    parser.add_argument("--out", default=out, help="output folder (default: %(default)s)")
    parser.add_argument("--layouts", default=",".join(REPORTED), help="layouts (default: %(default)s)")
    parser.add_argument("--planners", default="pibt,gpibt",
                        help="planners that need no policy, comma-separated (default: %(default)s)")
    parser.add_argument("--seeds", type=int, default=5, help="seeds per layout (default: %(default)s)")
    parser.add_argument("--seeds-for", default="movingai_warehouse=3",
                        help="per-layout seed counts overriding --seeds, as LAYOUT=N,... (default: %(default)s)")
    parser.add_argument("--ticks", type=int, default=1000, help="lifelong ticks per run (default: %(default)s)")


def fleet_study_setup(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[list[str], dict[str, int], Path]:
    """The options of `fleet_study_options` checked (usage errors naming a planner that needs a policy, a bad
    ``--seeds-for`` item or ``--ticks`` below 1): the planners, the per-layout seed counts and the output folder
    (created)."""
    planners = [x for x in args.planners.split(",") if x]
    for p in planners:
        if p not in (*UNTRAINED, "wppl"):
            parser.error(f"--planners: {p!r} is not a planner that runs without a policy")
    if args.ticks < 1:
        parser.error("--ticks: must be at least 1")
    seeds_for = parse_seeds_for(parser, args.seeds_for)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return planners, seeds_for, out


def write_study(out: Path, name: str, columns: tuple[str, ...], rows: list[dict[str, Any]], command: str,
                started: float, **extra: Any) -> None:
    """``NAME.csv`` (`rows` under `columns`) and ``manifest.json`` (`command`, the commit, date, load, CPUs, wall
    seconds since `started`, and `extra`) in `out`."""
    with open(out / f"{name}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    manifest = {"command": command, "commit": commit, "date": time.strftime("%Y-%m-%d"),
                "load": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
                "wall_seconds": round(time.time() - started, 1), **extra}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/results/priority_tradeoff", help="output folder (default: %(default)s)")
    parser.add_argument("--layouts", default=",".join(REPORTED), help="layouts (default: %(default)s)")
    parser.add_argument("--tune", action="store_true", help="run on the tuning layouts instead (default: the reported ones)")
    parser.add_argument("--seeds", type=int, default=2, help="training seeds per layout and set (default: %(default)s)")
    parser.add_argument("--ticks", type=int, default=1000, help="lifelong ticks measured per run (default: %(default)s)")
    parser.add_argument("--planner", default="qtable", choices=(*TRAINED, *UNTRAINED),
                        help="the served planner that runs the fleet: the qtable ones on a policy trained with the "
                        "set's priorities, the others untrained with the set's priorities as route costs "
                        "(default: %(default)s)")
    parser.add_argument("--seeds-for", default="",
                        help="per-layout seed counts overriding --seeds, as LAYOUT=N,... (default: none)")
    parser.add_argument("--sets", default="", help="comma-separated set names (default: every set)")
    parser.add_argument("--detour-price", type=float, default=None,
                        help="the detour sets' price per tick, in units of the floor's mean distance to the nearest "
                        "person, for tuning it (default: warehouse.planners.detour.DETOUR_PRICE)")
    args = parser.parse_args(argv)
    from warehouse.planners import detour

    if args.detour_price is not None and (not math.isfinite(args.detour_price) or args.detour_price < 0):
        parser.error(f"--detour-price: must be a finite number >= 0, got {args.detour_price}")
    price = detour.DETOUR_PRICE
    try:
        if args.detour_price is not None:
            detour.DETOUR_PRICE = args.detour_price  # read by every planner built in this run
        return _study(parser, args)
    finally:
        detour.DETOUR_PRICE = price


def _study(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from warehouse.planners import detour

    layouts = list(TUNING) if args.tune else [x for x in args.layouts.split(",") if x]
    sets = priority_sets()
    chosen = [s for s in args.sets.split(",") if s] or list(sets)
    unknown = [s for s in chosen if s not in sets]
    if unknown:
        parser.error(f"--sets: unknown set {unknown[0]!r} (sets: {', '.join(sets)})")
    seeds_for = parse_seeds_for(parser, args.seeds_for)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    started = time.time()
    for name in layouts:
        for label in chosen:
            for seed in range(seeds_for.get(name, args.seeds)):
                row = run_one(name, label, sets[label], seed, args.ticks, args.planner)
                rows.append(row)
                print(f"{name:20} {label:14} seed {seed}: {row['deliveries_per_100']:6.2f} per 100 ticks, path "
                      f"{row['path_length_mean']}, turns {row['turns_per_delivery']}, human distance "
                      f"{row['human_distance_mean']} (min {row['human_distance_min']}), near {row['ticks_near_humans']}",
                      flush=True)
    plot(rows, out / "tradeoff.png")
    command = (f"python -m experiments.priority_tradeoff --out {args.out} --layouts {','.join(layouts)} "
               f"--seeds {args.seeds} --ticks {args.ticks} --planner {args.planner}"
               + (f" --seeds-for {args.seeds_for}" if args.seeds_for else "")
               + (f" --sets {','.join(chosen)}" if args.sets else "")
               + (f" --detour-price {args.detour_price:g}" if args.detour_price is not None else ""))
    write_study(out, "priority_tradeoff", COLUMNS, rows, command, started, weights_chosen_on=list(TUNING),
                weights=WEIGHTS, min_dist=MIN_DIST, obstacles=OBSTACLES, human_weight=HUMAN_WEIGHT,
                safety_curve=list(SAFETY_CURVE), reach=REACH, reach_tuning=list(REACH_TUNING), detour=DETOUR,
                detour_price=detour.DETOUR_PRICE, detour_tuning=list(DETOUR_TUNING),
                detour_budgets=list(DETOUR_BUDGETS))
    print(f"wrote {out / 'priority_tradeoff.csv'} ({len(rows)} rows) and {out / 'tradeoff.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
