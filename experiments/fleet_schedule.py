"""How much of the map's schedule a shared table's stage 4 and lifelong stage need: the runs that chose
`warehouse.limits.fleet_scale`.

    python -m experiments.fleet_schedule [--layouts blocks_56,fishbone_48,tune_comb_25] [--episodes 200]
                                         [--out docs/results/train_scale/choice]

On each layout (its robots, one shared table, tl-cl, tuned, seed 0), one training run per variant (`VARIANTS`):

* ``map``: the map's schedule (`warehouse.limits.map_schedule`) and 300 lifelong episodes, as before the fleet rule;
* ``fleet``: the default, stage 4 x 8 / n and the lifelong stage x 16 / n (`fleet_scale`);
* ``fleet8``: both stages x 8 / n;
* ``stage4``: stage 4 x 8 / n, the lifelong stage's 300 kept; ``lifelong8``: the map's stage 4, the lifelong stage x 8 / n.

Then greedy evaluation with `warehouse evaluate`'s defaults, fixed and random starts, `--episodes` each, seed 0.
Writes ``choice.csv`` (one row per layout, variant and starts) and ``manifest.json``. big_64 and the MovingAI
map are left out on purpose: their figures are reported (benchmarks.train_scale).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from typing import Any

from benchmarks.harness import ROOT, Session, git_commit, load_average, print_table, read_layout

VARIANTS = ("map", "fleet", "fleet8", "stage4", "lifelong8")
COLUMNS = ("layout", "robots", "variant", "schedule", "lifelong_episodes", "train_s", "agent_steps", "starts",
           "episodes", "success_rate", "episode_success_rate")


def variant_schedule(layout: Any, variant: str) -> tuple[tuple[int, ...], int]:
    """(stages 1-4 episodes, lifelong episodes) of `variant` on `layout` (its robots, one shared table)."""
    from curricula.train import default_schedule
    from warehouse.limits import LIFELONG_EPISODES, LIFELONG_FLEET, SHARED_TABLE_ROBOTS, fleet_scale

    mapped = default_schedule(layout, "tl-cl")[0].schedule
    s8 = fleet_scale(layout, None, True, SHARED_TABLE_ROBOTS)
    s16 = fleet_scale(layout, None, True, LIFELONG_FLEET)
    stage4 = {"map": 1.0, "fleet": s8, "fleet8": s8, "stage4": s8, "lifelong8": 1.0}[variant]
    life = {"map": 1.0, "fleet": s16, "fleet8": s8, "stage4": 1.0, "lifelong8": s8}[variant]
    return (*mapped[:3], math.ceil(mapped[3] * stage4)), math.ceil(LIFELONG_EPISODES * life)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--layouts", default="blocks_56,fishbone_48,tune_comb_25",
                    help="layouts (default: blocks_56,fishbone_48,tune_comb_25)")
    ap.add_argument("--variants", default="map,fleet,fleet8", help=f"variants, of {','.join(VARIANTS)} (default: map,fleet,fleet8)")
    ap.add_argument("--episodes", type=int, default=200, help="greedy episodes per starts (default: 200)")
    ap.add_argument("--out", default="docs/results/train_scale/choice",
                    help="folder for choice.csv and manifest.json; '' writes nothing (default: %(default)s)")
    args = ap.parse_args(argv)
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in variants if v not in VARIANTS]
    if bad or not variants:
        ap.error(f"--variants: unknown {', '.join(bad) or '(none given)'} (known: {', '.join(VARIANTS)})")
    if args.episodes < 1:
        ap.error(f"--episodes: must be at least 1, got {args.episodes}")
    layouts = [read_layout(n.strip()) for n in args.layouts.split(",") if n.strip()]
    from curricula.train import train_policy
    from warehouse.evaluation import evaluate

    session = Session(argv, module="experiments.fleet_schedule")
    commit = git_commit() or "unknown"
    rows: list[dict[str, Any]] = []
    for layout in layouts:
        for variant in variants:
            schedule, life = variant_schedule(layout, variant)
            policy, result = train_policy(layout, "tl-cl", schedule, seed=0, shared_table=True,
                                          lifelong_episodes=life)
            for starts in ("fixed", "random"):
                ev = evaluate(policy, args.episodes, seed=0, starts=starts)  # type: ignore[arg-type]
                rows.append({"layout": layout.name, "robots": result.robots, "variant": variant,
                             "schedule": " ".join(map(str, schedule)), "lifelong_episodes": life,
                             "train_s": round(result.wall_seconds, 1), "agent_steps": result.agent_steps,
                             "starts": starts, "episodes": args.episodes,
                             "success_rate": round(ev.success_rate, 4),
                             "episode_success_rate": round(ev.episode_success_rate, 4)})
                print(json.dumps(rows[-1]), flush=True)
    print_table(rows, ["layout", "variant", "schedule", "lifelong_episodes", "starts", "success_rate"])
    if args.out:
        out = ROOT / args.out
        out.mkdir(parents=True, exist_ok=True)
        session.write_csv(out / "choice.csv", rows, COLUMNS)
        (out / "choice.manifest.json").unlink(missing_ok=True)
        head, dirty, _ = commit.partition("-dirty")
        (out / "manifest.json").write_text(json.dumps({
            "command": session.command, "commit": head[:7] + dirty, "date": session.started.date().isoformat(),
            "load": f"{session.load_start[0]:.2f}-{load_average()[0]:.2f}",
            "wall_seconds": round(time.time() - session.started.timestamp())}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
