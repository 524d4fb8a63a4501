"""tl-cl with and without the lifelong stage: episodic greedy success and served lifelong throughput.

    .venv/bin/python benchmarks/lifelong_stage.py [--layouts default,pockets_21,aisles_31]
        [--seeds 3] [--lifelong-episodes 300] [--ticks 1000] [--episodes-eval 200]

For each layout and seed, train tl-cl as ``warehouse train --layout L --seed S`` does (tuned, the
map's schedule and step limit), once as it is and once with ``--lifelong-stage N``; then evaluate
each policy as ``warehouse evaluate`` does (fixed and random starts: robot-level success and
collisions) and as ``warehouse evaluate --lifelong TICKS --planner qtable`` does (deliveries per
100 ticks of the served fleet). The classical planners on the same tasks (``--planner pibt`` and
``baseline``, which need no policy) are printed once per layout and seed. One line per run, then
the means per layout and variant.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from hard_layouts import read_layout  # noqa: E402

from curricula.train import train_policy  # noqa: E402
from warehouse.evaluation import evaluate  # noqa: E402
from warehouse.lifelong import run_lifelong  # noqa: E402
from warehouse.qlearning import QLearningConfig  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--layouts", default="default,pockets_21,aisles_31")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--lifelong-episodes", type=int, default=300)
    ap.add_argument("--ticks", type=int, default=1000, help="served lifelong ticks per evaluation")
    ap.add_argument("--episodes-eval", type=int, default=200)
    args = ap.parse_args(argv)
    rows: dict[tuple[str, str], list[tuple[float, float, float, float, float]]] = {}
    for name in args.layouts.split(","):
        layout = read_layout(name)
        robots, humans = len(layout.robot_starts), len(layout.human_starts)
        for seed in range(args.seeds):
            classical = {p: run_lifelong(layout, None, p, robots=robots, humans=humans, ticks=args.ticks,
                                         seed=seed).deliveries_per_100 for p in ("pibt", "baseline")}
            print(f"{name} seed {seed}: pibt {classical['pibt']:.2f}, baseline (A*) {classical['baseline']:.2f} "
                  "deliveries per 100 ticks", flush=True)
            for variant, episodes in (("tl-cl", 0), (f"tl-cl + lifelong {args.lifelong_episodes}",
                                                     args.lifelong_episodes)):
                hp = replace(QLearningConfig(), lifelong_episodes=episodes)
                start = time.perf_counter()
                policy, _ = train_policy(layout, "tl-cl", seed=seed, hp=hp)
                trained = time.perf_counter() - start
                fixed = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="fixed")
                rand = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="random")
                served = run_lifelong(layout, policy, "qtable", robots=robots, humans=humans, ticks=args.ticks,
                                      seed=seed)
                row = (fixed.success_rate, rand.success_rate, fixed.collision_rate, rand.collision_rate,
                       served.deliveries_per_100)
                rows.setdefault((name, variant), []).append(row)
                print(f"  {variant}: trained {trained:.1f} s; success fixed {row[0]:.3f} / random {row[1]:.3f}, "
                      f"collisions {row[2]:.3f} / {row[3]:.3f}; served qtable {row[4]:.2f} per 100 ticks",
                      flush=True)
    print("\n| layout | variant | seeds | success fixed / random | collisions fixed / random | served qtable |")
    print("|---|---|---:|---:|---:|---:|")
    for (name, variant), runs in rows.items():
        m = [statistics.fmean(r[k] for r in runs) for k in range(5)]
        print(f"| {name} | {variant} | {len(runs)} | {m[0]:.3f} / {m[1]:.3f} | {m[2]:.3f} / {m[3]:.3f} | {m[4]:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
