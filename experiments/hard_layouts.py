"""tl-cl on the default layout and on the hard layouts: greedy success, collisions and truncations per seed.

    .venv/bin/python -m experiments.hard_layouts [--layouts default,pockets_21,aisles_31]
        [--seeds 5] [--episodes-eval 200] [--starts fixed|random|fixed,random]
        [--max-steps N|map] [--loop-break K] [--wait-break W] [--give-way G] [--hold-back H]
        [--configs tuned,tuned4] [--out out/hard_layouts]
        [--policies DIR] [--init NAME] [--shared-table on|off] [--wait-cost C] [--robots N]
        [--epsilon-end E] [--exploring-starts K] [--eval-robots N] [--first-seed F]

For each layout and seed, train tl-cl exactly as ``warehouse train --layout
L --seed S`` does (`curricula.train.train_policy` with the CLI's defaults:
tuned hyperparameters, the thesis schedule scaled to the map
(`curricula.train.default_schedule`), table sharing from the fleet
(`default_table_sharing`), the wait cost (`default_wait_cost`), the layout's robots and humans,
the CLI's step limit unless ``--max-steps`` says otherwise), then evaluate
the greedy policy as ``warehouse evaluate`` does (`warehouse.evaluation.evaluate`,
episodes seeded apart from training). Prints one line per run and a table of
mean / min / max per layout; writes ``runs.csv``, ``summary.csv`` and
``summary.md`` to ``--out``.

Layout names are the files of ``warehouse/layouts/`` without ``.txt``
(``default`` is the thesis's 21×21), or paths to layout / ``.map`` files.
``--starts random`` needs an evaluator with random starts
(``evaluate(..., starts="random")``); with one that has none the script
stops before training and says so. ``--loop-break K`` is passed to the
evaluator (its default: ``warehouse evaluate``'s; 0 plays the plain greedy
policy); each run reports the loops the rule broke. ``--wait-break W`` likewise
(`warehouse.core.break_wait`; 0: off); each run reports the waits it broke. ``--give-way G``
likewise (`warehouse.core.give_way_action`; 0: off); each run reports how often a robot began
giving way. ``--hold-back H`` likewise (`warehouse.core.hold_back_action`; 0: off); each run reports the
greedy moves it replaced by a wait. ``--configs`` trains each
seed once per named configuration (`curricula.experiments.CONFIGS`: ``tuned``
with the wait action, ``tuned4`` without it, ``faithful``), on the same seeds.
``--policies DIR`` keeps each trained policy as ``DIR/LAYOUT-CONFIG-SEED.npz``
(with the step limit and scale in the name when they are not the defaults) and
loads it instead of training when it is there, so that evaluation rules
(``--loop-break``, ``--wait-break``, ``--give-way``, ``--hold-back``) can be compared on the same policies
without retraining; training is deterministic by seed, so a loaded policy is
the one a new training would give (its training seconds are the recorded ones).
"""

from __future__ import annotations

import argparse
import csv
import inspect
import statistics
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from benchmarks.harness import Session, parser, read_layout
from curricula.experiments import CONFIGS
from curricula.train import default_schedule, default_table_sharing, fleet_schedule, train_policy
from warehouse.evaluation import default_rules, evaluate
from warehouse.layout import Layout, LayoutError
from warehouse.limits import default_max_steps
from warehouse.policy import Policy, load_policy

ALL_LAYOUTS = ("default", "pockets_21", "aisles_31", "cross_41", "big_64", "movingai_warehouse")
STARTS = ("fixed", "random")


def evaluator_supports_random_starts() -> bool:
    return "starts" in inspect.signature(evaluate).parameters


@dataclass(frozen=True)
class Run:
    layout: str
    seed: int
    starts: str
    robots: int
    max_steps: int
    train_seconds: float
    success_rate: float
    episode_success_rate: float
    collision_rate: float
    truncation_rate: float
    mean_steps: float
    eval_max_steps: int = 0
    loops_broken: int = 0
    config: str = "tuned"
    waits_broken: int = 0
    gave_way: int = 0
    """Times a robot began giving way (`warehouse evaluate`'s give-way rule)."""
    stage4_success: float = 0.0
    """Final moving success of stage 4 (the last curriculum stage: a lifelong stage after it counts
    deliveries, not success)."""
    tables_mib: float = 0.0
    """The policy's Q-tables in memory."""
    held_back: int = 0
    """Greedy moves `warehouse evaluate`'s hold-back rule replaced by a wait."""


def run_one(name: str, layout: Layout, seed: int, starts: list[str], episodes: int,
            max_steps: int | None, scale: float = 1.0, loop_break: int | None = None,
            config: str = "tuned", policies: Path | None = None, wait_break: int | None = None,
            train: dict[str, Any] | None = None, eval_robots: int | None = None,
            give_way: int | None = None, hold_back: int | None = None) -> list[Run]:
    """One training (or a kept policy) and its evaluations. `train`: overrides as `warehouse train`
    takes them (``init``: an `InitName`, ``shared_table``: bool, ``robots``: stage-4 robots,
    ``wait_cost``) and hyperparameters (``epsilon_end``, ``exploring_starts``); `eval_robots`:
    robots in the evaluation (default: the policy's)."""
    policy, train_seconds = trained(name, layout, seed, max_steps, scale, config, policies, train)
    limit = int(policy.metadata["max_steps"])
    out = []
    for mode in starts:
        extra: dict[str, Any] = {"starts": mode} if mode != "fixed" else {}
        given = {"loop_break": loop_break, "wait_break": wait_break, "give_way": give_way, "hold_back": hold_back}
        extra["rules"] = replace(default_rules(policy), **{k: v for k, v in given.items() if v is not None})
        ev = evaluate(policy, episodes=episodes, seed=seed, robots=eval_robots, **extra)
        out.append(Run(name, seed, mode, ev.robots, limit, round(train_seconds, 2), ev.success_rate,
                       ev.episode_success_rate, ev.collision_rate, ev.truncation_rate, round(ev.mean_steps, 1),
                       int(getattr(ev, "max_steps", limit)), int(getattr(ev, "loops_broken", 0)), config,
                       int(getattr(ev, "waits_broken", 0)), int(getattr(ev, "gave_way", 0)),
                       round(float((policy.metadata.get("stage_success") or [0.0])[:4][-1]), 3),
                       round(policy.nbytes / 2**20, 1), int(getattr(ev, "held_back", 0))))
    return out


def policy_file(folder: Path, name: str, seed: int, max_steps: int | None, scale: float, config: str,
                train: dict[str, Any] | None = None) -> Path:
    stem = Path(name).stem if Path(name).suffix else name
    extra = ("" if max_steps is None else f"-steps{max_steps}") + ("" if scale == 1.0 else f"-scale{scale:g}")
    extra += "".join(f"-{k}{v}" for k, v in sorted((train or {}).items()) if v is not None)
    return folder / f"{stem}-{config}-{seed}{extra}.npz"


def trained(name: str, layout: Layout, seed: int, max_steps: int | None, scale: float, config: str,
            policies: Path | None, train: dict[str, Any] | None = None) -> tuple[Policy, float]:
    """The tl-cl policy of `seed` (and its training seconds): from `policies` when kept there, else trained.
    `train`: as `run_one`'s (the kept file's name records the overrides given)."""
    train = dict(train or {})
    path = policy_file(policies, name, seed, max_steps, scale, config, train) if policies is not None else None
    if path is not None and path.exists():
        policy = load_policy(path, layout)
        return policy, float(policy.metadata.get("training_seconds", 0.0))
    kwargs: dict[str, Any] = {} if max_steps is None else {"max_steps": max_steps}
    hp = CONFIGS[config]
    if train.get("init") is not None:
        hp = replace(hp, init=train["init"], init_value=100.0 if train["init"] == "shortest-path" else 50.0)
        kwargs["init_source"] = "--init"
    kwargs["shared_table"] = train.get("shared_table")  # None: the map's rule
    kwargs["wait_cost"] = train.get("wait_cost")  # None: the configuration's
    if train.get("epsilon_end") is not None:
        hp = replace(hp, epsilon_end=float(train["epsilon_end"]))
    if train.get("exploring_starts") is not None:
        hp = replace(hp, exploring_starts=int(train["exploring_starts"]))
    kwargs["hp"] = hp
    robots = train.get("robots")
    schedule = None
    if scale != 1.0:  # smoke runs: the CLI's default schedule (the fleet's share with a shared table), scaled
        shared, _ = default_table_sharing(layout, hp, robots, kwargs["shared_table"])
        default = default_schedule(layout, "tl-cl", None, robots, shared=fleet_schedule(shared))[0].schedule
        schedule = tuple(max(1, round(e * scale)) for e in default)
    policy, result = train_policy(layout, "tl-cl", schedule, seed=seed, robots=robots, **kwargs)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        policy.save(path)
    # the seconds the policy records (rounded to 3 places), as a kept policy reports them when loaded
    return policy, float(policy.metadata["training_seconds"])


def summarise(runs: list[Run]) -> list[dict[str, Any]]:
    rows = []
    names = [r.layout for r in runs]
    configs = list(dict.fromkeys(r.config for r in runs))
    keys = sorted({(r.layout, r.starts, r.config) for r in runs},
                  key=lambda k: (names.index(k[0]), k[1], configs.index(k[2])))
    for layout, starts, config in keys:
        group = [r for r in runs if r.layout == layout and r.starts == starts and r.config == config]
        succ = [r.success_rate for r in group]
        rows.append({
            "layout": layout, "starts": starts, "config": config, "seeds": len(group), "robots": group[0].robots,
            "max_steps": group[0].max_steps, "eval_max_steps": group[0].eval_max_steps,
            "success_mean": statistics.fmean(succ), "success_min": min(succ), "success_max": max(succ),
            "success_sd": statistics.stdev(succ) if len(succ) > 1 else 0.0,
            "collisions_mean": statistics.fmean(r.collision_rate for r in group),
            "collisions_max": max(r.collision_rate for r in group),
            "truncations_mean": statistics.fmean(r.truncation_rate for r in group),
            "truncations_max": max(r.truncation_rate for r in group),
            "train_seconds_mean": statistics.fmean(r.train_seconds for r in group),
            "loops_broken_mean": statistics.fmean(r.loops_broken for r in group),
            "waits_broken_mean": statistics.fmean(r.waits_broken for r in group),
            "gave_way_mean": statistics.fmean(r.gave_way for r in group),
            "held_back_mean": statistics.fmean(r.held_back for r in group),
        })
    return rows


HEADER = ("layout", "starts", "config", "seeds", "robots", "max steps (train/eval)", "success mean", "min", "max",
          "collisions mean", "max", "truncations mean", "max", "loops broken", "waits broken",
          "gave way", "held back", "train s")


def _cells(row: dict[str, Any]) -> list[str]:
    return [row["layout"], row["starts"], row["config"], str(row["seeds"]), str(row["robots"]),
            f"{row['max_steps']}/{row['eval_max_steps']}",
            f"{row['success_mean']:.3f}", f"{row['success_min']:.3f}", f"{row['success_max']:.3f}",
            f"{row['collisions_mean']:.3f}", f"{row['collisions_max']:.3f}",
            f"{row['truncations_mean']:.3f}", f"{row['truncations_max']:.3f}", f"{row['loops_broken_mean']:.0f}",
            f"{row['waits_broken_mean']:.0f}", f"{row['gave_way_mean']:.0f}", f"{row['held_back_mean']:.0f}",
            f"{row['train_seconds_mean']:.1f}"]


def markdown(rows: list[dict[str, Any]]) -> str:
    lines = ["| " + " | ".join(HEADER) + " |", "|" + " --- |" * len(HEADER)]
    lines += ["| " + " | ".join(_cells(r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def text_table(rows: list[dict[str, Any]]) -> str:
    table = [list(HEADER)] + [_cells(r) for r in rows]
    widths = [max(len(t[k]) for t in table) for k in range(len(HEADER))]
    return "\n".join("  ".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(t, widths, strict=True)))
                     for t in table)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = parser(__doc__)
    ap.add_argument("--layouts", default=",".join(ALL_LAYOUTS),
                    help="comma-separated layout names or files (default: all hard layouts and the default)")
    ap.add_argument("--seeds", type=int, default=5, help="training seeds per layout (seeds 0..N-1)")
    ap.add_argument("--first-seed", type=int, default=0, help="the first training seed (seeds F..F+N-1)")
    ap.add_argument("--episodes-eval", type=int, default=200, help="greedy evaluation episodes per run")
    ap.add_argument("--starts", default="fixed",
                    help="evaluation start cells: fixed, random or fixed,random (random needs evaluator support)")
    ap.add_argument("--max-steps", default=None,
                    help="step limit for training and evaluation: N, or 'map' for warehouse.limits.default_max_steps "
                         "(default: what `warehouse train` uses)")
    add_greedy_play_options(ap)
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the map's tl-cl schedule (smoke runs only)")
    ap.add_argument("--configs", default="tuned",
                    help="comma-separated configurations to train (curricula.experiments.CONFIGS; default: tuned)")
    ap.add_argument("--policies", default=None, metavar="DIR",
                    help="keep trained policies in DIR and load them from there when present (default: train every run)")
    ap.add_argument("--init", choices=("zeros", "heuristic", "dijkstra", "shortest-path"), default=None,
                    help="Q-table initialisation, as `warehouse train --init` (default: the CLI's)")
    ap.add_argument("--shared-table", choices=("on", "off"), default=None,
                    help="one Q-table for all robots (on) or one each (off), as `warehouse train "
                         "--shared-table / --no-shared-table` (default: the CLI's)")
    ap.add_argument("--wait-cost", type=float, default=None,
                    help="reward subtracted per wait in training, as `warehouse train --wait-cost` (default: the CLI's)")
    ap.add_argument("--epsilon-end", type=float, default=None,
                    help="ε at the end of every stage (default: the configuration's, 0.1)")
    ap.add_argument("--exploring-starts", type=int, default=None, metavar="K",
                    help="stage 4: every K-th training episode starts on random cells (default: the configuration's)")
    ap.add_argument("--robots", type=int, default=None,
                    help="robots in stage-4 training, as `warehouse train --robots` (default: the layout's)")
    ap.add_argument("--eval-robots", type=int, default=None,
                    help="robots in the evaluation (default: the policy's, i.e. the training's)")
    ap.add_argument("--out", default="out/hard_layouts", help="folder for runs.csv, summary.csv, summary.md")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap.parse_args(argv)


def add_greedy_play_options(ap: argparse.ArgumentParser, wait_break: int | None = None,
                            give_way: int | None = None, hold_back: int | None = None) -> None:
    """``--loop-break K``, ``--wait-break W``, ``--give-way G``, ``--hold-back H``: the evaluator's rules of
    greedy play (`warehouse.evaluation.evaluate`); `wait_break`, `give_way`, `hold_back`: the defaults (None:
    the evaluator's)."""
    ap.add_argument("--loop-break", type=int, default=None, metavar="K",
                    help="the evaluator's loop-breaking threshold (default: its own; 0: plain greedy play)")
    ap.add_argument("--wait-break", type=int, default=wait_break, metavar="W",
                    help="the evaluator's wait-breaking threshold (default: its own; 0: off)")
    ap.add_argument("--give-way", type=int, default=give_way, metavar="G",
                    help="the evaluator's give-way threshold (default: its own; 0: off)")
    ap.add_argument("--hold-back", type=int, default=hold_back, metavar="H",
                    help="the evaluator's hold-back threshold (default: its own; 0: off)")


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.hard_layouts")
    args = parse_args(argv)
    if args.seeds < 1:
        sys.exit("--seeds: must be at least 1")
    if args.loop_break is not None and args.loop_break < 0:
        sys.exit("--loop-break: must be >= 0")
    if args.wait_break is not None and args.wait_break < 0:
        sys.exit("--wait-break: must be >= 0")
    if args.give_way is not None and args.give_way < 0:
        sys.exit("--give-way: must be >= 0")
    if args.hold_back is not None and args.hold_back < 0:
        sys.exit("--hold-back: must be >= 0")
    if args.scale <= 0:
        sys.exit("--scale: must be positive")
    if args.episodes_eval < 1:
        sys.exit("--episodes-eval: must be at least 1")
    starts = [s.strip() for s in args.starts.split(",") if s.strip()]
    bad = [s for s in starts if s not in STARTS]
    if bad or not starts:
        sys.exit(f"--starts: expected fixed, random or fixed,random, got {args.starts!r}")
    if "random" in starts and not evaluator_supports_random_starts():
        sys.exit("--starts random: warehouse.evaluation.evaluate in this version has no `starts` parameter, "
                 "so random-start evaluation is unavailable; use --starts fixed")
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown or not configs:
        sys.exit(f"--configs: unknown configuration(s) {unknown or args.configs!r} (expected some of {', '.join(CONFIGS)})")
    try:
        layouts = [(n.strip(), read_layout(n.strip())) for n in args.layouts.split(",") if n.strip()]
    except LayoutError as exc:
        sys.exit(str(exc))
    limits: dict[str, int | None] = {}
    for name, lay in layouts:
        if args.max_steps is None:
            limits[name] = None
        elif args.max_steps == "map":
            limits[name] = default_max_steps(lay)
        else:
            try:
                limits[name] = int(args.max_steps)
            except ValueError:
                sys.exit(f"--max-steps: expected a number or 'map', got {args.max_steps!r}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(layouts) * args.seeds * len(configs)
    bar: Any = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True)
    runs: list[Run] = []
    t0 = time.perf_counter()
    for name, lay in layouts:
        seeds = range(args.first_seed, args.first_seed + args.seeds)
        train = {"init": args.init, "robots": args.robots,
                 "shared_table": None if args.shared_table is None else args.shared_table == "on",
                 "wait_cost": args.wait_cost, "epsilon_end": args.epsilon_end,
                 "exploring_starts": args.exploring_starts}
        for seed, config in [(sd, c) for sd in seeds for c in configs]:
            if bar is not None:
                bar.set_description(f"{name} seed {seed} {config}")
            for r in run_one(name, lay, seed, starts, args.episodes_eval, limits[name], args.scale, args.loop_break,
                             config, None if args.policies is None else Path(args.policies), args.wait_break,
                             train, args.eval_robots, args.give_way, args.hold_back):
                runs.append(r)
                msg = (f"{name} seed {seed} {config} ({r.starts} starts, {r.robots} robots, max steps {r.max_steps}): "
                       f"success {r.success_rate:.3f}, collisions {r.collision_rate:.3f}, "
                       f"truncations {r.truncation_rate:.3f}, loops broken {r.loops_broken}, "
                       f"waits broken {r.waits_broken}, gave way {r.gave_way}, held back {r.held_back}, "
                       f"training {r.train_seconds:.1f} s (stage 4 {r.stage4_success:.2f}, tables {r.tables_mib:,.0f} MiB)")
                (bar.write if bar is not None else print)(msg)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    rows = summarise(runs)
    with open(out / "runs.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(Run.__dataclass_fields__))
        w.writeheader()
        for r in runs:
            w.writerow(r.__dict__)
    with open(out / "summary.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    session.write_manifest(out / "runs.csv")
    session.write_manifest(out / "summary.csv")
    scaled = "" if args.scale == 1.0 else f" (schedule scaled by {args.scale})"
    if args.loop_break is not None:
        scaled += f", loop break {args.loop_break}"
    if args.wait_break is not None:
        scaled += f", wait break {args.wait_break}"
    if args.give_way is not None:
        scaled += f", give way {args.give_way}"
    if args.hold_back is not None:
        scaled += f", hold back {args.hold_back}"
    md = (f"tl-cl{scaled}, CLI defaults, {args.seeds} seeds, {args.episodes_eval} greedy evaluation episodes per run\n\n"
          + markdown(rows))
    (out / "summary.md").write_text(md, encoding="utf-8")
    print(text_table(rows))
    print(f"{len(runs)} evaluations in {time.perf_counter() - t0:.0f} s; wrote {out}/runs.csv, summary.csv, summary.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
