"""Training at scale: `warehouse train` with its defaults on large fleets, and where each stage spends its time.

    python -m benchmarks.train_scale [--cases big_64,movingai_1000] [--out docs/results/train_scale]

Cases (`CASES`):

* ``big_64``: the built-in 64 x 64 warehouse with its 50 robots (`warehouse train --layout big_64 --robots 50`);
* ``movingai_1000``: the MovingAI map warehouse-10-20-10-2-1 (``--maps``) converted by
  `warehouse layout convert MAP --robots 1000 --desks 10 --goals 20 --humans 4 --seed 0`, then
  `warehouse train --layout FILE --robots 1000` (one shared table, by the map's rule).

Each case trains once, seed 0, with every other option at the CLI's default (`curricula.train.train_policy`,
what `warehouse train` calls), after the kernels are loaded (`warm_up`); the time is the run's training time
(`TrainingResult.wall_seconds`, what `warehouse train` prints). Then greedy evaluation with the CLI's defaults
(`warehouse evaluate`: fixed starts, seed 0, the default greedy-play rules) on the case's episodes. Writes, under
``--out``: ``runs.csv`` (one row per case), ``stages.csv`` (one row per case and stage: episodes, robots, ticks,
agent-steps, seconds, the stage's final moving success or lifelong throughput) and ``manifest.json`` (command,
commit, date, load). A timing measurement: run it alone at normal priority (the load is recorded).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.harness import ROOT, Session, git_commit, load_average, print_table
from warehouse.layout import Layout

MAPS_DIR = ROOT.parent / "shared" / "maps"
MOVINGAI = "warehouse-10-20-10-2-1.map"


@dataclass(frozen=True)
class Case:
    name: str
    robots: int
    eval_episodes: int
    """Greedy evaluation episodes (fewer for the 1,000-robot fleet: each episode moves every robot)."""


CASES = {"big_64": Case("big_64", 50, 200), "movingai_1000": Case("movingai_1000", 1000, 5)}
RUN_COLUMNS = ("case", "layout", "robots", "train_s", "agent_steps", "agent_steps_per_s", "schedule", "schedule_source",
               "lifelong_episodes", "max_steps", "eval_episodes", "success_rate", "episode_success_rate",
               "collision_rate", "truncation_rate", "load")
STAGE_COLUMNS = ("case", "stage", "env_stage", "lifelong", "episodes", "robots", "ticks", "agent_steps", "seconds",
                 "share", "final_success", "final_throughput")


def case_layout(case: Case, maps: Path, tmp: Path) -> Layout:
    """The case's layout: a built-in one, or the MovingAI map converted by `warehouse layout convert`."""
    from warehouse.cli import main as cli
    from warehouse.layout import resolve_layout

    if case.name != "movingai_1000":
        return resolve_layout(case.name)
    out = tmp / "movingai_1000.txt"
    code = cli(["layout", "convert", str(maps / MOVINGAI), "--robots", str(case.robots), "--desks", "10",
                "--goals", "20", "--humans", "4", "--seed", "0", "--out", str(out)])
    if code != 0:
        raise SystemExit(f"layout convert failed (exit {code})")
    return resolve_layout(str(out))


def run_case(case: Case, layout: Layout, episodes: tuple[int, ...] | None = None,
             lifelong: int | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Train and evaluate one case; its run row and its stage rows. `episodes` / `lifelong` (None: the
    defaults) replace the schedule and the lifelong stage's episodes, for a smoke run."""
    from curricula.train import train_policy
    from warehouse.evaluation import evaluate

    policy, result = train_policy(layout, robots=case.robots, seed=0, episodes=episodes, lifelong_episodes=lifelong)
    stages = []
    for k, st in enumerate(result.stages):
        stages.append({"case": case.name, "stage": k + 1, "env_stage": st.spec.stage, "lifelong": st.spec.lifelong,
                       "episodes": st.spec.episodes, "robots": st.robots, "ticks": st.ticks,
                       "agent_steps": st.agent_steps, "seconds": round(st.seconds, 2),
                       "share": round(st.seconds / result.wall_seconds, 3) if result.wall_seconds else 0.0,
                       "final_success": round(st.final_success, 3),
                       "final_throughput": round(st.final_throughput, 2)})
    ev = evaluate(policy, case.eval_episodes, seed=0)
    meta = policy.metadata
    run = {"case": case.name, "layout": layout.name, "robots": result.robots, "train_s": round(result.wall_seconds, 2),
           "agent_steps": result.agent_steps,
           "agent_steps_per_s": round(result.agent_steps / result.wall_seconds) if result.wall_seconds else 0,
           "schedule": " ".join(map(str, meta["schedule"])), "schedule_source": meta["schedule_source"],
           "lifelong_episodes": (meta.get("lifelong_stage") or {}).get("episodes", 0),
           "max_steps": meta["max_steps"], "eval_episodes": case.eval_episodes,
           "success_rate": round(ev.success_rate, 4), "episode_success_rate": round(ev.episode_success_rate, 4),
           "collision_rate": round(ev.collision_rate, 4), "truncation_rate": round(ev.truncation_rate, 4),
           "load": round(load_average()[0], 2)}
    return run, stages


def parse_cases(text: str) -> list[Case]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in CASES]
    if unknown or not names:
        raise ValueError(f"--cases: unknown case(s) {', '.join(unknown) or '(none given)'} "
                         f"(known: {', '.join(CASES)})")
    return [CASES[n] for n in names]


def _short(commit: str | None) -> str:
    if not commit:
        return "unknown"
    head, dirty, _ = commit.partition("-dirty")
    return head[:7] + dirty


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(CASES), help=f"cases (default: {','.join(CASES)})")
    ap.add_argument("--maps", default=str(MAPS_DIR), help=f"folder of the MovingAI map (default: {MAPS_DIR})")
    ap.add_argument("--eval-episodes", type=int, help="greedy evaluation episodes of every case (default: the "
                    "case's, 200 for big_64 and 5 for movingai_1000)")
    ap.add_argument("--episodes", help="episodes per stage, comma-separated, instead of the default schedule "
                    "(a smoke run; default: the CLI's schedule)")
    ap.add_argument("--lifelong-stage", type=int, help="episodes of the lifelong stage instead of the default "
                    "(a smoke run; default: the CLI's)")
    ap.add_argument("--out", default="docs/results/train_scale", help="folder for runs.csv, stages.csv and "
                    "manifest.json; '' writes nothing (default: docs/results/train_scale)")
    args = ap.parse_args(argv)
    try:
        cases = parse_cases(args.cases)
    except ValueError as exc:
        ap.error(str(exc))
    if args.eval_episodes is not None:
        if args.eval_episodes < 1:
            ap.error(f"--eval-episodes: must be at least 1, got {args.eval_episodes}")
        cases = [Case(c.name, c.robots, args.eval_episodes) for c in cases]
    episodes = None
    if args.episodes is not None:
        try:
            episodes = tuple(int(x) for x in args.episodes.split(","))
        except ValueError:
            ap.error(f"--episodes: expected comma-separated integers, got {args.episodes!r}")
    if args.lifelong_stage is not None and args.lifelong_stage < 0:
        ap.error(f"--lifelong-stage: must be >= 0, got {args.lifelong_stage}")
    maps = Path(args.maps)
    if any(c.name == "movingai_1000" for c in cases) and not (maps / MOVINGAI).exists():
        ap.error(f"--maps: {maps / MOVINGAI} does not exist")
    from warehouse.core import warm_up

    session = Session(argv, module="benchmarks.train_scale")
    commit = _short(git_commit())
    warm_up()
    runs, stages = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            run, rows = run_case(case, case_layout(case, maps, Path(tmp)), episodes, args.lifelong_stage)
            runs.append(run)
            stages.extend(rows)
            print(json.dumps(run), flush=True)
    print_table(runs, ["case", "robots", "train_s", "agent_steps", "success_rate", "episode_success_rate", "load"])
    print_table(stages, ["case", "stage", "env_stage", "lifelong", "episodes", "robots", "ticks", "agent_steps",
                         "seconds", "share"])
    if args.out:
        out = ROOT / args.out if not Path(args.out).is_absolute() else Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        session.write_csv(out / "runs.csv", runs, RUN_COLUMNS)
        session.write_csv(out / "stages.csv", stages, STAGE_COLUMNS)
        for name in ("runs", "stages"):
            (out / f"{name}.manifest.json").unlink(missing_ok=True)  # manifest.json below says it all
        start, end = session.load_start[0], load_average()[0]
        (out / "manifest.json").write_text(json.dumps({
            "command": session.command, "commit": commit, "date": session.started.date().isoformat(),
            "load": f"{start:.2f}-{end:.2f}", "wall_seconds": round(time.time() - session.started.timestamp())},
            indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
