"""Plain PIBT (shortest-distance preferences) in lifelong operation on the default and the hard layouts.

    .venv/bin/python benchmarks/pibt_lifelong.py [--layouts default,pockets_21,...] [--ticks 1000]
        [--seeds 3] [--robots N] [--out out/pibt_lifelong]

Every robot starts on its start cell and repeats its task: to its desk, to a
goal drawn uniformly (seeded), back to its desk, and so on. Humans walk the
seeded random walk of `warehouse.sim.move_humans` after the robots each
tick; PIBT treats their cells as blocked for the tick. The runs go through
the one world loop (`warehouse.lifelong.run_goals`, planner ``pibt``). Per layout and seed it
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
from pathlib import Path

import numpy as np

from benchmarks.harness import read_layout
from warehouse.layout import Layout
from warehouse.lifelong import run_goals

DEFAULT_LAYOUTS = ("default", "pockets_21", "aisles_31", "cross_41", "big_64", "movingai_warehouse")


class DeskGoalCycle:
    """Each robot's goals: its home desk, then a goal drawn uniformly from `rng`, then its desk, and so on."""

    def __init__(self, layout: Layout, n: int, rng: np.random.Generator) -> None:
        desks = [layout.index(d) for d in layout.desks]
        self.goals = [layout.index(g) for g in layout.goals]
        self.home = [desks[i % len(desks)] for i in range(n)]
        self.rng = rng
        self.started = [False] * n
        self.to_goal = [False] * n  # False: heading to the desk, True: heading to a goal
        self.delivered = [0] * n

    def __call__(self, robot: int, cell: int) -> int:
        if not self.started[robot]:
            self.started[robot] = True
            return self.home[robot]
        self.to_goal[robot] = not self.to_goal[robot]
        if self.to_goal[robot]:
            return self.goals[int(self.rng.integers(len(self.goals)))]
        self.delivered[robot] += 1
        return self.home[robot]


def run(layout: Layout, seed: int, ticks: int, robots: int | None) -> dict[str, float]:
    """One run through the world loop (`warehouse.lifelong.run_goals`): plain PIBT, ties at random, one
    generator for the ties, the goal draws and the humans' walk."""
    rng = np.random.default_rng([2, seed])
    n = robots if robots is not None else len(layout.robot_starts)
    starts = [layout.index(c) for c in layout.robot_starts[:n]]
    if len(starts) < n:
        raise SystemExit(f"--robots: {layout.name} has only {len(layout.robot_starts)} robot start cells")
    humans = [layout.index(h) for h in layout.human_starts]
    cycle = DeskGoalCycle(layout, n, rng)
    res = run_goals(layout, starts, cycle, ticks, rng=rng, humans=humans, human_rng=rng)
    return {
        "robots": n, "deliveries_per_100": 100 * sum(cycle.delivered) / ticks,
        "robots_never_delivered": sum(1 for d in cycle.delivered if d == 0),
        "longest_without_arrival": max(res.max_wait), "plan_ms_per_tick": 1000 * res.plan_seconds / ticks,
        "conflicts": res.conflicts,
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
