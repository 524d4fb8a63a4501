"""How far from people a route can take a robot: the fleet's distance to the nearest human beside the floor's.

The trade-off study (`experiments.priority_tradeoff`) measures the mean distance from each robot to its
nearest human over the robot-ticks. This study runs the same fleets (the same layouts, sets, planners, seeds
and ticks, `priority_tradeoff.measure`) and measures, over the same ticks and the same people, the mean
distance to the nearest human from two fixed sets of cells:

* every free cell of the layout (where a robot would be if it stood anywhere at random), and
* the desks and goals (where every delivery has to go).

A robot spends its time between the desks and the goals, so these two say how much room routes have: a
fleet already as far from people as the desks and goals are can gain distance only by detours. Writes
``reference.csv`` (one row per layout, planner, set and seed) and ``manifest.json`` to ``--out``.

Run: ``python -m experiments.human_reference --out docs/results/priority_tradeoff/reference``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from experiments.priority_tradeoff import (
    fleet_study_options,
    fleet_study_setup,
    measure,
    priority_sets,
    write_study,
)

COLUMNS = ("layout", "planner", "set", "seed", "ticks", "deliveries_per_100", "human_distance_mean",
           "free_human_distance_mean", "endpoints_human_distance_mean")


def run_one(layout_name: str, planner: str, label: str, seed: int, ticks: int) -> dict[str, Any]:
    from warehouse.layout import resolve_layout

    layout = resolve_layout(layout_name)
    free = [int(i) for i in range(layout.n_cells) if not layout.shelf_mask[i]]
    ends = [layout.index(c) for c in (*layout.desks, *layout.goals)]
    got = measure(layout, None, planner, ticks, seed, priority_sets()[label], {"free": free, "endpoints": ends})
    row = {"layout": layout_name, "planner": planner, "set": label, "seed": seed, "ticks": ticks}
    row.update({k: got[k] for k in COLUMNS if k in got})
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    fleet_study_options(parser, "docs/results/priority_tradeoff/reference")
    parser.add_argument("--sets", default="length,length+safety,length+clearance",
                        help="priority sets of the trade-off study (default: %(default)s)")
    args = parser.parse_args(argv)
    sets = priority_sets()
    labels = [x for x in args.sets.split(",") if x]
    for label in labels:
        if label not in sets:
            parser.error(f"--sets: unknown set {label!r} (sets: {', '.join(sets)})")
    planners, seeds_for, out = fleet_study_setup(parser, args)
    started = time.time()
    rows = []
    for name in (x for x in args.layouts.split(",") if x):
        for planner in planners:
            for label in labels:
                for seed in range(seeds_for.get(name, args.seeds)):
                    row = run_one(name, planner, label, seed, args.ticks)
                    rows.append(row)
                    print(f"{name:20} {planner:6} {label:17} seed {seed}: robots {row['human_distance_mean']}, "
                          f"free cells {row['free_human_distance_mean']}, desks and goals "
                          f"{row['endpoints_human_distance_mean']}", flush=True)
    command = (f"python -m experiments.human_reference --out {args.out} --layouts {args.layouts} --planners "
               f"{args.planners} --sets {args.sets} --seeds {args.seeds} --seeds-for {args.seeds_for} "
               f"--ticks {args.ticks}")
    write_study(out, "reference", COLUMNS, rows, command, started)
    print(f"wrote {out / 'reference.csv'} ({len(rows)} rows)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
