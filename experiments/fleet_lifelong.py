"""Served planners in lifelong operation: the service's fleet simulation with a queue that never runs dry.

    .venv/bin/python -m experiments.fleet_lifelong --layout big_64 --robots 50 --ticks 1000 \\
        [--policy /tmp/big.npz] [--planners qtable,pibt,baseline] [--seeds 1] [--humans N] [--q-row observed]
        [--planners qtable,qtable@0,pibt,pibt@10,baseline] [--q-away q]

Runs `warehouse.fleet.FleetSim` (the simulation the service ticks) for each
planner on the same layout, robots, humans and seeded task stream, through
`warehouse.lifelong.run_lifelong` (the loop of ``warehouse evaluate
--lifelong``; its docstring has the task rule): every tick the idle robots
are offered new tasks, so the fleet is always busy. Prints, per planner, deliveries
per 100 ticks, tasks completed / re-queued / failed by the stall rule,
collisions (0 by construction; counted by the simulation, not assumed) and
the wall time per tick (planning and bookkeeping; noisy on a shared
machine: compare planners within one run). ``qtable`` needs ``--policy``
(trained on the same layout, e.g. ``warehouse train --layout
warehouse/layouts/big_64.txt --init shortest-path --out /tmp/big.npz``);
``qtable-greedy`` runs the same policy with greedy moves behind the
reservation layer (the served planner before PIBT). A PIBT planner written
``NAME@COST`` runs with the jam rule's cost set to COST (`FleetSim.jam_cost`;
``qtable@0``: qtable without the jam rule, ``pibt@10``: plain PIBT with it);
plain names run each planner's default. Writes ``fleet_lifelong.csv`` to
``--out``.
"""

from __future__ import annotations

import csv
import statistics
import sys
from pathlib import Path
from typing import Any

from benchmarks.harness import Session, parser, read_layout
from warehouse.fleet import SIM_PLANNERS
from warehouse.layout import Layout, with_robot_starts
from warehouse.lifelong import run_lifelong
from warehouse.policy import Policy, load_policy


def run(layout: Layout, policy: Policy | None, planner: str, robots: int, humans: int, ticks: int,
        seed: int, **options: Any) -> dict[str, float | int | str]:
    """One run: `warehouse.lifelong.run_lifelong` (the same loop as ``warehouse evaluate --lifelong``)."""
    r = run_lifelong(layout, policy, planner, robots=robots, humans=humans, ticks=ticks, seed=seed, **options)
    row = r.as_dict()
    del row["layout"]
    return row


def _is_cost(text: str) -> bool:
    return text.isdigit()


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.fleet_lifelong")
    ap = parser(__doc__)
    ap.add_argument("--layout", default="default", help="a built-in layout name or a layout file")
    ap.add_argument("--robots", type=int, help="robots (default: the layout's robot start cells; more are added by "
                    "warehouse.layout.with_robot_starts)")
    ap.add_argument("--humans", type=int, help="humans (default: the layout's human start cells)")
    ap.add_argument("--ticks", type=int, default=1000, help="ticks per run")
    ap.add_argument("--seeds", type=int, default=1, help="seeds per planner (tasks, humans, ties)")
    ap.add_argument("--planners", default="qtable,pibt,baseline", help=f"comma-separated, of {', '.join(SIM_PLANNERS)}")
    ap.add_argument("--policy", help="policy .npz trained on the layout (for qtable and qtable-greedy)")
    ap.add_argument("--q-row", choices=("uncontested", "observed"), default="uncontested",
                    help="qtable planners: which Q-row the preferences come from (warehouse.fleet, FleetSim.q_row)")
    ap.add_argument("--q-away", choices=("after-wait", "q"), default="after-wait",
                    help="qtable planners: moves that do not bring a robot closer rank after staying, or Q-order "
                    "throughout (warehouse.fleet, FleetSim.q_away)")
    ap.add_argument("--out", default="out/fleet_lifelong", help="folder for fleet_lifelong.csv")
    args = ap.parse_args(argv)
    if args.ticks < 1 or args.seeds < 1:
        sys.exit("--ticks and --seeds: must be at least 1")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    for p in planners:
        name, _, cost = p.partition("@")
        if name not in SIM_PLANNERS:
            sys.exit(f"--planners: unknown planner {p!r} (expected some of {', '.join(SIM_PLANNERS)})")
        if cost and (name not in ("qtable", "pibt") or not _is_cost(cost)):
            sys.exit(f"--planners: {p!r}: only qtable@COST and pibt@COST, COST a whole number of ticks >= 0")
    layout = read_layout(args.layout, "--layout")
    robots = args.robots if args.robots is not None else len(layout.robot_starts)
    if robots > len(layout.robot_starts):
        layout = with_robot_starts(layout, robots)
    humans = min(args.humans if args.humans is not None else len(layout.human_starts), len(layout.human_starts))
    policy = None
    if any(p.startswith("qtable") for p in planners):
        if not args.policy:
            sys.exit("--policy: the qtable planners need a policy trained on the layout")
        policy = load_policy(args.policy, layout)
    rows = []
    for p in planners:
        name, _, cost = p.partition("@")
        options: dict[str, Any] = {"q_row": args.q_row, "q_away": args.q_away} if name.startswith("qtable") else {}
        if cost:
            options["jam_cost"] = int(cost)
        per_seed = [run(layout, policy, name, robots, humans, args.ticks, seed, **options) for seed in range(args.seeds)]
        for r in per_seed:
            r["planner"] = p
        rows += per_seed
        thr = [float(r["deliveries_per_100"]) for r in per_seed]
        print(f"{layout.name} {robots} robots {humans} humans {args.ticks} ticks  {p:14s} deliveries/100 ticks "
              f"{statistics.fmean(thr):6.2f} (min {min(thr):.2f})  completed {sum(int(r['completed']) for r in per_seed)}"
              f"  re-queued {sum(int(r['requeued']) for r in per_seed)}  failed {sum(int(r['failed']) for r in per_seed)}"
              f"  collisions {sum(int(r['collisions']) for r in per_seed)}"
              f"  fallback moves {sum(int(r['fallbacks']) for r in per_seed)}"
              f"  unvisited rows {sum(int(r['unvisited_rows']) for r in per_seed)}"
              f"  {statistics.fmean(float(r['ms_per_tick']) for r in per_seed):.2f} ms/tick"
              f" (p95 {statistics.fmean(float(r['ms_per_tick_p95']) for r in per_seed):.2f})", flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "fleet_lifelong.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    session.write_manifest(out / "fleet_lifelong.csv")
    print(f"wrote {out / 'fleet_lifelong.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
