"""The served qtable planner's rules one at a time, on the scalability set-up (thesis Fig. 47 tasks).

    .venv/bin/python -m experiments.served_rules [--robots 7] [--reps 15] [--policy-dir DIR] [--scale 1.0]

For every repetition (seed 0..reps-1): the tl-cl policy of ``warehouse
experiment scalability`` for that robot count and seed (read from
``--policy-dir`` if ``warehouse experiment scalability --out OUT`` cached it
in ``OUT/policies``, else trained the same way and cached there), the same
10 delivery tasks and humans (`curricula.scalability.delivery_tasks`), run
by `warehouse.fleet.FleetSim` with the ``qtable`` planner under each set of
rules below, and by plain PIBT and space-time A*:

* ``before``: the row of the observed contested bits, exact ties only
  (``q_row="observed"``, ``near_tie_steps=0``);
* ``uncontested``: the uncontested row, exact ties only;
* ``near-ties``: the observed row, near-ties within gamma ** 2;
* ``default``: both (the served defaults);
* ``discounted-wait``: the defaults with ``q_wait="discounted"``;
* ``no-jam``: the defaults without the jam rule (``jam_cost=0``, rule 7 of
  `warehouse.fleet`);
* ``q-order``: the defaults without rule 8 (``q_away="q"``: moves that do
  not bring a robot closer keep their Q-rank before staying);
* ``rules-1-6``: neither rule 7 nor rule 8 (the defaults before them).

Every variant but the last two has rules 7 and 8 (the defaults) unless it
names them.

Prints per variant deliveries per 100 ticks (mean over seeds of 100 x
deliveries / ticks, as the scalability table), the ratio to the best
classical planner, moves away from the destination per run, fallback moves
and reads of rows training never changed.
"""

from __future__ import annotations

import statistics
import sys
from typing import Any

from benchmarks.harness import Session, parser
from curricula import scalability as sc
from warehouse.fleet import COMPLETED, FAILED, QUEUED, FleetSim, QueuedTask, SimPlanner

VARIANTS: dict[str, dict[str, Any]] = {
    "before": {"q_row": "observed", "near_tie_steps": 0},
    "uncontested": {"q_row": "uncontested", "near_tie_steps": 0},
    "near-ties": {"q_row": "observed", "near_tie_steps": 2},
    "default": {},
    "discounted-wait": {"q_wait": "discounted"},
    "no-jam": {"jam_cost": 0},
    "q-order": {"q_away": "q"},
    "rules-1-6": {"jam_cost": 0, "q_away": "q"},
}


def run(robots: int, rep: int, planner: SimPlanner, options: dict[str, Any], policy_dir: str,
        scale: float) -> dict[str, float]:
    """One repetition of the scalability study with `FleetSim` options; the tl-cl policy for qtable."""
    spec = sc.scalability_runs([robots], ["tl-cl"], rep + 1, policy_dir=policy_dir, scale=scale)[rep]
    layout = sc.scenario_layout(robots)
    policy = sc._policy(spec, layout)[0] if planner == "qtable" else None
    tasks = sc.delivery_tasks(layout, spec.deliveries, rep)
    sim = FleetSim.new(layout, policy, robots, spec.humans, seed=rep, planner=planner, **options)
    queue = [QueuedTask(id=k, desk=d, goal=g, attempts=0, max_attempts=sc.MAX_ATTEMPTS) for k, (d, g) in enumerate(tasks)]
    ended: dict[int, str] = {}
    away = 0
    while len(ended) < len(tasks) and sim.tick_count < spec.max_ticks:
        before = [(r.cell, sim.destination(r)) for r in sim.robots]
        for c in sim.tick(queue):
            if c.status == "assigned":
                queue = [q for q in queue if q.id != c.task_id]
            elif c.status == QUEUED:
                queue.append(QueuedTask(c.task_id, *tasks[c.task_id], c.attempts, sc.MAX_ATTEMPTS))
            elif c.status in (COMPLETED, FAILED):
                ended[c.task_id] = c.status
        for r, (cell, dest) in zip(sim.robots, before, strict=True):
            if dest is not None and r.cell != cell and sim.distance(dest, r.cell) > sim.distance(dest, cell):
                away += 1
    done = sum(1 for status in ended.values() if status == COMPLETED)
    return {"per_100": 100.0 * done / max(sim.tick_count, 1), "ticks": sim.tick_count, "away": away,
            "fallbacks": sum(r.fallbacks for r in sim.robots), "unvisited": sim.unvisited_rows}


SUMMARY_FIELDS = ("planner", "variant", "reps", "deliveries_per_100", "vs_best_classical", "moves_away",
                  "fallbacks", "unvisited_rows")
"""Columns of ``--csv``: one row per planner and variant, means over the repetitions."""


def summary_row(planner: str, variant: str, rows: list[dict[str, float]], best: float | None) -> dict[str, Any]:
    """One ``--csv`` row: the means over the repetitions' `run` rows (`best`: the best classical planner's
    deliveries per 100 ticks, for the ratio; None for a classical planner)."""
    thr = statistics.fmean(r["per_100"] for r in rows)
    return {"planner": planner, "variant": variant, "reps": len(rows), "deliveries_per_100": round(thr, 4),
            "vs_best_classical": "" if best is None else round(thr / best, 4),
            "moves_away": round(statistics.fmean(r["away"] for r in rows), 2),
            "fallbacks": round(statistics.fmean(r["fallbacks"] for r in rows), 2),
            "unvisited_rows": round(statistics.fmean(r["unvisited"] for r in rows), 2)}


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.served_rules")
    ap = parser(__doc__, csv_default="")
    ap.add_argument("--robots", type=int, default=7)
    ap.add_argument("--reps", type=int, default=15, help="seeds 0..reps-1")
    ap.add_argument("--policy-dir", default="out/scalability/policies",
                    help="where the scalability study keeps its policies (trained here if missing)")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the training schedule (smoke runs)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    args = ap.parse_args(argv)
    if args.robots < 1 or args.reps < 1:
        sys.exit("--robots and --reps: must be at least 1")
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in names:
        if v not in VARIANTS:
            sys.exit(f"--variants: unknown variant {v!r} (expected some of {', '.join(VARIANTS)})")
    classical = {}
    table: list[dict[str, Any]] = []
    for planner in ("pibt", "baseline"):
        rows = [run(args.robots, rep, planner, {}, args.policy_dir, args.scale) for rep in range(args.reps)]
        classical[planner] = statistics.fmean(r["per_100"] for r in rows)
        table.append(summary_row(planner, "", rows, None))
        print(f"{planner:22s} deliveries/100 ticks {classical[planner]:6.2f}  moves away per run "
              f"{statistics.fmean(r['away'] for r in rows):6.1f}", flush=True)
    best = max(classical.values())
    for v in names:
        rows = [run(args.robots, rep, "qtable", VARIANTS[v], args.policy_dir, args.scale) for rep in range(args.reps)]
        thr = statistics.fmean(r["per_100"] for r in rows)
        table.append(summary_row("qtable", v, rows, best))
        print(f"qtable {v:15s} deliveries/100 ticks {thr:6.2f} ({thr / best:.2f}x the best classical)  moves away "
              f"per run {statistics.fmean(r['away'] for r in rows):6.1f}  fallback moves "
              f"{statistics.fmean(r['fallbacks'] for r in rows):5.1f}  unvisited rows "
              f"{statistics.fmean(r['unvisited'] for r in rows):5.1f}", flush=True)
    written = session.write_csv(args.csv, table, SUMMARY_FIELDS)
    if written is not None:
        print(f"wrote {written}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
