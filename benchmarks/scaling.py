"""How training time, Q-table memory, success and delivery throughput grow with map size and robot count.

    .venv/bin/python -m benchmarks.scaling                 # the README table (several minutes)
    .venv/bin/python -m benchmarks.scaling --quick         # small sizes only
    .venv/bin/python -m benchmarks.scaling --only 64x64    # one size

The "old train s" column is the pure-Python core's figure, recorded in
docs/results/scaling.md before the compiled core (same rows, same seeds);
"Q float32" is the memory of the same tables kept as float32 (`--float32`).

Each row: a `generate_layout` warehouse, the tl-cl curriculum with the
thesis schedule (900, 1400, 1800, 1900 episodes) and the shortest-path
initialisation (`--init zeros`: the zero tables that `warehouse train` uses), then 20 greedy stage-4
episodes on unseen seeds. Above 8 robots the robots share one Q-table
(`shared_table`): one table per robot would need robots × states × 4 × 8
bytes (2.5 GB at 64×64 with 50 robots). The step limit grows with the map
(4 × (height + width)) so a robot can cross it twice and come back.
The rows are also written as a CSV (``--csv``, the manifest beside it).
"""

from __future__ import annotations

import time
from dataclasses import replace

from benchmarks.harness import Session, parser
from curricula.experiments import CONFIGS
from curricula.stages import THESIS_SCHEDULES
from curricula.train import train_policy
from warehouse.core import warm_up
from warehouse.evaluation import evaluate
from warehouse.layout import default_layout, generate_layout

OLD_TRAIN_SECONDS = {(21, 21): 11.4, (32, 32): 57.0, (48, 48): 156.6, (64, 64): 416.4}
"""docs/results/scaling.md, measured with the pure-Python core (before warehouse/core.py)."""

SIZES = [
    # (width, height, robots, desks, goals, humans)
    (21, 21, 3, 3, 3, 2),
    (32, 32, 10, 5, 6, 4),
    (48, 48, 25, 8, 10, 6),
    (64, 64, 50, 10, 16, 8),
]


CSV_FIELDS = ("map", "robots", "states", "tables", "q_mib", "q_float32_mib", "train_s", "train_cpu_s", "old_train_s",
              "agent_steps_per_s", "success", "collisions", "deliveries_per_100")


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "benchmarks.scaling")
    ap = parser(__doc__, csv_default="out/benchmarks/scaling.csv")
    ap.add_argument("--quick", action="store_true", help="only the two smallest sizes")
    ap.add_argument("--init", default="shortest-path", choices=("zeros", "shortest-path"),
                    help="Q-table initialisation (zero tables cannot cover large maps in 6000 episodes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", default="", help="one size, e.g. 64x64")
    ap.add_argument("--schedule", default="thesis", choices=("thesis", "map"),
                    help="thesis: tl-cl's 900,1400,1800,1900 on every map (the figures of README); "
                         "map: `warehouse train`'s default, scaled by the map")
    ap.add_argument("--config", default="tuned", choices=tuple(CONFIGS),
                    help="hyperparameters (curricula.experiments.CONFIGS; the old train s were measured with "
                         "today's tuned4, the tuned configuration before the wait)")
    args = ap.parse_args(argv)
    rows = SIZES[:2] if args.quick else SIZES
    if args.only:
        rows = [r for r in SIZES if f"{r[0]}x{r[1]}" == args.only]
        if not rows:
            ap.error(f"--only: no size {args.only!r} (expected one of {', '.join(f'{r[0]}x{r[1]}' for r in SIZES)})")
    warm_up(None, CONFIGS[args.config].q_dtype)  # load the compiled kernels before the first row's clock
    print("| map | robots | states | tables | Q memory | Q float32 | train s | train CPU s | old train s | agent-steps/s "
          "| success | collisions | deliveries / 100 ticks |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    table = []
    for w, h, robots, desks, goals, humans in rows:
        layout = (default_layout() if (w, h, robots) == (21, 21, 3)
                  else generate_layout(w, h, desks=desks, goals=goals, robots=robots, humans=humans, seed=args.seed))
        hp = replace(CONFIGS[args.config], init=args.init)
        if robots > 8:
            hp = replace(hp, shared_table=True)
        max_steps = 200 if (w, h) == (21, 21) else 4 * (w + h)
        t0, c0 = time.perf_counter(), time.process_time()
        episodes = THESIS_SCHEDULES["tl-cl"] if args.schedule == "thesis" else None
        policy, res = train_policy(layout, "tl-cl", episodes, seed=args.seed, robots=robots, max_steps=max_steps,
                                   hp=hp)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        ev = evaluate(policy, episodes=20, seed=args.seed)
        throughput = 100.0 * ev.deliveries / (ev.mean_steps * ev.episodes)
        print(f"| {w}×{h} | {robots} | {policy.q_tables.shape[1]:,} | {policy.q_tables.shape[0]} | "
              f"{policy.nbytes / 2**20:.1f} MiB | {policy.nbytes / 2**21:.1f} MiB | {wall:.1f} | {cpu:.1f} | "
              f"{OLD_TRAIN_SECONDS[(w, h)]:.1f} | {res.agent_steps / res.wall_seconds:,.0f} | "
              f"{ev.success_rate:.3f} | {ev.collision_rate:.3f} | {throughput:.1f} |", flush=True)
        table.append({"map": f"{w}x{h}", "robots": robots, "states": policy.q_tables.shape[1],
                      "tables": policy.q_tables.shape[0], "q_mib": round(policy.nbytes / 2**20, 2),
                      "q_float32_mib": round(policy.nbytes / 2**21, 2), "train_s": round(wall, 2),
                      "train_cpu_s": round(cpu, 2), "old_train_s": OLD_TRAIN_SECONDS[(w, h)],
                      "agent_steps_per_s": round(res.agent_steps / res.wall_seconds),
                      "success": ev.success_rate, "collisions": ev.collision_rate,
                      "deliveries_per_100": round(throughput, 3)})
    written = session.write_csv(args.csv, table, CSV_FIELDS, extra={
        "init": args.init, "seed": args.seed, "schedule": args.schedule, "config": args.config})
    if written is not None:
        print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
