"""`warehouse experiment table12|ablation|grid|scalability`: the thesis experiments over seeds."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from warehouse.cli import (
    STRATEGY_NAMES,
    UsageError,
    add_command,
    add_subcommands,
    examples,
    strategy_help,
)

if TYPE_CHECKING:
    from warehouse.layout import Layout

_EXPERIMENT_LAYOUT_HELP = (
    "a built-in layout (`warehouse layout list`: default, pockets_21, aisles_31, cross_41, big_64, ...) or a "
    "layout / .map file; as warehouse train --layout, schedules are the thesis's x max(1, L / 47) and the step "
    "limit max(200, ceil(3 x L)) (default: the built-in 21x21, thesis schedules, 200 steps)")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    x = add_command(sub, "experiment", "thesis experiments (Table 12, ablation, grid, scalability)",
            epilog=examples("warehouse experiment table12 --seeds 5", "warehouse experiment scalability --reps 15"))
    xs = add_subcommands(x, "experiment", "EXPERIMENT")
    t12 = add_command(xs, "table12", "all six strategies of thesis Table 12 over N seeds",
              epilog=strategy_help() + "\n\n" + examples(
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
    t12.set_defaults(func=run)

    ab = add_command(xs, "ablation", "tl-cl with each tuned choice undone in turn, over N seeds",
             epilog=examples("warehouse experiment ablation --seeds 5",
                              "warehouse experiment ablation --seeds 5 --layout pockets_21 --out out/ablation_pockets"))
    ab.add_argument("--seeds", type=int, default=5, help="seeds per configuration")
    ab.add_argument("--out", default="out/ablation", help="output folder")
    ab.add_argument("--scale", type=float, default=1.0, help="multiply every schedule (smoke runs)")
    ab.add_argument("--layout", metavar="NAME_OR_PATH", help=_EXPERIMENT_LAYOUT_HELP)
    _sweep_options(ab)
    ab.set_defaults(func=run)

    gr = add_command(xs, "grid", "a hyperparameter grid (appendix A.1): every combination over N seeds",
             epilog=examples("warehouse experiment grid --alpha 0.1,0.2,0.5 --epsilon-end 0.05,0.1 --seeds 3"))
    gr.add_argument("--alpha", help="learning rates, e.g. 0.1,0.2,0.5 (default: the tuned value only)")
    gr.add_argument("--alpha-end", dest="alpha_end", help="final learning rates, linear decay (default: the tuned value)")
    gr.add_argument("--epsilon-end", dest="epsilon_end", help="final epsilon values, e.g. 0.05,0.1,0.2 (default: the tuned value)")
    gr.add_argument("--gamma", help="discount factors (default: the tuned value)")
    gr.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES, help="curriculum strategy")
    gr.add_argument("--seeds", type=int, default=5, help="seeds per combination")
    gr.add_argument("--out", default="out/grid", help="output folder")
    gr.add_argument("--scale", type=float, default=1.0, help="multiply the schedule (smoke runs)")
    _sweep_options(gr)
    gr.set_defaults(func=run)

    sc = add_command(xs, "scalability", "2-7 robots deliver 10 objects: CL vs TL+CL vs the baseline planner",
             epilog=examples("warehouse experiment scalability --robots 2-7 --reps 15",
                              "warehouse experiment scalability --robots 2,4 --reps 3 --scale 0.1   # a smoke run",
                              "warehouse experiment scalability --via-service http://127.0.0.1:8000"))
    sc.add_argument("--robots", default="2-7", help="a range like 2-7 or a list like 2,4,6")
    sc.add_argument("--deliveries", type=int, default=10, help="objects to deliver per run")
    sc.add_argument("--reps", type=int, default=15, help="repetitions per robot count and method")
    sc.add_argument("--methods", default="cl,tl-cl,baseline,pibt",
                    help="cl and tl-cl: trained Q-table fleets (PIBT with Q-value preferences); tl-cl-greedy: the "
                         "same policies moved greedily (refused moves wait); baseline: prioritised space-time A*; "
                         "pibt: plain PIBT; gpibt: guided PIBT with traffic costs; wppl: windowed guided PIBT with LNS "
                         "repair")
    sc.add_argument("--out", default="out/scalability", help="output folder")
    sc.add_argument("--via-service", metavar="URL", help="run the deliveries through a running service (default: in process)")
    sc.add_argument("--scale", type=float, default=1.0, help="multiply the training schedule (smoke runs)")
    _sweep_options(sc)
    sc.set_defaults(func=run)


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


def run_grid(args: argparse.Namespace) -> int:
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


def run_table12(args: argparse.Namespace) -> int:
    from curricula.experiments import parse_configs

    try:
        configs = parse_configs(args.config)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return _run_repetitions(args, configs, None, "table12")


def run_ablation(args: argparse.Namespace) -> int:
    from curricula.experiments import ABLATIONS

    return _run_repetitions(args, list(ABLATIONS), ["tl-cl"], "ablation")


def run_scalability(args: argparse.Namespace) -> int:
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


def run(args: argparse.Namespace) -> int:
    """Run the subcommand `args.experiment` names."""
    actions: dict[str, Callable[[argparse.Namespace], int]] = {"table12": run_table12, "ablation": run_ablation, "grid": run_grid, "scalability": run_scalability}
    return actions[args.experiment](args)
