"""The `warehouse` command line: train, evaluate, experiment, render, serve, demo."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from warehouse.layout import Layout, LayoutError, default_layout, load_layout
from warehouse.policy import PolicyError, load_policy


class UsageError(Exception):
    """A bad command-line value; printed as `warehouse: error: ...` with exit code 2."""


def _episodes(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UsageError(f"--episodes: expected comma-separated integers like 900,1400,1800,1900, got {text!r}") from None
    if not values:
        raise UsageError("--episodes: no episode counts given")
    return values


def _layout(path: str | None) -> Layout:
    return load_layout(path) if path else default_layout()


def _range(text: str) -> list[int]:
    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-", 1))
            return list(range(lo, hi + 1))
        return [int(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(f"--robots: expected a range like 2-7 or a list like 2,4,6, got {text!r}") from None


def _cache(args: argparse.Namespace, out: Path) -> Path | None:
    """Where finished repetitions are kept so a sweep can resume (None with --no-cache)."""
    return None if args.no_cache else Path(args.cache_dir) if args.cache_dir else out / "cache"


def _sweep_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, help="parallel repetitions (default: one per core)")
    p.add_argument("--backend", choices=("process", "ray"), default="process",
                   help="local process pool, or Ray (RAY_ADDRESS or a local Ray)")
    p.add_argument("--cache-dir", help="finished repetitions are cached here (default: OUT/cache)")
    p.add_argument("--no-cache", action="store_true", help="recompute every repetition")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.1f} {unit}" if unit != "B" else f"{int(size)} B"
        size /= 1024
    return f"{n} B"


# ----------------------------------------------------------------------- train
def cmd_train(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from curricula.manager import Progress
    from curricula.stages import make_strategy
    from curricula.train import train_policy
    from warehouse.qlearning import FAITHFUL, QLearningConfig

    layout = _layout(args.layout)
    episodes = _episodes(args.episodes)
    strategy = make_strategy(args.strategy, episodes)  # validates before any work
    hp = FAITHFUL if args.faithful else QLearningConfig()
    if args.shared_table:
        hp = replace(hp, shared_table=True)
    if args.float32:
        hp = replace(hp, q_dtype="float32")
    if args.init is not None:
        value = args.init_value if args.init_value is not None else (100.0 if args.init == "shortest-path" else 50.0)
        hp = replace(hp, init=args.init, init_value=value)
    total = strategy.total_episodes
    bar = tqdm(total=total, unit="ep", disable=args.quiet, dynamic_ncols=True, file=sys.stderr)
    done_before = [0]
    offsets = [sum(strategy.schedule[:k]) for k in range(len(strategy.schedule))]

    def progress(p: Progress) -> None:
        pos = offsets[p.stage_index] + p.episode
        bar.update(pos - done_before[0])
        done_before[0] = pos
        bar.set_description(f"stage {p.stage} ({p.stage_index + 1}/{len(strategy.stages)})")
        bar.set_postfix(episode=f"{p.episode}/{p.episodes}", eps=f"{p.epsilon:.2f}", success=f"{p.moving_success:.2f}")

    policy, result = train_policy(
        layout, args.strategy, episodes, seed=args.seed, robots=args.robots, humans=args.humans,
        max_steps=args.max_steps, hp=hp, on_progress=progress,
        notify=lambda msg: bar.write(msg, file=sys.stderr),
    )
    bar.close()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    size = policy.save(out)
    rate = result.agent_steps / result.wall_seconds if result.wall_seconds else 0.0
    print(f"strategy {args.strategy} ({'faithful' if args.faithful else 'tuned'}), schedule "
          f"{','.join(map(str, strategy.schedule))}, seed {args.seed}, layout {layout.name} ({layout.height}x{layout.width})")
    for k, st in enumerate(result.stages):
        print(f"  stage {k + 1}: env stage {st.spec.stage}, {st.spec.episodes} episodes, {st.robots} robot(s), "
              f"entry {st.spec.entry}, final moving success {st.final_success:.2f}")
    print(f"training: {result.wall_seconds:.2f} s, {result.agent_steps:,} agent-steps ({rate:,.0f}/s)")
    print(f"Q-tables: {policy.q_tables.shape[0]} x {policy.q_tables.shape[1]:,} states x 4 actions, "
          f"{_human_bytes(policy.nbytes)} in memory; policy file {out}: {_human_bytes(size)}")
    return 0


# ----------------------------------------------------------------------- evaluate
def cmd_evaluate(args: argparse.Namespace) -> int:
    from warehouse.evaluation import evaluate

    layout = load_layout(args.layout) if args.layout else None
    policy = load_policy(args.policy, layout)
    start = time.perf_counter()
    ev = evaluate(policy, episodes=args.episodes, seed=args.seed, robots=args.robots, humans=args.humans)
    data = ev.as_dict()
    data["seconds"] = round(time.perf_counter() - start, 3)
    data["policy"] = str(args.policy)
    data["strategy"] = policy.metadata["strategy"]
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(f"{args.episodes} greedy episodes, {ev.robots} robots: success {ev.success_rate:.3f} "
              f"(every robot: {ev.episode_success_rate:.3f}), collisions {ev.collision_rate:.3f}, "
              f"truncations {ev.truncation_rate:.3f}, mean steps {ev.mean_steps:.1f}")
    return 0


# ----------------------------------------------------------------------- experiment
def _run_repetitions(
    args: argparse.Namespace, configs: list[str], strategies: list[str] | None, name: str, reps: list[Any] | None = None
) -> int:
    """Shared by `table12` and `ablation`: run the sweep, write NAME.csv and NAME.md, print the table."""
    from tqdm import tqdm

    from curricula.experiments import (
        markdown_table,
        plot_curves,
        run_all,
        summarise,
        table12_repetitions,
        write_csv,
    )
    from curricula.stages import STRATEGY_NAMES

    if args.seeds < 1:
        raise UsageError(f"--seeds: must be at least 1, got {args.seeds}")
    if reps is None:
        reps = table12_repetitions(args.seeds, configs, scale=args.scale, strategies=strategies or STRATEGY_NAMES)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=len(reps), unit="run", disable=args.quiet, file=sys.stderr) as bar:
        results = run_all(reps, workers=args.workers, on_done=lambda r: bar.update(1), backend=args.backend,
                          cache_dir=_cache(args, out))
    md = markdown_table(summarise(results))
    write_csv(out / f"{name}.csv", results)
    (out / f"{name}.md").write_text(md)
    written = [f"{name}.csv", f"{name}.md"]
    if strategies is None:  # every strategy: learning curves like Figs. 46/48
        for config in configs:
            plot_curves(out / f"learning_curves_{config}.png", results, config)
            written.append(f"learning_curves_{config}.png")
    print(md)
    print(f"wrote {', '.join(str(out / w) for w in written)}")
    return 0


def cmd_grid(args: argparse.Namespace) -> int:
    from curricula.experiments import grid_repetitions

    grid: dict[str, list[float]] = {}
    for flag, key in (("alpha", "alpha"), ("epsilon_end", "epsilon_end"), ("gamma", "gamma"), ("alpha_end", "alpha_end")):
        text = getattr(args, flag)
        if text:
            try:
                grid[key] = [float(x) for x in text.split(",")]
            except ValueError:
                raise UsageError(f"--{flag.replace('_', '-')}: expected comma-separated numbers, got {text!r}") from None
    if not grid:
        raise UsageError("give at least one of --alpha, --epsilon-end, --gamma, --alpha-end")
    reps = grid_repetitions(grid, args.seeds, args.strategy, args.scale)
    return _run_repetitions(args, list(dict.fromkeys(r.config for r in reps)), [args.strategy], "grid", reps)


def cmd_table12(args: argparse.Namespace) -> int:
    configs = ["tuned", "faithful"] if args.config == "both" else [args.config]
    return _run_repetitions(args, configs, None, "table12")


def cmd_ablation(args: argparse.Namespace) -> int:
    from curricula.experiments import ABLATIONS

    return _run_repetitions(args, list(ABLATIONS), ["tl-cl"], "ablation")


def cmd_scalability(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from curricula import scalability as sc
    from curricula.sweeps import run_sweep

    robots = _range(args.robots)
    if any(n < 1 for n in robots):
        raise UsageError(f"--robots: every count must be at least 1, got {args.robots}")
    if args.reps < 1 or args.deliveries < 1:
        raise UsageError("--reps and --deliveries: must be at least 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = sc.scalability_runs(robots, [m.strip() for m in args.methods.split(",") if m.strip()], args.reps,
                               args.deliveries, policy_dir=str(out / "policies"), via_service=args.via_service or "",
                               scale=args.scale)
    workers = 1 if args.via_service else args.workers
    with tqdm(total=len(runs), unit="run", disable=args.quiet, file=sys.stderr) as bar:
        results = run_sweep(sc.run_scalability, runs, sc.ScalabilityResult, backend=args.backend, workers=workers,
                            cache_dir=_cache(args, out), on_done=lambda r: bar.update(1))
    rows = sc.summarise(results)
    md = sc.markdown(rows)
    sc.write_csv(out / "scalability.csv", results)
    (out / "scalability.md").write_text(md)
    sc.plot(out / "scalability.png", rows)
    print(md)
    print(f"wrote {out / 'scalability.csv'}, {out / 'scalability.md'} and {out / 'scalability.png'}")
    return 0


# ----------------------------------------------------------------------- render
def cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from warehouse.qlearning import run_episodes
    from warehouse.render import frame_rgb, save_gif, save_png
    from warehouse.sim import WarehouseConfig

    policy = load_policy(args.policy)
    env = WarehouseConfig(layout=policy.layout, stage=4, robots=args.robots or int(policy.metadata["robots"]),
                          max_steps=int(policy.metadata.get("max_steps", 200)))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames: list[np.ndarray] = []
    stats = run_episodes(
        policy.q_tables.copy(), [i % len(policy.q_tables) for i in range(env.n_robots)], env,
        policy.hyperparameters, 1, np.random.default_rng([2, args.seed]), learn=False,
        on_tick=lambda sim: frames.append(frame_rgb(sim, args.cell_px)),
    )
    if out.suffix.lower() == ".gif":
        save_gif(out, frames, fps=args.fps)
        what = f"{len(frames)} frames"
    else:
        save_png(out, frames[min(args.frame, len(frames) - 1)])
        what = "1 frame"
    s = stats[0]
    print(f"wrote {out} ({what}); episode: {s.steps} ticks, success {sum(s.success)}/{len(s.success)} robots")
    return 0


# ----------------------------------------------------------------------- serve / demo
def cmd_serve(args: argparse.Namespace) -> int:
    from api.server import serve

    serve(host=args.host, port=args.port, database_url=args.database_url)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from warehouse.demo import main as demo_main

    return demo_main(policy_path=args.policy, out_dir=args.out)


# ----------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from curricula.stages import STRATEGY_NAMES

    p = argparse.ArgumentParser(prog="warehouse", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    t = sub.add_parser("train", help="train Q-tables with a curriculum strategy and write a policy file")
    t.add_argument("--layout", help="layout file (default: the built-in 21x21 warehouse)")
    t.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES)
    t.add_argument("--episodes", help="episodes per stage, comma-separated (default: the thesis schedule)")
    t.add_argument("--robots", type=int, help="robots in stage 4 (default: the layout's robot start cells)")
    t.add_argument("--humans", type=int, help="humans from stage 3 (default: the layout's human start cells)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--max-steps", type=int, default=200, help="steps per episode before truncation")
    t.add_argument("--faithful", action="store_true", help="the literal thesis configuration (see README)")
    t.add_argument("--float32", action="store_true", help="keep the Q-tables as float32 (half the memory)")
    t.add_argument("--shared-table", action="store_true", help="one Q-table shared by all robots")
    t.add_argument("--init", choices=("zeros", "heuristic", "dijkstra", "shortest-path"),
                   help="Q-table initialisation of the first stage (default: zeros)")
    t.add_argument("--init-value", type=float,
                   help="value of the initialised action (heuristic/dijkstra, default 50) or of the goal (shortest-path, default 100)")
    t.add_argument("--out", required=True, help="policy file to write (.npz)")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("evaluate", help="greedy evaluation of a policy on unseen episodes")
    e.add_argument("policy")
    e.add_argument("--episodes", type=int, default=200)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--robots", type=int)
    e.add_argument("--humans", type=int)
    e.add_argument("--layout", help="check the policy against this layout file")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_evaluate)

    x = sub.add_parser("experiment", help="thesis experiments")
    xs = x.add_subparsers(dest="experiment", required=True)
    t12 = xs.add_parser("table12", help="all six strategies of thesis Table 12 over N seeds")
    t12.add_argument("--seeds", type=int, default=5)
    t12.add_argument("--out", default="out/table12")
    t12.add_argument("--config", choices=("both", "tuned", "faithful"), default="both")
    t12.add_argument("--scale", type=float, default=1.0, help="multiply every schedule (smoke runs)")
    _sweep_options(t12)
    t12.set_defaults(func=cmd_table12)

    ab = xs.add_parser("ablation", help="tl-cl with each tuned choice undone in turn, over N seeds")
    ab.add_argument("--seeds", type=int, default=5)
    ab.add_argument("--out", default="out/ablation")
    ab.add_argument("--scale", type=float, default=1.0)
    _sweep_options(ab)
    ab.set_defaults(func=cmd_ablation)

    gr = xs.add_parser("grid", help="a hyperparameter grid (appendix A.1): every combination over N seeds")
    gr.add_argument("--alpha", help="learning rates, e.g. 0.1,0.2,0.5")
    gr.add_argument("--alpha-end", dest="alpha_end", help="final learning rates (linear α decay)")
    gr.add_argument("--epsilon-end", dest="epsilon_end", help="final ε values, e.g. 0.05,0.1,0.2")
    gr.add_argument("--gamma", help="discount factors")
    gr.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES)
    gr.add_argument("--seeds", type=int, default=5)
    gr.add_argument("--out", default="out/grid")
    gr.add_argument("--scale", type=float, default=1.0)
    _sweep_options(gr)
    gr.set_defaults(func=cmd_grid)

    sc = xs.add_parser("scalability", help="2-7 robots deliver 10 objects: CL vs TL+CL vs the baseline planner")
    sc.add_argument("--robots", default="2-7", help="a range like 2-7 or a list like 2,4,6")
    sc.add_argument("--deliveries", type=int, default=10)
    sc.add_argument("--reps", type=int, default=15)
    sc.add_argument("--methods", default="cl,tl-cl,baseline")
    sc.add_argument("--out", default="out/scalability")
    sc.add_argument("--via-service", metavar="URL", help="run the deliveries through a running service")
    sc.add_argument("--scale", type=float, default=1.0, help="multiply the training schedule (smoke runs)")
    _sweep_options(sc)
    sc.set_defaults(func=cmd_scalability)

    r = sub.add_parser("render", help="render a greedy episode of a policy: PNG frame or GIF")
    r.add_argument("policy")
    r.add_argument("--out", required=True, help="FILE.png or FILE.gif")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--robots", type=int)
    r.add_argument("--frame", type=int, default=0, help="which tick a PNG shows")
    r.add_argument("--fps", type=int, default=8)
    r.add_argument("--cell-px", type=int, default=16)
    r.set_defaults(func=cmd_render)

    s = sub.add_parser("serve", help="run the delivery service (uvicorn)")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--database-url", help="SQLAlchemy URL (default: WAREHOUSE_DATABASE_URL or embedded SQLite)")
    s.set_defaults(func=cmd_serve)

    d = sub.add_parser("demo", help="train (or reuse), serve, and run 10 deliveries through the client")
    d.add_argument("--policy", help="use this policy file instead of training")
    d.add_argument("--out", default="out/demo")
    d.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc: int = args.func(args)
        return rc
    except (UsageError, LayoutError, PolicyError, ValueError) as exc:
        print(f"warehouse {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
