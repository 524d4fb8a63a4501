"""The `warehouse` command line: train, evaluate, experiment, render, layout, serve, demo.

Importing this module is cheap (no numpy, no matplotlib, no service code): every
subcommand imports what it needs when it runs, so `warehouse --help` is fast.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from warehouse.layout import Layout

# The strategies of thesis Table 12 (curricula.stages.STRATEGY_NAMES, kept here so --help imports nothing).
STRATEGIES: dict[str, str] = {
    "tl-cl": "curriculum (1 robot on empty floor; + shelves; + humans; all robots) with transfer "
             "between stages (thesis best: 900,1400,1800,1900 episodes)",
    "tl": "transfer only: 1 robot among shelves and humans, then transfer to all robots (4000,2000)",
    "cl-homogeneous": "the four curriculum stages, equal lengths, each reusing the previous table (1500 x4)",
    "cl-increasing": "the four stages, growing lengths, table reused as it is (900,1400,1800,1900)",
    "cl-decreasing": "the four stages, shrinking lengths, table reused (1900,1800,1400,900)",
    "rl": "plain Q-learning on the full task from zero tables (6000)",
}
STRATEGY_NAMES = tuple(STRATEGIES)


def _strategy_help() -> str:
    return "strategies:\n" + "\n".join(f"  {name:<15} {text}" for name, text in STRATEGIES.items())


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
    from warehouse.layout import default_layout, load_layout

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
                   help="local process pool, or Ray (RAY_ADDRESS or a local Ray; needs the [ray] extra)")
    p.add_argument("--cache-dir", help="finished repetitions are cached here (default: OUT/cache)")
    p.add_argument("--no-cache", action="store_true", help="recompute every repetition")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def _check_backend(args: argparse.Namespace) -> None:
    """Refuse --backend ray before any work when Ray cannot be imported."""
    if getattr(args, "backend", "process") == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UsageError("--backend ray: Ray is not installed (pip install -e '.[ray]', or use --backend process)") from None


def _counter(args: argparse.Namespace, total: int, unit: str) -> Any:
    """A progress bar on a terminal; redirected, one line per finished item (nothing with --quiet)."""
    from tqdm import tqdm

    if args.quiet or sys.stderr.isatty():
        return tqdm(total=total, unit=unit, disable=args.quiet, file=sys.stderr)
    return _LineCounter(total, unit)


class _LineCounter:
    """tqdm's `update`/`close` for a redirected stderr: plain lines, no carriage returns."""

    def __init__(self, total: int, unit: str) -> None:
        self.total, self.unit, self.n, self.start = total, unit, 0, time.monotonic()

    def update(self, k: int = 1) -> None:
        self.n += k
        print(f"{self.n}/{self.total} {self.unit}s done ({time.monotonic() - self.start:.0f} s)",
              file=sys.stderr, flush=True)

    def close(self) -> None:
        pass

    def __enter__(self) -> _LineCounter:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.1f} {unit}" if unit != "B" else f"{int(size)} B"
        size /= 1024
    return f"{n} B"


# ----------------------------------------------------------------------- train
def cmd_train(args: argparse.Namespace) -> int:
    from curricula.train import (
        default_lifelong_stage,
        default_schedule,
        default_table_sharing,
        default_wait_cost,
        train_policy,
    )
    from warehouse.limits import longest_route, route_robots
    from warehouse.qlearning import FAITHFUL, TUNED, TUNED4

    layout = _layout(args.layout)
    episodes = _episodes(args.episodes)
    strategy, schedule_source, _ = default_schedule(layout, args.strategy, episodes, args.robots)  # validates first
    if args.faithful and args.config not in (None, "faithful"):
        raise UsageError(f"--faithful: conflicts with --config {args.config}")
    config = "faithful" if args.faithful else (args.config or "tuned")
    hp = {"tuned": TUNED, "tuned4": TUNED4, "faithful": FAITHFUL}[config]
    if args.float32:
        hp = replace(hp, q_dtype="float32")
    if args.init is not None:
        value = args.init_value if args.init_value is not None else (100.0 if args.init == "shortest-path" else 50.0)
        hp = replace(hp, init=args.init, init_value=value)
    if args.lifelong_stage is not None and args.lifelong_stage < 0:
        raise UsageError(f"--lifelong-stage: must be >= 0 episodes, got {args.lifelong_stage}")
    _check_writable(Path(args.out))
    if args.max_steps is not None and args.max_steps < 1:
        raise UsageError(f"--max-steps: must be at least 1, got {args.max_steps}")
    shared_hp, sharing = default_table_sharing(layout, hp, args.robots, args.shared_table)
    tables = "one shared table" if shared_hp.shared_table else "one table per robot"
    if args.wait_cost is not None and args.wait_cost < 0:
        raise UsageError(f"--wait-cost: must be >= 0, got {args.wait_cost}")
    wait_hp, wait_source = default_wait_cost(shared_hp, args.wait_cost)
    waits = f", wait cost {wait_hp.wait_cost:g} ({wait_source})" if wait_hp.wait else ""
    lifelong_hp, lifelong_source = default_lifelong_stage(layout, wait_hp, args.robots, args.lifelong_stage)
    n_lifelong = lifelong_hp.lifelong_episodes or 0
    if not args.quiet:
        print(f"schedule {','.join(map(str, strategy.schedule))} ({schedule_source}), init {hp.init}"
              f"{' (--init)' if args.init else ' (default)'}, {tables} ({sharing}){waits}, "
              f"{_lifelong_text(n_lifelong, lifelong_source, hp.lifelong_alpha)}", file=sys.stderr, flush=True)
    schedule = strategy.schedule + ((n_lifelong,) if n_lifelong and strategy.stages[-1].stage == 4 else ())
    progress = _train_progress(args, schedule)
    policy, result = train_policy(
        layout, args.strategy, episodes, seed=args.seed, robots=args.robots, humans=args.humans,
        max_steps=args.max_steps, hp=hp, on_progress=progress,
        notify=lambda msg: print(msg, file=sys.stderr, flush=True), init_source="--init" if args.init else "default",
        shared_table=args.shared_table, wait_cost=args.wait_cost, lifelong_episodes=args.lifelong_stage,
    )
    progress.close()
    out = Path(args.out)
    size = policy.save(out)
    rate = result.agent_steps / result.wall_seconds if result.wall_seconds else 0.0
    meta = policy.metadata
    waits = f", wait cost {meta['wait_cost']:g} ({meta['wait_cost_source']})" if policy.wait else ""
    print(f"strategy {args.strategy} ({config}), schedule "
          f"{','.join(map(str, strategy.schedule))} ({schedule_source}), init {hp.init} "
          f"({meta['init_source']}), {tables} ({meta['shared_table_source']}){waits}, "
          f"{_lifelong_text(policy.hyperparameters.lifelong_episodes or 0, meta['lifelong_stage_source'], policy.hyperparameters.lifelong_alpha)}, "
          f"seed {args.seed}, layout {layout.name} ({layout.height}x{layout.width})")
    for k, st in enumerate(result.stages):
        measure = (f"final moving throughput {st.final_throughput:.2f} deliveries per 100 ticks" if st.spec.lifelong
                   else f"final moving success {st.final_success:.2f}")
        print(f"  stage {k + 1}: env stage {st.spec.stage}{' lifelong' if st.spec.lifelong else ''}, "
              f"{st.spec.episodes} episodes, {st.robots} robot(s), entry {st.spec.entry}, {measure}")
    print(f"max steps {policy.metadata['max_steps']} ({policy.metadata['max_steps_source']}"
          + (f", L = {longest_route(layout, route_robots(layout, args.robots)).steps}"
             if args.max_steps is None else "") + ")")
    print(f"training: {result.wall_seconds:.2f} s, {result.agent_steps:,} agent-steps ({rate:,.0f}/s)")
    print(f"Q-tables: {policy.q_tables.shape[0]} x {policy.q_tables.shape[1]:,} states x {policy.n_actions} actions"
          f"{' (the moves and a wait)' if policy.wait else ''}, "
          f"{_human_bytes(policy.nbytes)} in memory; policy file {out}: {_human_bytes(size)}")
    return 0


def _lifelong_text(episodes: int, source: str, alpha: float | None = None) -> str:
    """The lifelong stage as `warehouse train` prints it: its episodes (or off), its own learning rate
    (`QLearningConfig.lifelong_alpha`, when set) and where the episodes came from."""
    if not episodes:
        return f"no lifelong stage ({source})"
    return f"lifelong stage {episodes} episodes{'' if alpha is None else f' at alpha {alpha:g}'} ({source})"


class _TrainProgress:
    """Training progress: a tqdm bar on a terminal; redirected, one line per finished stage."""

    def __init__(self, schedule: tuple[int, ...], quiet: bool, tty: bool) -> None:
        self.schedule = schedule
        self.offsets = [sum(schedule[:k]) for k in range(len(schedule))]
        self.done = 0
        self.quiet, self.tty = quiet, tty
        self.start = time.monotonic()
        self.bar: Any = None
        if tty and not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=sum(schedule), unit="ep", dynamic_ncols=True, file=sys.stderr)

    def __call__(self, p: Any) -> None:
        n = len(self.schedule)
        if self.bar is not None:
            pos = self.offsets[p.stage_index] + p.episode
            self.bar.update(pos - self.done)
            self.done = pos
            self.bar.set_description(f"stage {p.stage} ({p.stage_index + 1}/{n})")
            shown = ({"per100": f"{p.moving_throughput:.2f}"} if p.lifelong
                     else {"success": f"{p.moving_success:.2f}"})
            self.bar.set_postfix(episode=f"{p.episode}/{p.episodes}", eps=f"{p.epsilon:.2f}", **shown)
        elif not self.quiet and p.episode == p.episodes:
            measure = (f"moving throughput {p.moving_throughput:.2f} per 100 ticks" if p.lifelong
                       else f"moving success {p.moving_success:.2f}")
            print(f"stage {p.stage_index + 1}/{n} (env stage {p.stage}{' lifelong' if p.lifelong else ''}): "
                  f"{p.episodes} episodes done, epsilon {p.epsilon:.2f}, {measure}, "
                  f"{time.monotonic() - self.start:.1f} s", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _train_progress(args: argparse.Namespace, schedule: tuple[int, ...]) -> _TrainProgress:
    return _TrainProgress(schedule, args.quiet, sys.stderr.isatty())


def _check_writable(out: Path) -> None:
    """Refuse an output path that cannot be written, before the work that would fill it."""
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out: cannot create the folder {parent}: {exc.strerror}") from None
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder, expected a file name")
    existed = out.exists()
    try:
        with open(out, "ab"):
            pass
    except OSError as exc:
        raise UsageError(f"--out: cannot write {out}: {exc.strerror}") from None
    if not existed:
        out.unlink()


# ----------------------------------------------------------------------- evaluate
def cmd_evaluate(args: argparse.Namespace) -> int:
    if args.lifelong is not None:
        return _evaluate_lifelong(args)
    from warehouse.evaluation import (
        GIVE_WAY_TICKS,
        HOLD_BACK_TICKS,
        WAIT_BREAK_TICKS,
        default_loop_break,
        evaluate,
    )
    from warehouse.layout import load_layout
    from warehouse.policy import load_policy
    from warehouse.rules import GreedyRules

    if args.planner is not None:
        raise UsageError("--planner: only with --lifelong (episodic evaluation plays the policy's greedy moves)")
    if args.policy is None:
        raise UsageError("policy: give a policy file (.npz) from `warehouse train` (only --lifelong with "
                         "--planner pibt or baseline runs without one)")
    episodes = 200 if args.episodes is None else args.episodes
    starts: Literal["fixed", "random"] = "fixed" if args.starts is None else args.starts
    wait_break = WAIT_BREAK_TICKS if args.wait_break is None else args.wait_break
    give_way = GIVE_WAY_TICKS if args.give_way is None else args.give_way
    hold_back = HOLD_BACK_TICKS if args.hold_back is None else args.hold_back
    if episodes < 1:
        raise UsageError(f"--episodes: must be at least 1, got {episodes}")
    layout = load_layout(args.layout) if args.layout else None
    policy = load_policy(args.policy, layout)
    loop_break = default_loop_break(policy) if args.loop_break is None else args.loop_break
    start = time.perf_counter()
    if args.max_steps is not None and args.max_steps < 1:
        raise UsageError(f"--max-steps: must be at least 1, got {args.max_steps}")
    if loop_break < 0:
        raise UsageError(f"--loop-break: must be >= 0, got {loop_break}")
    if wait_break < 0:
        raise UsageError(f"--wait-break: must be >= 0, got {wait_break}")
    if give_way < 0:
        raise UsageError(f"--give-way: must be >= 0, got {give_way}")
    if hold_back < 0:
        raise UsageError(f"--hold-back: must be >= 0, got {hold_back}")
    ev = evaluate(policy, episodes=episodes, seed=args.seed, robots=args.robots, humans=args.humans,
                  starts=starts, max_steps=args.max_steps,
                  rules=GreedyRules(loop_break=loop_break, wait_break=wait_break, give_way=give_way, hold_back=hold_back))
    return _print_evaluation(args, ev.as_dict(), start, policy,
                             f"{episodes} greedy episodes, {ev.robots} robots: success {ev.success_rate:.3f} "
                             f"(every robot: {ev.episode_success_rate:.3f}), collisions {ev.collision_rate:.3f}, "
                             f"truncations {ev.truncation_rate:.3f}, mean steps {ev.mean_steps:.1f}; {ev.starts} "
                             f"starts, max steps {ev.max_steps} ({ev.max_steps_source}), loops broken "
                             f"{ev.loops_broken}, waits broken {ev.waits_broken}, gave way {ev.gave_way}, "
                             f"held back {ev.held_back}")


def _print_evaluation(args: argparse.Namespace, data: dict[str, Any], start: float, policy: Any, line: str) -> int:
    """`warehouse evaluate`'s output: `data` with the seconds since `start`, the policy file and its
    strategy, as JSON with ``--json``, else the one `line`."""
    data["seconds"] = round(time.perf_counter() - start, 3)
    data["policy"] = None if args.policy is None else str(args.policy)
    data["strategy"] = None if policy is None else policy.metadata["strategy"]
    print(json.dumps(data, indent=2) if args.json else line)
    return 0


def _evaluate_lifelong(args: argparse.Namespace) -> int:
    """`warehouse evaluate --lifelong TICKS`: throughput of the served fleet (`warehouse.lifelong`)."""
    for flag, value in (("--episodes", args.episodes), ("--starts", args.starts), ("--max-steps", args.max_steps),
                        ("--loop-break", args.loop_break), ("--wait-break", args.wait_break),
                        ("--give-way", args.give_way), ("--hold-back", args.hold_back)):
        if value is not None:
            raise UsageError(f"{flag}: not used with --lifelong (robots start on their start cells and take "
                             "tasks until the last tick)")
    if args.lifelong < 1:
        raise UsageError(f"--lifelong: must be at least 1 tick, got {args.lifelong}")
    planner = args.planner or "qtable"
    from warehouse.fleet import NEEDS_POLICY
    from warehouse.layout import load_layout
    from warehouse.lifelong import check_fleet, run_lifelong
    from warehouse.policy import load_policy

    layout = load_layout(args.layout) if args.layout else None
    if args.policy is None and planner in NEEDS_POLICY:
        raise UsageError(f"policy: the {planner} planner needs a policy file (.npz) from `warehouse train` "
                         "(pibt and baseline run without one, on --layout)")
    policy = load_policy(args.policy, layout) if args.policy is not None else None
    if policy is not None:
        layout = policy.layout
    if layout is None:
        layout = _layout(None)
    robots = len(layout.robot_starts) if args.robots is None else args.robots
    humans = len(layout.human_starts) if args.humans is None else args.humans
    check_fleet(layout, planner, policy, robots, humans, args.lifelong)  # before any work
    bar: Any = None
    if sys.stderr.isatty() and not args.json:
        from tqdm import tqdm

        bar = tqdm(total=args.lifelong, unit="tick", dynamic_ncols=True, file=sys.stderr, desc=planner)
    start = time.perf_counter()
    try:
        res = run_lifelong(layout, policy, planner, robots=robots, humans=humans, ticks=args.lifelong,
                           seed=args.seed, on_tick=(lambda t: bar.update(1)) if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    return _print_evaluation(args, res.as_dict(), start, policy,
                             f"{res.ticks} lifelong ticks, {res.robots} robots, {res.humans} humans, planner "
                             f"{planner}: {res.deliveries_per_100:.2f} deliveries per 100 ticks ({res.deliveries} "
                             f"deliveries, {res.completed} tasks completed, {res.requeued} re-queued, {res.failed} "
                             f"failed), collisions {res.collisions}, planning {res.ms_per_tick:.2f} ms per tick "
                             f"(p95 {res.ms_per_tick_p95:.2f}, max {res.ms_per_tick_max:.2f})")


# ----------------------------------------------------------------------- experiment
def _run_repetitions(
    args: argparse.Namespace, configs: list[str], strategies: list[str] | None, name: str, reps: list[Any] | None = None
) -> int:
    """Shared by `table12` and `ablation`: run the sweep, write NAME.csv and NAME.md, print the table."""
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
    _check_backend(args)
    note = ""
    if reps is None:
        layout = _experiment_layout(args)
        reps = table12_repetitions(args.seeds, configs, scale=args.scale, strategies=strategies or STRATEGY_NAMES,
                                   layout=layout)
        note = _layout_note(layout, reps, args.scale)
        if not getattr(args, "quiet", False):
            print(note, file=sys.stderr, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with _counter(args, len(reps), "run") as bar:
        results = run_all(reps, workers=args.workers, on_done=lambda r: bar.update(1), backend=args.backend,
                          cache_dir=_cache(args, out))
    md = markdown_table(summarise(results))
    if reps and reps[0].layout != "default":  # the default layout's table stays as it always was
        md = note + "\n\n" + md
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


def _experiment_layout(args: argparse.Namespace) -> Layout:
    """`--layout` of table12 / ablation: a built-in name or a file (`warehouse.layout.resolve_layout`)."""
    from warehouse.layout import resolve_layout

    return resolve_layout(getattr(args, "layout", None))


def _layout_note(layout: Layout, reps: list[Any], scale: float) -> str:
    """One line: the layout, its longest route, the schedule rule and the step limit the runs train with."""
    from curricula.train import default_schedule
    from warehouse.limits import longest_route, resolve_max_steps

    route = longest_route(layout).steps
    limit, source = resolve_max_steps(layout, None, None)
    _, schedule_source, factor = default_schedule(layout, "tl-cl")
    scaled = f", then x{scale:g} (--scale)" if scale != 1.0 else ""
    tlcl = next((r.episodes for r in reps if r.strategy == "tl-cl"), reps[0].episodes if reps else ())
    return (f"layout {layout.name} ({layout.height}x{layout.width}, {len(layout.robot_starts)} robots, "
            f"{len(layout.human_starts)} humans), L = {route}; schedules: thesis x{factor:.2f} ({schedule_source})"
            f"{scaled}, tl-cl {','.join(map(str, tlcl))}; max steps {limit} ({source})")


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
    from curricula.experiments import parse_configs

    try:
        configs = parse_configs(args.config)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return _run_repetitions(args, configs, None, "table12")


def cmd_ablation(args: argparse.Namespace) -> int:
    from curricula.experiments import ABLATIONS

    return _run_repetitions(args, list(ABLATIONS), ["tl-cl"], "ablation")


def cmd_scalability(args: argparse.Namespace) -> int:
    from curricula import scalability as sc
    from curricula.sweeps import run_sweep

    robots = _range(args.robots)
    if any(n < 1 for n in robots):
        raise UsageError(f"--robots: every count must be at least 1, got {args.robots}")
    if args.reps < 1 or args.deliveries < 1:
        raise UsageError("--reps and --deliveries: must be at least 1")
    _check_backend(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = sc.scalability_runs(robots, [m.strip() for m in args.methods.split(",") if m.strip()], args.reps,
                               args.deliveries, policy_dir=str(out / "policies"), via_service=args.via_service or "",
                               scale=args.scale)
    workers = 1 if args.via_service else args.workers
    with _counter(args, len(runs), "run") as bar:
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
IMAGE_SUFFIXES = {".png": "PNG", ".gif": "GIF", ".jpg": "JPEG", ".jpeg": "JPEG"}


def cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from warehouse.policy import load_policy
    from warehouse.qlearning import run_episodes
    from warehouse.render import frame_picture, save_gif, save_image
    from warehouse.sim import WarehouseConfig

    out = Path(args.out)
    kind = IMAGE_SUFFIXES.get(out.suffix.lower())
    if kind is None:
        raise UsageError(f"--out: expected a .png, .jpg or .gif file name, got {out.name!r}")
    if args.frame < 0:
        raise UsageError(f"--frame: must be 0 or more, got {args.frame}")
    if args.cell_px < 4:
        raise UsageError(f"--cell-px: must be at least 4, got {args.cell_px}")
    if args.fps <= 0:
        raise UsageError(f"--fps: must be positive, got {args.fps}")
    _check_writable(out)
    policy = load_policy(args.policy)
    env = WarehouseConfig(layout=policy.layout, stage=4, robots=args.robots or int(policy.metadata["robots"]),
                          max_steps=int(policy.metadata.get("max_steps", 200)), wait=policy.wait)
    frames: list[np.ndarray] = []
    stats = run_episodes(
        policy.q_tables.copy(), [i % len(policy.q_tables) for i in range(env.n_robots)], env,
        policy.hyperparameters, 1, np.random.default_rng([2, args.seed]), learn=False,
        on_tick=lambda sim: frames.append(frame_picture(sim, args.cell_px)),
    )
    if kind == "GIF":
        save_gif(out, frames, fps=args.fps)
        what = f"{len(frames)} frames"
    else:
        if args.frame >= len(frames):
            raise UsageError(f"--frame: this episode has {len(frames)} frames (0 to {len(frames) - 1}), "
                             f"got {args.frame}")
        save_image(out, frames[args.frame])
        what = f"frame {args.frame} of {len(frames)}"
    s = stats[0]
    print(f"wrote {out} ({what}); episode: {s.steps} ticks, success {sum(s.success)}/{len(s.success)} robots")
    return 0


# ----------------------------------------------------------------------- layout
def _map_placement(args: argparse.Namespace) -> Any:
    from warehouse.movingai import MapPlacement

    return MapPlacement(desks=args.desks, goals=args.goals, robots=args.robots, humans=args.humans,
                        seed=args.seed, desk_side=args.desk_side)


def _read_any_layout(args: argparse.Namespace) -> Layout:
    """A layout file, or a MovingAI .map placed with the command's placement options."""
    from warehouse.layout import load_layout

    path = args.file
    if path.lower().endswith(".map"):
        from warehouse.movingai import load_map_layout

        return load_map_layout(path, _map_placement(args), scen=args.scen)
    if args.scen:
        raise UsageError("--scen: only with a .map file")
    return load_layout(path)


def _summary(layout: Layout) -> str:
    free = layout.n_cells - len(layout.shelves)
    return (f"{layout.name}: {layout.height} rows x {layout.width} columns, {len(layout.shelves)} shelf cells, "
            f"{free} free; {len(layout.desks)} desks, {len(layout.goals)} goals, "
            f"{len(layout.robot_starts)} robot starts, {len(layout.human_starts)} human starts; "
            f"sha256 {layout.sha256[:12]}")


def cmd_layout_check(args: argparse.Namespace) -> int:
    layout = _read_any_layout(args)
    print(f"ok: {_summary(layout)}")
    return 0


def cmd_layout_show(args: argparse.Namespace) -> int:
    from warehouse.layout import LEGEND

    layout = _read_any_layout(args)
    print(layout.text)
    print(_summary(layout))
    print("legend: " + ", ".join(f"{k} {v}" for k, v in LEGEND.items()))
    return 0


def _write_text(out: str | None, text: str) -> None:
    if out is None:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
        return
    path = Path(out)
    _check_writable(path)
    path.write_text(text if text.endswith("\n") else text + "\n", encoding="utf-8")


def cmd_layout_generate(args: argparse.Namespace) -> int:
    from warehouse.layout import generate_layout

    layout = generate_layout(args.width, args.height, desks=args.desks, goals=args.goals, robots=args.robots,
                             humans=args.humans, shelf_length=args.shelf_length, seed=args.seed)
    if args.out and args.out.lower().endswith(".map"):
        from warehouse.movingai import layout_to_map

        _write_text(args.out, layout_to_map(layout))
    else:
        _write_text(args.out, layout.text)
    if args.out:
        print(f"wrote {args.out}: {_summary(layout)}")
    return 0


def cmd_layout_convert(args: argparse.Namespace) -> int:
    from warehouse.movingai import layout_to_map

    src, dst = args.file, args.out
    to_map = dst.lower().endswith(".map")
    if src.lower().endswith(".map") == to_map:
        raise UsageError(f"convert: one side must be a .map file and the other a layout (.txt); got {src} -> {dst}")
    layout = _read_any_layout(args)
    if to_map:
        _write_text(dst, layout_to_map(layout))
        print(f"wrote {dst}: the floor plan of {_summary(layout)} "
              "(a .map keeps shelves only: desks, goals and start cells are not part of the format)")
    else:
        _write_text(dst, "; converted from " + src + " by `warehouse layout convert`\n" + layout.text)
        print(f"wrote {dst}: {_summary(layout)}")
    return 0


# ----------------------------------------------------------------------- serve / demo
def cmd_serve(args: argparse.Namespace) -> int:
    from api.server import serve
    from api.startup import StartupError

    try:
        serve(host=args.host, port=args.port, database_url=args.database_url)
    except StartupError as exc:
        raise UsageError(str(exc)) from None
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from warehouse.demo import main as demo_main

    return demo_main(policy_path=args.policy, out_dir=args.out)


def cmd_version(_args: argparse.Namespace) -> int:
    print(f"warehouse {_version()}")
    return 0


def _version() -> str:
    from warehouse import __version__

    return str(__version__)


def _settings_help() -> str:
    """The WAREHOUSE_* settings, generated from api.settings.Settings (so this list stays true)."""
    from api.startup import settings_reference

    return settings_reference()


# ----------------------------------------------------------------------- parser
class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and examples; adds '(default: X)' where a default is set."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        no_default = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if "default" in text or no_default or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose epilog may be computed when help is shown (`epilog_factory`)."""

    epilog_factory: Callable[[], str] | None = None

    def format_help(self) -> str:
        if self.epilog_factory is not None:
            self.epilog = self.epilog_factory() + (self.epilog or "")
            self.epilog_factory = None
        return super().format_help()


def _examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def _placement_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("placement on a MovingAI .map (see `warehouse layout --help`)")
    g.add_argument("--desks", type=int, default=3, help="desks on the desk border")
    g.add_argument("--goals", type=int, default=3, help="goals, drawn among aisle cells beside shelves")
    g.add_argument("--robots", type=int, help="robot start cells, one step inside the desks (default: one per desk)")
    g.add_argument("--humans", type=int, default=2, help="human start cells, drawn among free cells")
    g.add_argument("--seed", type=int, default=0, help="seed of the goal and human draw")
    g.add_argument("--desk-side", choices=("left", "right", "top", "bottom"), default="left",
                   help="the border the desks stand on")
    g.add_argument("--scen", help="a MovingAI .scen: robot starts and goals from its first lines (default: none)")


LAYOUT_HELP = """Check, show, generate and convert warehouse layouts.

Layout files are text, one character per cell: '.' floor, '#' shelf, 'D' desk,
'G' goal, 'R' robot start, 'H' human start ('; ' starts a comment line).

MovingAI .map files (the MAPF benchmark format: 'type octile', 'height N',
'width N', 'map', then rows of '.'/'G'/'S' free and '@'/'O'/'T'/'W' blocked)
hold only a floor plan, so desks, goals and start cells are placed by this rule:
only the largest connected free region is used; desks spread evenly over the
free cells of the first line on --desk-side (default left); robot i starts one
line inside, beside desk i mod desks; goals are drawn (numpy seed --seed) among
aisle cells beside a blocked cell at least 3 lines from the desk border; humans
likewise among the remaining free cells. `--layout FILE.map` of train and
evaluate uses this rule with its defaults (3 desks, 3 goals, 3 robots,
2 humans, seed 0); for other counts convert the map to a layout file first.
"""


_EXPERIMENT_LAYOUT_HELP = (
    "a built-in layout (default, pockets_21, aisles_31, cross_41, big_64, ...: warehouse/layouts/) or a layout / "
    ".map file; as warehouse train --layout, schedules are the thesis's x max(1, L / 47) and the step limit "
    "max(200, ceil(3 x L)) (default: the built-in 21x21, thesis schedules, 200 steps)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="warehouse", description=__doc__.split("\n\n")[0], formatter_class=_Formatter,
                epilog=_examples("warehouse train --out policy.npz", "warehouse evaluate policy.npz",
                                 "warehouse demo", "warehouse SUBCOMMAND --help"))
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", parser_class=_Parser, metavar="SUBCOMMAND")

    def add(name: str, helptext: str, description: str | None = None, epilog: str | None = None,
            parent: Any = sub) -> _Parser:
        parser: _Parser = parent.add_parser(name, help=helptext, description=description or helptext,
                                            epilog=epilog, formatter_class=_Formatter)
        return parser

    t = add("train", "train Q-tables with a curriculum strategy and write a policy file",
            epilog=_strategy_help() + "\n\n" + _examples(
                "warehouse train --out policy.npz",
                "warehouse train --strategy rl --seed 3 --out rl.npz",
                "warehouse train --episodes 90,140,180,190 --out quick.npz   # a short run",
                "warehouse train --layout ../shared/maps/warehouse-10-20-10-2-1.map --max-steps 600 --out big.npz"))
    t.add_argument("--layout", help="layout file, or a MovingAI .map (default: the built-in 21x21 warehouse)")
    t.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES, help="curriculum strategy (see below)")
    t.add_argument("--episodes", help="episodes per stage, comma-separated (default: the thesis schedule times "
                   "max(1, L / 47), L the longest start -> desk -> goal -> desk route; 47 on the built-in 21x21)")
    t.add_argument("--robots", type=int, help="robots in stage 4 (default: the layout's robot start cells)")
    t.add_argument("--humans", type=int, help="humans from stage 3 (default: the layout's human start cells)")
    t.add_argument("--seed", type=int, default=0, help="random seed of the whole run")
    t.add_argument("--max-steps", type=int, help="steps per episode before truncation (default: from the map, "
                   "max(200, ceil(3 x L)), L the longest start -> desk -> goal -> desk shortest route)")
    t.add_argument("--config", choices=("tuned", "tuned4", "faithful"),
                   help="hyperparameters: tuned (default: masks, contested bits, a wait action where there are "
                        "dynamic obstacles), tuned4 (the same with the four moves only), faithful (the literal thesis)")
    t.add_argument("--faithful", action="store_true", help="the same as --config faithful")
    t.add_argument("--float32", action="store_true", help="keep the Q-tables as float32 (half the memory; default: float64)")
    t.add_argument("--shared-table", action=argparse.BooleanOptionalAction, default=None,
                   help="one Q-table shared by all robots, or (--no-shared-table) one per robot (default: from the "
                        "fleet, shared when stage 4 trains more than 8 robots)")
    t.add_argument("--wait-cost", type=float,
                   help="reward subtracted per wait in training (default: 1, the configuration's, for every fleet)")
    t.add_argument("--init", choices=("zeros", "heuristic", "dijkstra", "shortest-path"),
                   help="Q-table initialisation of the first stage (default: zeros, on every map)")
    t.add_argument("--init-value", type=float,
                   help="value of the initialised action (heuristic/dijkstra, default 50) or of the goal (shortest-path, default 100)")
    t.add_argument("--lifelong-stage", type=int, metavar="EPISODES",
                   help="after stage 4, this many episodes of the lifelong stage: stage 4's world with tasks that "
                        "keep coming for the step limit's ticks, entered by transfer (0: none; default: tuned "
                        "300 when stage 4 shares one table, more than 8 robots, else none; tuned4 and "
                        "faithful none)")
    t.add_argument("--out", required=True, help="policy file to write (.npz)")
    t.add_argument("--quiet", action="store_true", help="no progress output (default: a bar on a terminal, "
                                                        "one line per stage when redirected)")
    t.set_defaults(func=cmd_train)

    e = add("evaluate", "greedy evaluation of a policy on unseen episodes, or lifelong throughput of a fleet",
            epilog=_examples("warehouse evaluate policy.npz", "warehouse evaluate policy.npz --episodes 500 --json",
                             "warehouse evaluate policy.npz --starts random --loop-break 0 --wait-break 0 "
                             "--give-way 0 --hold-back 0   # plain greedy play",
                             "warehouse evaluate policy.npz --lifelong 1000   # served fleet, qtable planner",
                             "warehouse evaluate --lifelong 1000 --planner baseline --layout my.txt --json")
            + "\n\n--lifelong: every tick, idle robots take new tasks (desk and goal drawn from the seed, "
              "see warehouse.lifelong);\nreports deliveries per 100 ticks, collisions and planning time per tick.")
    e.add_argument("policy", nargs="?", help="policy file (.npz) from `warehouse train` (not needed for "
                   "--lifelong with --planner pibt or baseline)")
    e.add_argument("--episodes", type=int, help="greedy episodes (default: 200)")
    e.add_argument("--seed", type=int, default=0, help="seed of the episodes (goals, humans) or of the lifelong tasks")
    e.add_argument("--robots", type=int, help="robots (default: as trained; --lifelong: the layout's robot start cells)")
    e.add_argument("--humans", type=int, help="humans (default: as trained; --lifelong: the layout's human start cells)")
    e.add_argument("--layout", help="check the policy against this layout file (default: no check); --lifelong "
                   "without a policy: the layout to run on (default: the built-in 21x21)")
    e.add_argument("--starts", choices=("fixed", "random"),
                   help="robot start cells: the layout's, or random free cells (default: fixed)")
    e.add_argument("--max-steps", type=int, help="steps per episode (default: the policy's; with --starts random "
                   "the map's random-starts limit when larger, unless the policy's came from --max-steps)")
    e.add_argument("--loop-break", type=int, metavar="K",
                   help="a robot about to enter a cell it entered K times this leg takes its least-visited "
                        "allowed neighbour instead (ties: nearest its destination, then by Q-value); 0: plain greedy "
                        "play (default: 8 for a policy with the wait action, 3 for a four-action one)")
    e.add_argument("--wait-break", type=int, metavar="W",
                   help="a robot whose greedy choice is the wait after W waits in a row takes its allowed move with "
                        "the highest Q-value instead, when it has one (ties: nearest its destination); 0: off "
                        "(default: 5)")
    e.add_argument("--give-way", type=int, metavar="G",
                   help="two robots facing each other (each one's next cell on its shortest route is the other's), "
                        "one of them after G waits in a row: one steps off the other's route until it has passed "
                        "(the lower-priority one when both can); 0: off (default: 2)")
    e.add_argument("--hold-back", type=int, metavar="H",
                   help="a robot whose greedy move brings it no nearer its destination (shortest path) while a "
                        "neighbour is contested (the wait is open) waits instead, unless it has waited H ticks in a "
                        "row; 0: off (default: 3)")
    e.add_argument("--lifelong", type=int, metavar="TICKS",
                   help="instead of episodes: run the served fleet for TICKS ticks on a task queue that never runs dry "
                        "(default: episodes)")
    e.add_argument("--planner", choices=("qtable", "pibt", "baseline", "qtable-greedy"),
                   help="--lifelong: who moves the robots (default: qtable, PIBT with the policy's Q-value "
                        "preferences; pibt: plain PIBT; baseline: prioritised space-time A*; qtable-greedy: greedy "
                        "Q-moves behind the world's move rule)")
    e.add_argument("--json", action="store_true", help="print JSON (default: one line of text)")
    e.set_defaults(func=cmd_evaluate)

    x = add("experiment", "thesis experiments (Table 12, ablation, grid, scalability)",
            epilog=_examples("warehouse experiment table12 --seeds 5", "warehouse experiment scalability --reps 15"))
    xs = x.add_subparsers(dest="experiment", required=True, parser_class=_Parser, metavar="EXPERIMENT")
    t12 = add("table12", "all six strategies of thesis Table 12 over N seeds", parent=xs,
              epilog=_strategy_help() + "\n\n" + _examples(
                  "warehouse experiment table12 --seeds 5 --out out/table12",
                  "warehouse experiment table12 --seeds 2 --scale 0.05 --config tuned   # a smoke run",
                  "warehouse experiment table12 --seeds 5 --config faithful,tuned --layout pockets_21"))
    t12.add_argument("--seeds", type=int, default=5, help="seeds per strategy and configuration")
    t12.add_argument("--out", default="out/table12", help="output folder")
    t12.add_argument("--config", default="both",
                     help="hyperparameter configuration(s): comma-separated names of curricula.experiments.CONFIGS "
                          "(tuned, tuned4 = tuned without the wait action, faithful, or an ablation's, e.g. "
                          "'without no-reversal'); both = tuned,faithful; all = tuned,tuned4,faithful")
    t12.add_argument("--scale", type=float, default=1.0, help="multiply every schedule (smoke runs)")
    t12.add_argument("--layout", metavar="NAME_OR_PATH", help=_EXPERIMENT_LAYOUT_HELP)
    _sweep_options(t12)
    t12.set_defaults(func=cmd_table12)

    ab = add("ablation", "tl-cl with each tuned choice undone in turn, over N seeds", parent=xs,
             epilog=_examples("warehouse experiment ablation --seeds 5",
                              "warehouse experiment ablation --seeds 5 --layout pockets_21 --out out/ablation_pockets"))
    ab.add_argument("--seeds", type=int, default=5, help="seeds per configuration")
    ab.add_argument("--out", default="out/ablation", help="output folder")
    ab.add_argument("--scale", type=float, default=1.0, help="multiply every schedule (smoke runs)")
    ab.add_argument("--layout", metavar="NAME_OR_PATH", help=_EXPERIMENT_LAYOUT_HELP)
    _sweep_options(ab)
    ab.set_defaults(func=cmd_ablation)

    gr = add("grid", "a hyperparameter grid (appendix A.1): every combination over N seeds", parent=xs,
             epilog=_examples("warehouse experiment grid --alpha 0.1,0.2,0.5 --epsilon-end 0.05,0.1 --seeds 3"))
    gr.add_argument("--alpha", help="learning rates, e.g. 0.1,0.2,0.5 (default: the tuned value only)")
    gr.add_argument("--alpha-end", dest="alpha_end", help="final learning rates, linear decay (default: the tuned value)")
    gr.add_argument("--epsilon-end", dest="epsilon_end", help="final epsilon values, e.g. 0.05,0.1,0.2 (default: the tuned value)")
    gr.add_argument("--gamma", help="discount factors (default: the tuned value)")
    gr.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES, help="curriculum strategy")
    gr.add_argument("--seeds", type=int, default=5, help="seeds per combination")
    gr.add_argument("--out", default="out/grid", help="output folder")
    gr.add_argument("--scale", type=float, default=1.0, help="multiply the schedule (smoke runs)")
    _sweep_options(gr)
    gr.set_defaults(func=cmd_grid)

    sc = add("scalability", "2-7 robots deliver 10 objects: CL vs TL+CL vs the baseline planner", parent=xs,
             epilog=_examples("warehouse experiment scalability --robots 2-7 --reps 15",
                              "warehouse experiment scalability --robots 2,4 --reps 3 --scale 0.1   # a smoke run",
                              "warehouse experiment scalability --via-service http://127.0.0.1:8000"))
    sc.add_argument("--robots", default="2-7", help="a range like 2-7 or a list like 2,4,6")
    sc.add_argument("--deliveries", type=int, default=10, help="objects to deliver per run")
    sc.add_argument("--reps", type=int, default=15, help="repetitions per robot count and method")
    sc.add_argument("--methods", default="cl,tl-cl,baseline,pibt",
                    help="cl and tl-cl: trained Q-table fleets (PIBT with Q-value preferences); tl-cl-greedy: the "
                         "same policies moved greedily (refused moves wait); baseline: prioritised space-time A*; "
                         "pibt: plain PIBT")
    sc.add_argument("--out", default="out/scalability", help="output folder")
    sc.add_argument("--via-service", metavar="URL", help="run the deliveries through a running service (default: in process)")
    sc.add_argument("--scale", type=float, default=1.0, help="multiply the training schedule (smoke runs)")
    _sweep_options(sc)
    sc.set_defaults(func=cmd_scalability)

    r = add("render", "render a greedy episode of a policy: a PNG or JPEG frame, or a GIF",
            epilog=_examples("warehouse render policy.npz --out episode.gif",
                             "warehouse render policy.npz --out tick5.png --frame 5 --cell-px 24"))
    r.add_argument("policy", help="policy file (.npz)")
    r.add_argument("--out", required=True, help="FILE.png, FILE.jpg or FILE.gif")
    r.add_argument("--seed", type=int, default=0, help="seed of the episode")
    r.add_argument("--robots", type=int, help="robots (default: as trained)")
    r.add_argument("--frame", type=int, default=0, help="which tick a PNG or JPEG shows")
    r.add_argument("--fps", type=int, default=8, help="GIF frames per second")
    r.add_argument("--cell-px", type=int, default=24, help="pixels per grid cell (numbers from 12)")
    r.set_defaults(func=cmd_render)

    lay = add("layout", "check, show, generate or convert layouts (text or MovingAI .map)",
              description=LAYOUT_HELP,
              epilog=_examples("warehouse layout check my.txt", "warehouse layout show ../shared/maps/warehouse-10-20-10-2-1.map",
                               "warehouse layout generate --width 41 --height 41 --robots 8 --out big.txt",
                               "warehouse layout convert big.txt --out big.map",
                               "warehouse layout convert ../shared/maps/warehouse-10-20-10-2-1.map --desks 10 --goals 50 "
                               "--out mapf.txt"))
    ls = lay.add_subparsers(dest="layout_command", required=True, parser_class=_Parser, metavar="ACTION")
    lc = add("check", "validate a layout or .map; print its size and counts", parent=ls,
             epilog=_examples("warehouse layout check my.txt"))
    lc.add_argument("file", help="layout file (.txt) or MovingAI .map")
    _placement_options(lc)
    lc.set_defaults(func=cmd_layout_check)
    lsh = add("show", "print a layout (a .map with its placed desks, goals and starts)", parent=ls,
              epilog=_examples("warehouse layout show ../shared/maps/warehouse-10-20-10-2-1.map --desks 5"))
    lsh.add_argument("file", help="layout file (.txt) or MovingAI .map")
    _placement_options(lsh)
    lsh.set_defaults(func=cmd_layout_show)
    lg = add("generate", "a seeded warehouse (the parameters of warehouse.layout.generate_layout)", parent=ls,
             epilog=_examples("warehouse layout generate --width 31 --height 31 --robots 5 --out w31.txt",
                              "warehouse layout generate --out w.map   # the floor plan as a MovingAI map"))
    lg.add_argument("--width", type=int, default=21, help="columns (at least 7)")
    lg.add_argument("--height", type=int, default=21, help="rows (at least 9)")
    lg.add_argument("--desks", type=int, default=3, help="desks along the top wall")
    lg.add_argument("--goals", type=int, default=3, help="goals beside randomly chosen shelves")
    lg.add_argument("--robots", type=int, default=3, help="robot start cells below the desks")
    lg.add_argument("--humans", type=int, default=2, help="human start cells on random floor")
    lg.add_argument("--shelf-length", type=int, default=5, help="cells per shelf unit")
    lg.add_argument("--seed", type=int, default=0, help="seed of the goal and human draw")
    lg.add_argument("--out", help="file to write, .txt or .map (default: print the layout)")
    lg.set_defaults(func=cmd_layout_generate)
    lv = add("convert", "a layout to a MovingAI .map, or a .map to a layout", parent=ls,
             epilog=_examples("warehouse layout convert my.txt --out my.map",
                              "warehouse layout convert ../shared/maps/warehouse-10-20-10-2-1.map --robots 10 "
                              "--desks 10 --goals 40 --out mapf.txt"))
    lv.add_argument("file", help="the file to convert (.txt or .map)")
    lv.add_argument("--out", required=True, help="the file to write (.map or .txt)")
    _placement_options(lv)
    lv.set_defaults(func=cmd_layout_convert)

    s = add("serve", "run the delivery service (uvicorn)",
            epilog=_examples("warehouse serve", "WAREHOUSE_API_KEY=s3cret warehouse serve --port 8080",
                             "warehouse serve --database-url postgresql+psycopg://user:pw@127.0.0.1:5432/warehouse"))
    s.epilog_factory = _settings_help
    s.add_argument("--host", default="127.0.0.1", help="address to listen on")
    s.add_argument("--port", type=int, default=8000, help="port to listen on")
    s.add_argument("--database-url", help="SQLAlchemy URL (default: WAREHOUSE_DATABASE_URL or embedded SQLite)")
    s.set_defaults(func=cmd_serve)

    d = add("demo", "train (or reuse), serve, and run 10 deliveries through the client",
            epilog=_examples("warehouse demo", "warehouse demo --policy policy.npz --out out/demo2"))
    d.add_argument("--policy", help="use this policy file instead of training (default: train or reuse OUT/policy.npz)")
    d.add_argument("--out", default="out/demo", help="output folder")
    d.set_defaults(func=cmd_demo)

    from api.keys_cli import add_parser as add_keys_parser

    add_keys_parser(sub)
    return p


def _user_error(exc: BaseException) -> str | None:
    """The one-line message for an error caused by the user's input or environment, else None."""
    if isinstance(exc, UsageError | ValueError):  # LayoutError, PolicyError and settings errors are ValueErrors
        return str(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}"
    if isinstance(exc, ImportError):
        return f"a module is missing: {exc.name} ({exc}); reinstall with `make install`"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        return cmd_version(args)
    if args.command is None:
        parser.print_help()
        return 2
    func = getattr(args, "func", None)
    if func is None:
        parser.parse_args([*(argv if argv is not None else sys.argv[1:]), "--help"])
        return 2
    name = " ".join(x for x in (args.command, getattr(args, "experiment", None),
                                getattr(args, "layout_command", None)) if x)
    try:
        rc: int = func(args)
        return rc
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        message = _user_error(exc)
        if message is None:
            raise
        print(f"warehouse {name}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
