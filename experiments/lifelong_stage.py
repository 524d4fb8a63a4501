"""tl-cl with and without the lifelong stage: episodic greedy success and served lifelong throughput.

    .venv/bin/python -m experiments.lifelong_stage [--layouts default,pockets_21,aisles_31]
        [--seeds 3] [--first-seed 0] [--variants 0,map] [--ticks 1000] [--episodes-eval 200]
        [--classical pibt,baseline] [--out out/lifelong_stage]

For each layout and seed, train tl-cl as ``warehouse train --layout L --seed S`` does (tuned, the
map's schedule, step limit, table sharing and wait cost), once per variant of the lifelong stage:
``0`` (``--lifelong-stage 0``: no lifelong stage), ``map`` (the tuned default,
`warehouse.limits.default_lifelong_episodes`: 300 for every fleet) or a number of episodes
(``--lifelong-stage N``), each at the tuned stage's learning rate (`QLearningConfig.lifelong_alpha`).
Each policy is evaluated as ``warehouse evaluate`` does (fixed and random starts: robot-level
success and collisions) and as ``warehouse evaluate --lifelong TICKS --planner qtable`` does
(deliveries per 100 ticks of the served fleet). The classical planners on the same tasks
(``--classical``, default ``pibt`` and ``baseline``, which need no policy; ``none``: skip them) are
printed once per layout and seed. One line per run, then mean and min per layout and variant;
writes ``runs.csv`` and ``summary.md`` to ``--out``. Training seconds are wall time on whatever
machine runs it (noisy when it is shared).
"""

from __future__ import annotations

import csv
import statistics
from pathlib import Path

from benchmarks.harness import Session, parser, read_layout
from curricula.train import train_policy
from warehouse.evaluation import evaluate
from warehouse.lifelong import run_lifelong

FIELDS = ("layout", "variant", "seed", "lifelong_episodes", "lifelong_source", "train_seconds", "success_fixed",
          "success_random", "collisions_fixed", "collisions_random", "served_qtable", "pibt", "baseline")


def _variant(text: str) -> int | None:
    if text == "map":
        return None
    if not text.isdigit():
        raise SystemExit(f"--variants: expected 'map' or a number of episodes, got {text!r}")
    return int(text)


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.lifelong_stage")
    ap = parser(__doc__)
    ap.add_argument("--layouts", default="default,pockets_21,aisles_31")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--variants", default="0,map", help="lifelong stage episodes per variant: 0, map or N")
    ap.add_argument("--ticks", type=int, default=1000, help="served lifelong ticks per evaluation")
    ap.add_argument("--episodes-eval", type=int, default=200)
    ap.add_argument("--classical", default="pibt,baseline", help="classical planners to run beside (none: skip)")
    ap.add_argument("--out", default="out/lifelong_stage")
    args = ap.parse_args(argv)
    variants = [(v, _variant(v)) for v in args.variants.split(",")]
    classical_planners = [] if args.classical == "none" else args.classical.split(",")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, object]] = []
    for name in args.layouts.split(","):
        layout = read_layout(name)
        robots, humans = len(layout.robot_starts), len(layout.human_starts)
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            classical = {p: run_lifelong(layout, None, p, robots=robots, humans=humans, ticks=args.ticks,
                                         seed=seed).deliveries_per_100 for p in classical_planners}
            if classical:
                print(f"{name} seed {seed}: " + ", ".join(f"{p} {v:.2f}" for p, v in classical.items())
                      + " deliveries per 100 ticks", flush=True)
            for label, episodes in variants:
                policy, result = train_policy(layout, "tl-cl", seed=seed, lifelong_episodes=episodes)
                trained = result.wall_seconds  # training only (the compiled kernels are loaded before)
                fixed = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="fixed")
                rand = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="random")
                served = run_lifelong(layout, policy, "qtable", robots=robots, humans=humans, ticks=args.ticks,
                                      seed=seed)
                n = policy.hyperparameters.lifelong_episodes
                row: dict[str, object] = {
                    "layout": name, "variant": label, "seed": seed, "lifelong_episodes": n,
                    "lifelong_source": policy.metadata["lifelong_stage_source"], "train_seconds": round(trained, 2),
                    "success_fixed": fixed.success_rate, "success_random": rand.success_rate,
                    "collisions_fixed": fixed.collision_rate, "collisions_random": rand.collision_rate,
                    "served_qtable": served.deliveries_per_100,
                    "pibt": classical.get("pibt", ""), "baseline": classical.get("baseline", ""),
                }
                runs.append(row)
                print(f"  lifelong {label} ({n} episodes): trained {trained:.1f} s; success fixed "
                      f"{fixed.success_rate:.3f} / random {rand.success_rate:.3f}, collisions "
                      f"{fixed.collision_rate:.3f} / {rand.collision_rate:.3f}; served qtable "
                      f"{served.deliveries_per_100:.2f} per 100 ticks", flush=True)
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(runs)
    session.write_manifest(out / "runs.csv")
    lines = ["| layout | lifelong stage | episodes | seeds | success fixed mean / min | success random mean / min "
             "| collisions fixed / random | served qtable | plain PIBT / A* | training s |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    groups: dict[tuple[str, str], list[dict[str, object]]] = {}
    for r in runs:
        groups.setdefault((str(r["layout"]), str(r["variant"])), []).append(r)

    def col(rs: list[dict[str, object]], key: str) -> list[float]:
        return [float(str(r[key])) for r in rs if r[key] != ""]

    for (name, label), rs in groups.items():
        sf, sr = col(rs, "success_fixed"), col(rs, "success_random")
        eps = sorted({str(r["lifelong_episodes"]) for r in rs})
        pb = col(rs, "pibt"), col(rs, "baseline")
        classical_cell = f"{statistics.fmean(pb[0]):.2f} / {statistics.fmean(pb[1]):.2f}" if pb[0] and pb[1] else ""
        lines.append(
            f"| {name} | {label} | {','.join(eps)} | {len(rs)} | {statistics.fmean(sf):.3f} / {min(sf):.3f} "
            f"| {statistics.fmean(sr):.3f} / {min(sr):.3f} | {statistics.fmean(col(rs, 'collisions_fixed')):.4f} / "
            f"{statistics.fmean(col(rs, 'collisions_random')):.4f} | {statistics.fmean(col(rs, 'served_qtable')):.2f} "
            f"| {classical_cell} | {statistics.fmean(col(rs, 'train_seconds')):.1f} |")
    md = "\n".join(lines)
    (out / "summary.md").write_text(md + "\n")
    print("\n" + md)
    print(f"wrote {out / 'runs.csv'} and {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
