"""The section-3.1 planner on the thesis's Maps 1-4 with the priority sets of thesis 4.1.1.

For every map and set: path length, mean distance to the ten closest obstacles, turns, planning
time, and the share of free cells the policy leads to the goal from; one policy-arrow picture per
map with both paths. Run: ``python -m experiments.route_priorities --out docs/results/route``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import time
from dataclasses import asdict
from pathlib import Path

from warehouse.route import Priorities, RouteConfig, builtin_maps, draw, load_map, plan_route

SETS = {
    "length+energy": Priorities(length=2, safety=0, energy=1.5, min_dist=3, obstacles=10),
    "all three": Priorities(length=2, safety=1, energy=2, min_dist=3, obstacles=10),
}
COLUMNS = ["map", "priorities", "k_d", "k_s", "k_t", "reached", "path_length", "obstacle_distance", "turns",
           "coverage", "seconds", "episodes", "seed"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/results/route", help="output folder (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=RouteConfig().episodes)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in builtin_maps():
        grid = load_map(name)
        goal = (grid.height - 1, grid.width - 1)
        results = []
        for label, priorities in SETS.items():
            res = plan_route(grid, goal, (0, 0), priorities, RouteConfig(episodes=args.episodes, seed=args.seed))
            results.append(res)
            rows.append({
                "map": name, "priorities": label, "k_d": priorities.length, "k_s": priorities.safety,
                "k_t": priorities.energy, "reached": res.reached, "path_length": round(res.path_length, 3),
                "obstacle_distance": round(res.obstacle_distance, 3), "turns": res.turns,
                "coverage": round(res.coverage, 4), "seconds": round(res.seconds, 3),
                "episodes": args.episodes, "seed": args.seed,
            })
            print(f"{name:5} {label:14} reached {res.reached!s:5} length {res.path_length:6.2f} "
                  f"obstacles {res.obstacle_distance:5.2f} turns {res.turns:2d} coverage {res.coverage:.3f} "
                  f"{res.seconds:.2f} s", flush=True)
        draw(results, str(out / f"{name}.png"), title=f"{name}: red length+energy, green all three")
    with open(out / "route_priorities.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    manifest = {
        "command": f"python -m experiments.route_priorities --out {args.out} --episodes {args.episodes} "
                   f"--seed {args.seed}",
        "commit": commit, "date": time.strftime("%Y-%m-%d"), "load": round(os.getloadavg()[0], 2),
        "sets": {k: asdict(v) for k, v in SETS.items()},
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    print(f"wrote {out / 'route_priorities.csv'} and {len(builtin_maps())} pictures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
