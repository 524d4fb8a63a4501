"""Variants of the lifelong stage on the same stage-4 tables: greedy success with fixed and random starts.

    .venv/bin/python -m experiments.lifelong_variants [--layouts default,pockets_21,aisles_31,cross_41,tune_ring_17]
        [--seeds 5] [--first-seed 0] [--variants 0,300,100,300:alpha=0.05] [--episodes-eval 200]
        [--served TICKS] [--out out/lifelong_variants]

For each layout and seed, the strategy's stages 1-4 of tl-cl are trained once, exactly as ``warehouse
train --layout L --seed S`` trains them (tuned, the map's schedule, step limit, table sharing and wait
cost; `curricula.train.train_policy`'s defaults). Then, from a copy of stage 4's tables and of the
training generator as stage 4 left it, each variant runs its lifelong stage, so that variant ``N``
gives the tables of ``warehouse train --lifelong-stage N`` with the stage at the curriculum's α 0.2
(``QLearningConfig.lifelong_alpha`` None, the rule before 0.02), ``N:alpha=0.02`` the tuned default's
(checked by `check_same_as_train`, ``--check``) and variant ``0`` the policy without the stage.

A variant is ``EPISODES`` or ``EPISODES:key=value:...`` with keys ``alpha`` (the stage's learning rate),
``alpha_end`` (α decaying linearly to it over the stage), ``eps_start`` / ``eps_end`` (the stage's ε
schedule), ``entry`` (``transfer``: the 60 %/60 % rule, the default; ``reuse``: stage 4's tables as
they are); ``EPISODES`` may be ``map`` (``ceil(300 x max(1, L / 47))``) or ``ticksN`` (episodes so
that the stage lasts N x L ticks in all). Each policy is evaluated as ``warehouse evaluate`` does
(200 greedy episodes, fixed and random starts, today's greedy play); ``--served TICKS`` also runs
the served ``qtable`` fleet for that many ticks (deliveries per 100 ticks). One line per run, then
mean and min per layout and variant; writes ``runs.csv`` and ``summary.md`` to ``--out``.
"""

from __future__ import annotations

import copy
import math
import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness import Session, parser, read_layout
from curricula.manager import CurriculumManager
from curricula.stages import StageSpec
from curricula.train import default_schedule, default_table_sharing, default_wait_cost, train_policy
from warehouse.core import warm_up
from warehouse.evaluation import evaluate
from warehouse.layout import Layout
from warehouse.lifelong import run_lifelong
from warehouse.limits import longest_route, resolve_max_steps, route_robots
from warehouse.policy import Policy, make_policy
from warehouse.qlearning import QLearningConfig, run_episodes

FIELDS = ("layout", "variant", "seed", "lifelong_episodes", "success_fixed", "success_random",
          "collisions_fixed", "collisions_random", "truncations_fixed", "truncations_random",
          "stage_throughput", "served_qtable", "seconds")
KEYS = {"alpha", "alpha_end", "eps_start", "eps_end", "entry"}


def parse_variant(text: str, layout: Layout, limit: int) -> tuple[int, dict[str, Any]]:
    """(episodes, options) of a variant (module docstring)."""
    head, *rest = text.split(":")
    if head == "map":
        episodes = math.ceil(300 * max(1.0, longest_route(layout).steps / 47))
    elif head.startswith("ticks") and head[5:].isdigit():
        episodes = max(1, round(int(head[5:]) * longest_route(layout).steps / limit))
    elif head.isdigit():
        episodes = int(head)
    else:
        raise SystemExit(f"--variants: {text!r}: expected EPISODES, map or ticksN before the options")
    opts: dict[str, Any] = {}
    for item in rest:
        key, _, value = item.partition("=")
        if key not in KEYS or not value:
            raise SystemExit(f"--variants: {text!r}: unknown option {item!r} (expected {', '.join(sorted(KEYS))})")
        if key == "entry":
            if value not in ("transfer", "reuse"):
                raise SystemExit(f"--variants: {text!r}: entry must be transfer or reuse")
            opts[key] = value
        else:
            opts[key] = float(value)
    return episodes, opts


def stage_hp(hp: QLearningConfig, opts: dict[str, Any]) -> QLearningConfig:
    """The hyperparameters the variant's lifelong stage runs with."""
    names = {"alpha": "alpha", "alpha_end": "alpha_end", "eps_start": "epsilon_start", "eps_end": "epsilon_end"}
    return replace(hp, **{names[k]: v for k, v in opts.items() if k in names})


class Trainer:
    """Stages 1-4 of `warehouse train`'s tl-cl on `layout` and `seed`, then any lifelong stage from them."""

    def __init__(self, layout: Layout, seed: int, schedule: tuple[int, ...] | None = None) -> None:
        hp = QLearningConfig()
        hp, _ = default_table_sharing(layout, hp, None, None)
        hp, _ = default_wait_cost(hp, None)
        self.hp = replace(hp, lifelong_episodes=0, lifelong_alpha=None)  # the variants give the stage's own
        self.layout, self.seed = layout, seed
        self.strategy, _, _ = default_schedule(layout, "tl-cl", schedule, None)
        self.limit, self.limit_source = resolve_max_steps(layout, route_robots(layout, None), None)
        warm_up(None, self.hp.q_dtype)
        self.manager = CurriculumManager(layout, self.hp, max_steps=self.limit, seed=seed)
        self.robots = self.manager.env_config(StageSpec(4, 1, "fresh")).n_robots
        t0 = time.perf_counter()
        self.success: list[float] = []
        last = None
        for last in self.manager.run_stages(self.strategy):  # stages 1-4 (the hp has no lifelong stage)
            self.success.append(last.result.final_success)
        assert last is not None
        self.tables, self.rng, self.dynamic = last.tables, last.rng, last.dynamic
        self.seconds = time.perf_counter() - t0

    def variant(self, episodes: int, opts: dict[str, Any]) -> tuple[Policy, float]:
        """The policy after a lifelong stage of `episodes` with `opts` (0: stage 4's), its final throughput."""
        tables, throughput = self.tables.copy(), 0.0
        if episodes > 0:
            m = self.manager
            spec = StageSpec(4, episodes, opts.get("entry", "transfer"), self.strategy.stages[-1].robots,
                             lifelong=True)
            env = m.env_config(spec)
            rng = copy.deepcopy(self.rng)
            tables = m.enter(spec, tables, self.dynamic)
            table_of = [0 if self.hp.shared_table else i for i in range(env.n_robots)]
            stats = run_episodes(tables, table_of, env, stage_hp(self.hp, opts), episodes, rng)
            throughput = statistics.fmean(s.throughput for s in stats[-10:])
        hp = replace(self.hp, lifelong_episodes=episodes)
        policy = make_policy(tables, self.layout, hp, strategy="tl-cl", schedule=self.strategy.schedule,
                             seed=self.seed, robots=self.robots, humans=None, max_steps=self.limit,
                             max_steps_source=self.limit_source, stage_success=self.success,
                             training_seconds=self.seconds)
        return policy, throughput


def check_same_as_train(layout: Layout, seed: int) -> None:
    """Variants ``300:alpha=0.02`` and ``300`` from the snapshot give the tables of `train_policy` with the
    tuned defaults (``warehouse train``: 300 episodes at `QLearningConfig.lifelong_alpha` 0.02) and with
    ``lifelong_alpha=None`` (the stage at the curriculum's alpha 0.2, the rule before)."""
    trainer = Trainer(layout, seed)
    for opts, hp in (({"alpha": 0.02}, QLearningConfig()), ({}, replace(QLearningConfig(), lifelong_alpha=None))):
        want, _ = train_policy(layout, "tl-cl", seed=seed, hp=hp)
        got, _ = trainer.variant(300, opts)
        same = np.array_equal(want.q_tables, got.q_tables)
        print(f"check: snapshot variant 300 {opts} == train_policy(lifelong_alpha={hp.lifelong_alpha}): {same}",
              flush=True)
        if not same:
            raise SystemExit("check failed")


def main(argv: list[str] | None = None) -> int:
    session = Session(argv, "experiments.lifelong_variants")
    ap = parser(__doc__)
    ap.add_argument("--layouts", default="default,pockets_21,aisles_31,cross_41,tune_ring_17")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--variants", default="0,300")
    ap.add_argument("--episodes-eval", type=int, default=200)
    ap.add_argument("--served", type=int, default=0, metavar="TICKS", help="served qtable ticks (0: skip)")
    ap.add_argument("--check", action="store_true", help="first check the snapshot against train_policy (tune_ring_17, seed 0)")
    ap.add_argument("--out", default="out/lifelong_variants")
    args = ap.parse_args(argv)
    layouts = [(name, read_layout(name)) for name in args.layouts.split(",")]
    variants = {}  # checked before any training
    for name, layout in layouts:
        limit, _ = resolve_max_steps(layout, route_robots(layout, None), None)
        variants[name] = [(label, *parse_variant(label, layout, limit)) for label in args.variants.split(",")]
    if args.check:
        check_same_as_train(read_layout("tune_ring_17"), 0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs: list[dict[str, Any]] = []
    t_all = time.perf_counter()
    for name, layout in layouts:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            trainer = Trainer(layout, seed)
            print(f"{name} seed {seed}: stages 1-4 in {trainer.seconds:.1f} s (step limit {trainer.limit})", flush=True)
            for label, episodes, opts in variants[name]:
                t0 = time.perf_counter()
                policy, throughput = trainer.variant(episodes, opts)
                fixed = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="fixed")
                rand = evaluate(policy, episodes=args.episodes_eval, seed=seed, starts="random")
                served = ""
                if args.served:
                    served = run_lifelong(layout, policy, "qtable", robots=len(layout.robot_starts),
                                          humans=len(layout.human_starts), ticks=args.served,
                                          seed=seed).deliveries_per_100
                row = {"layout": name, "variant": label, "seed": seed, "lifelong_episodes": episodes,
                       "success_fixed": fixed.success_rate, "success_random": rand.success_rate,
                       "collisions_fixed": fixed.collision_rate, "collisions_random": rand.collision_rate,
                       "truncations_fixed": fixed.truncation_rate, "truncations_random": rand.truncation_rate,
                       "stage_throughput": round(throughput, 3), "served_qtable": served,
                       "seconds": round(time.perf_counter() - t0, 1)}
                runs.append(row)
                print(f"  {label} ({episodes} episodes): success fixed {fixed.success_rate:.4f} / random "
                      f"{rand.success_rate:.4f}, collisions {fixed.collision_rate:.4f} / {rand.collision_rate:.4f}"
                      + (f", served {served:.2f}" if served != "" else "") + f" ({row['seconds']} s)", flush=True)
            session.write_csv(out / "runs.csv", runs, FIELDS)  # after every seed: a partial run keeps its rows
    lines = ["| layout | variant | episodes | seeds | success fixed mean (min) | random mean (min) "
             "| collisions fixed / random | served qtable |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in runs:
        groups.setdefault((r["layout"], r["variant"]), []).append(r)
    for (name, label), rs in groups.items():
        sf, sr = [r["success_fixed"] for r in rs], [r["success_random"] for r in rs]
        sv = [float(r["served_qtable"]) for r in rs if r["served_qtable"] != ""]
        episodes = ",".join(sorted({str(r["lifelong_episodes"]) for r in rs}))
        collisions = (f"{statistics.fmean(r['collisions_fixed'] for r in rs):.4f} / "
                      f"{statistics.fmean(r['collisions_random'] for r in rs):.4f}")
        lines.append(f"| {name} | {label} | {episodes} | {len(rs)} | {statistics.fmean(sf):.3f} ({min(sf):.3f}) "
                     f"| {statistics.fmean(sr):.3f} ({min(sr):.3f}) | {collisions} "
                     f"| {f'{statistics.fmean(sv):.2f}' if sv else ''} |")
    md = "\n".join(lines)
    (out / "summary.md").write_text(md + "\n")
    print("\n" + md)
    print(f"{len(runs)} runs in {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
