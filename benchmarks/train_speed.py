"""Training speed: Q-learning agent-steps per second and the wall time of one full tl-cl run.

    .venv/bin/python benchmarks/train_speed.py [--reps 3] [--strategy tl-cl]

Prints one line per repetition and the median; figures are recorded in the README.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

from curricula.train import train_policy
from warehouse.qlearning import FAITHFUL, QLearningConfig


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--strategy", default="tl-cl")
    args = ap.parse_args()
    print(f"python {platform.python_version()} on {platform.machine()}, strategy {args.strategy} (thesis schedule)")
    for name, hp in (("tuned", QLearningConfig()), ("faithful", FAITHFUL)):
        walls, rates = [], []
        for seed in range(args.reps):
            t0 = time.perf_counter()
            policy, res = train_policy(strategy=args.strategy, seed=seed, hp=hp)
            wall = time.perf_counter() - t0
            walls.append(wall)
            rates.append(res.agent_steps / res.wall_seconds)
            print(f"  {name:8s} seed {seed}: {wall:6.2f} s wall, {res.agent_steps:>9,} agent-steps, "
                  f"{rates[-1]:>9,.0f} agent-steps/s, Q-tables {policy.nbytes / 2**20:.1f} MiB")
        print(f"{name:8s} median: {statistics.median(walls):.2f} s per run, "
              f"{statistics.median(rates):,.0f} agent-steps/s")


if __name__ == "__main__":
    main()
