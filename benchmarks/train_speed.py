"""Training speed: Q-learning agent-steps per second and the wall time of one full tl-cl run.

    .venv/bin/python -m benchmarks.train_speed [--reps 3] [--strategy tl-cl] [--csv out/benchmarks/train_speed.csv]

For the tuned and the faithful configuration, one warm-up training of a few episodes (it loads the
compiled kernels), then `--reps` full runs of the strategy's thesis schedule on the default layout,
seeds 0..reps-1. Prints one line per run and the median; writes one CSV row per run (and the
manifest beside it).
"""

from __future__ import annotations

import statistics
from functools import partial

from benchmarks.harness import Session, machine_line, measure, parser, positive_int, print_table
from curricula.manager import TrainingResult
from curricula.train import train_policy
from warehouse.policy import Policy
from warehouse.qlearning import FAITHFUL, QLearningConfig

FIELDS = ("config", "strategy", "seed", "wall_s", "cpu_s", "agent_steps", "agent_steps_per_s", "q_tables_mib")


def train_seed(strategy: str, hp: QLearningConfig, seed: int) -> tuple[Policy, TrainingResult]:
    """One full run of `strategy` with `hp` and `seed` (the thesis schedule, the default layout)."""
    return train_policy(strategy=strategy, seed=seed, hp=hp)


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.train_speed")
    ap = parser(__doc__, csv_default="out/benchmarks/train_speed.csv")
    ap.add_argument("--reps", type=positive_int, default=3, help="full runs per configuration (seeds 0..reps-1)")
    ap.add_argument("--strategy", default="tl-cl")
    args = ap.parse_args(argv)
    print(f"{machine_line()}; strategy {args.strategy} (thesis schedule)")
    rows = []
    for name, hp in (("tuned", QLearningConfig()), ("faithful", FAITHFUL)):
        runs = measure(partial(train_seed, args.strategy, hp), args.reps,
                       warmup_fn=partial(train_policy, episodes=(5, 5, 5, 5), hp=hp))  # loads the kernels
        rates = []
        for seed, ((policy, res), wall, cpu) in enumerate(zip(runs.results, runs.wall, runs.cpu, strict=True)):
            rates.append(res.agent_steps / res.wall_seconds)
            rows.append({"config": name, "strategy": args.strategy, "seed": seed, "wall_s": round(wall, 3),
                         "cpu_s": round(cpu, 3), "agent_steps": res.agent_steps,
                         "agent_steps_per_s": round(rates[-1]), "q_tables_mib": round(policy.nbytes / 2**20, 2)})
            print(f"  {name:8s} seed {seed}: {wall:6.2f} s wall, {res.agent_steps:>9,} agent-steps, "
                  f"{rates[-1]:>9,.0f} agent-steps/s, Q-tables {policy.nbytes / 2**20:.1f} MiB", flush=True)
        print(f"{name:8s} median: {runs.median_wall:.2f} s per run, {statistics.median(rates):,.0f} agent-steps/s")
    print_table(rows, FIELDS)
    written = session.write_csv(args.csv, rows, FIELDS)
    if written is not None:
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
