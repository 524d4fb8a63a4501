"""Lifelong throughput of the planners that need no policy, through the one world loop.

    .venv/bin/python -m warehouse.planners --layout FILE_OR_NAME [--ticks 1000] [--seeds 5]

Each planner runs `warehouse.lifelong.run_lifelong` (the served fleet's rules,
the layout's robots and humans) for every seed; the mean deliveries per 100
ticks decide `warehouse.planners.DEFAULT`.
"""

from __future__ import annotations

import argparse
import statistics

from warehouse.layout import resolve_layout
from warehouse.lifelong import run_lifelong
from warehouse.planners.registry import PLANNERS


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--layout", required=True, help="layout file or built-in name")
    ap.add_argument("--ticks", type=int, default=1000, help="ticks per run")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0 to N-1")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.seeds < 1:
        ap.error("--ticks and --seeds: must be at least 1")
    layout = resolve_layout(args.layout)
    for name, spec in PLANNERS.items():
        if spec.needs_policy:
            continue
        runs = [run_lifelong(layout, None, name, ticks=args.ticks, seed=s).deliveries_per_100 for s in range(args.seeds)]
        print(f"{layout.name} {name}: {statistics.fmean(runs):.2f} deliveries per 100 ticks "
              f"(per seed {', '.join(f'{r:.2f}' for r in runs)})", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
