"""Plain PIBT (shortest-distance preferences) in lifelong operation on the default and the hard layouts.

    .venv/bin/python benchmarks/pibt_lifelong.py [--layouts default,pockets_21,...] [--ticks 1000]
        [--seeds 3] [--robots N] [--out out/pibt_lifelong]

Every robot starts on its start cell and repeats its task: to its desk, to a
goal drawn uniformly (seeded), back to its desk, and so on. Humans walk the
seeded random walk of `warehouse.sim.move_humans` after the robots each
tick; PIBT treats their cells as blocked for the tick. Per layout and seed it
prints deliveries (goal reached) per 100 ticks, robots that never delivered,
the longest a robot went without reaching a destination, the planning time
per tick, and a count of vertex / swap / human conflicts (0 by construction;
counted, not assumed). Writes ``pibt_lifelong.csv`` to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.harness import read_layout
from warehouse.layout import Layout
from warehouse.pibt import PibtGrid, Priorities, distance_preferences, pibt_step
from warehouse.sim import move_humans, neighbour_array

DEFAULT_LAYOUTS = ("default", "pockets_21", "aisles_31", "cross_41", "big_64", "movingai_warehouse")


def conflicts(before: list[int], after: list[int], humans: set[int]) -> int:
    n = len(set(after)) != len(after)
    back = {c: i for i, c in enumerate(before)}
    for i, (a, b) in enumerate(zip(before, after, strict=True)):
        j = back.get(b)
        if j is not None and j != i and after[j] == a:
            n += 1
        if b != a and b in humans:
            n += 1
    return int(n)


def run(layout: Layout, seed: int, ticks: int, robots: int | None) -> dict[str, float]:
    grid = PibtGrid(layout)
    rng = np.random.default_rng([2, seed])
    n = robots if robots is not None else len(layout.robot_starts)
    starts = [layout.index(c) for c in layout.robot_starts[:n]]
    if len(starts) < n:
        raise SystemExit(f"--robots: {layout.name} has only {len(layout.robot_starts)} robot start cells")
    desks = [layout.index(d) for d in layout.desks]
    goals = [layout.index(g) for g in layout.goals]
    home = [desks[i % len(desks)] for i in range(n)]
    pos = list(starts)
    target = list(home)
    to_goal = [False] * n  # False: heading to the desk, True: heading to a goal
    humans = [layout.index(h) for h in layout.human_starts]
    desk_set = set(desks)
    forbidden = np.array([bool(b) or i in desk_set for i, b in enumerate(layout.shelf_mask)], dtype=np.bool_)
    nbrs = neighbour_array(layout)
    prio = Priorities(n)
    delivered = [0] * n
    since = [0] * n
    longest = [0] * n
    bad = 0
    plan_s = 0.0
    for _ in range(ticks):
        hset = set(humans)
        t0 = time.perf_counter()
        prefs = distance_preferences(grid, pos, target, rng)
        nxt = pibt_step(grid, pos, prefs, prio.values(), humans)
        plan_s += time.perf_counter() - t0
        bad += conflicts(pos, nxt, hset)
        pos = nxt
        arrived = [p == t for p, t in zip(pos, target, strict=True)]
        for i, hit in enumerate(arrived):
            since[i] += 1
            longest[i] = max(longest[i], since[i])
            if hit:
                since[i] = 0
                if to_goal[i]:
                    delivered[i] += 1
                    target[i] = home[i]
                else:
                    target[i] = goals[int(rng.integers(len(goals)))]
                to_goal[i] = not to_goal[i]
        prio.update(arrived)
        occ = [0] * layout.n_cells
        for c in pos:
            occ[c] += 1
        for h in humans:
            occ[h] += 1
        move_humans(humans, occ, forbidden, nbrs, rng, 0.5)
    return {
        "robots": n, "deliveries_per_100": 100 * sum(delivered) / ticks,
        "robots_never_delivered": sum(1 for d in delivered if d == 0),
        "longest_without_arrival": max(longest), "plan_ms_per_tick": 1000 * plan_s / ticks, "conflicts": bad,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layouts", default=",".join(DEFAULT_LAYOUTS), help="comma-separated layout names or files")
    ap.add_argument("--ticks", type=int, default=1000, help="ticks per run")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per layout (task and human draws)")
    ap.add_argument("--robots", type=int, help="robots (default: the layout's robot start cells)")
    ap.add_argument("--out", default="out/pibt_lifelong", help="folder for pibt_lifelong.csv")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.seeds < 1:
        sys.exit("--ticks and --seeds: must be at least 1")
    layouts = [(name.strip(), read_layout(name.strip())) for name in args.layouts.split(",") if name.strip()]
    rows = []
    for name, lay in layouts:
        per_seed = []
        for seed in range(args.seeds):
            r = run(lay, seed, args.ticks, args.robots)
            per_seed.append(r)
            rows.append({"layout": name, "seed": seed, **r})
        thr = [r["deliveries_per_100"] for r in per_seed]
        print(f"{name:20s} {per_seed[0]['robots']:3d} robots: deliveries/100 ticks {statistics.fmean(thr):6.2f} "
              f"(min {min(thr):.2f}, max {max(thr):.2f}), robots never delivering "
              f"{max(r['robots_never_delivered'] for r in per_seed)}, longest without arrival "
              f"{max(r['longest_without_arrival'] for r in per_seed)} ticks, planning "
              f"{statistics.fmean(r['plan_ms_per_tick'] for r in per_seed):.2f} ms/tick, "
              f"conflicts {sum(r['conflicts'] for r in per_seed)}", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "pibt_lifelong.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out / 'pibt_lifelong.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
