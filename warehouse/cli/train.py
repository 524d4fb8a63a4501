"""`warehouse train`: train Q-tables with a curriculum strategy and write a policy file.

Before training it prints its configuration (schedule, initialisation, tables, wait cost,
lifelong stage, each with where it came from); the defaults its `--help` states come from the
same library constants (`help_value`), so the two agree.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from warehouse.cli import (
    STRATEGY_NAMES,
    UsageError,
    add_command,
    check_writable,
    compile_notice,
    examples,
    help_value,
    human_bytes,
    strategy_help,
)

if TYPE_CHECKING:
    from curricula.stages import Strategy
    from warehouse.layout import Layout
    from warehouse.qlearning import QLearningConfig
    from warehouse.route import Priorities


def _limits() -> Any:
    import warehouse.limits

    return warehouse.limits


def _tuned() -> Any:
    from warehouse.qlearning import TUNED

    return TUNED


def _thesis_schedule() -> str:
    from curricula.stages import make_strategy

    return ",".join(map(str, make_strategy("tl-cl").schedule))


help_value("thesis_schedule", _thesis_schedule)
help_value("reference_route", lambda: _limits().REFERENCE_ROUTE)
help_value("max_steps_floor", lambda: _limits().DEFAULT_FLOOR)
help_value("max_steps_factor", lambda: f"{_limits().DEFAULT_FACTOR:g}")
help_value("shared_table_robots", lambda: _limits().SHARED_TABLE_ROBOTS)
help_value("wait_cost", lambda: f"{_tuned().wait_cost:g}")
help_value("init", lambda: _tuned().init)
help_value("lifelong_episodes", lambda: _limits().LIFELONG_EPISODES)
help_value("lifelong_fleet", lambda: _limits().LIFELONG_FLEET)
help_value("lifelong_alpha", lambda: f"{_tuned().lifelong_alpha:g}")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    t = add_command(sub, "train", "train Q-tables with a curriculum strategy and write a policy file",
                    epilog=strategy_help() + "\n\n" + examples(
                        "warehouse train --out policy.npz",
                        "warehouse train --strategy rl --seed 3 --out rl.npz",
                        "warehouse train --episodes 90,140,180,190 --out quick.npz   # a short run",
                        "warehouse train --layout pockets_21 --out pockets.npz   # a built-in layout "
                        "(warehouse layout list)",
                        "warehouse train --layout ../shared/maps/warehouse-10-20-10-2-1.map --max-steps 600 "
                        "--out big.npz",
                        "warehouse train --priorities length=0.5,safety=0.5,energy=1 --human-weight 3 "
                        "--out careful.npz   # rewards shaped by priorities (thesis 3.1)"))
    t.add_argument("--layout", metavar="NAME_OR_PATH",
                   help="a built-in layout (`warehouse layout list`), a layout file, or a MovingAI .map "
                        "(default: the built-in 21x21 warehouse, 'default')")
    t.add_argument("--strategy", default="tl-cl", choices=STRATEGY_NAMES, help="curriculum strategy (see below)")
    t.add_argument("--episodes", help="episodes per stage, comma-separated (default: the strategy's thesis "
                   "schedule, tl-cl %(thesis_schedule)s, times max(1, L / %(reference_route)s), L the longest "
                   "start -> desk -> goal -> desk route; %(reference_route)s on the built-in 21x21; with one "
                   "table shared by more than %(shared_table_robots)s robots stage 4 runs %(shared_table_robots)s / "
                   "robots of that, except in the faithful configuration)")
    t.add_argument("--robots", type=int, help="robots in stage 4 (default: the layout's robot start cells)")
    t.add_argument("--humans", type=int, help="humans from stage 3 (default: the layout's human start cells)")
    t.add_argument("--seed", type=int, default=0, help="random seed of the whole run")
    t.add_argument("--max-steps", type=int, help="steps per episode before truncation (default: from the map, "
                   "max(%(max_steps_floor)s, ceil(%(max_steps_factor)s x L)), L the longest start -> desk -> goal "
                   "-> desk shortest route)")
    t.add_argument("--config", choices=("tuned", "tuned4", "faithful"),
                   help="hyperparameters: tuned (default: masks, contested bits, a wait action where there are "
                        "dynamic obstacles), tuned4 (the same with the four moves only), faithful (the literal thesis)")
    t.add_argument("--faithful", action="store_true", help="the same as --config faithful")
    t.add_argument("--float32", action="store_true", help="keep the Q-tables as float32 (half the memory; default: float64)")
    t.add_argument("--shared-table", action=argparse.BooleanOptionalAction, default=None,
                   help="one Q-table shared by all robots, or (--no-shared-table) one per robot (default: from the "
                        "fleet, shared when stage 4 trains more than %(shared_table_robots)s robots)")
    t.add_argument("--wait-cost", type=float,
                   help="reward subtracted per wait in training (default: %(wait_cost)s, the configuration's, for "
                        "every fleet)")
    t.add_argument("--init", choices=("zeros", "heuristic", "dijkstra", "shortest-path"),
                   help="Q-table initialisation of the first stage (default: %(init)s, on every map)")
    t.add_argument("--init-value", type=float,
                   help="value of the initialised action (heuristic/dijkstra, default 50) or of the goal (shortest-path, default 100)")
    t.add_argument("--lifelong-stage", type=int, metavar="EPISODES",
                   help="after stage 4, this many episodes of the lifelong stage: stage 4's world with tasks that "
                        "keep coming for the step limit's ticks, entered by transfer (0: none; default: tuned "
                        "%(lifelong_episodes)s episodes at alpha %(lifelong_alpha)s, times %(lifelong_fleet)s / "
                        "robots for one table shared by more than %(lifelong_fleet)s robots; tuned4 and "
                        "faithful none)")
    t.add_argument("--priorities", metavar="length=K,safety=K,energy=K",
                   help="shape the rewards of every stage by path length (K_d per move, eq. 3.1), safety "
                        "(K_s, eq. 3.2: shelves, walls and humans nearer than --min-dist) and energy (K_t per half "
                        "turn, eq. 3.3); names left out weigh 0; tuned and tuned4 only (default: none, the "
                        "rewards of eqs. 3.20-3.22)")
    t.add_argument("--min-dist", type=float, default=3.0,
                   help="with --priorities: MinDist of eq. 3.2, in cells (default: %(default)s)")
    t.add_argument("--obstacles", type=int, default=10,
                   help="with --priorities: N of eq. 3.2, how many of the closest obstacles count (default: %(default)s)")
    t.add_argument("--human-weight", type=float, default=3.0,
                   help="with --priorities: a human counts this many times a shelf at the same distance "
                        "(default: %(default)s)")
    t.add_argument("--human-reach", type=float, default=None,
                   help="with --priorities: the served planners' clearance around a human, in cells, at least "
                        "--min-dist: beyond MinDist a human's cost falls off to zero here, so routes keep farther "
                        "from people; recorded in the policy, training's rewards unchanged (default: --min-dist, "
                        "no clearance added)")
    t.add_argument("--human-detour", type=float, default=None,
                   help="with --priorities: the served pibt, gpibt and qtable planners' time budget for keeping away from "
                        "people, at least 1: a leg may take up to this many times its shortest route, and while it "
                        "has time to spare the robot takes the route farthest from people; recorded in the policy, "
                        "training's rewards unchanged (default: off)")
    t.add_argument("--out", required=True, help="policy file to write (.npz)")
    t.add_argument("--quiet", action="store_true", help="no progress output (default: a bar on a terminal, "
                                                        "one line per stage when redirected)")
    t.set_defaults(func=run)


def parse_episodes(text: str | None) -> tuple[int, ...] | None:
    """`--episodes 900,1400,...` as integers (None: the default schedule)."""
    if text is None:
        return None
    try:
        values = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UsageError(f"--episodes: expected comma-separated integers like 900,1400,1800,1900, got {text!r}") from None
    if not values:
        raise UsageError("--episodes: no episode counts given")
    return values


@dataclass(frozen=True)
class Setup:
    """What a `warehouse train` run will do, resolved from its options before any work."""

    layout: Layout
    episodes: tuple[int, ...] | None
    strategy: Strategy
    schedule_source: str
    config: str
    hp: QLearningConfig
    """The configuration's hyperparameters with --float32 and --init applied (what `train_policy` gets)."""
    resolved: QLearningConfig
    """`hp` with the table sharing, wait cost and lifelong stage resolved (what training uses)."""
    sharing_source: str
    wait_source: str
    lifelong_source: str
    priorities: Priorities | None = None

    @property
    def tables(self) -> str:
        return "one shared table" if self.resolved.shared_table else "one table per robot"

    @property
    def lifelong_episodes(self) -> int:
        return self.resolved.lifelong_episodes or 0

    def line(self, init_given: bool) -> str:
        """The configuration as the run prints it before training."""
        waits = f", wait cost {self.resolved.wait_cost:g} ({self.wait_source})" if self.resolved.wait else ""
        return (f"schedule {','.join(map(str, self.strategy.schedule))} ({self.schedule_source}), init "
                f"{self.hp.init}{' (--init)' if init_given else ' (default)'}, {self.tables} ({self.sharing_source})"
                f"{waits}, {lifelong_text(self.lifelong_episodes, self.lifelong_source, self.hp.lifelong_alpha)}"
                f"{priorities_text(self.priorities)}")


def configure(args: argparse.Namespace) -> Setup:
    """Resolve the run's options (checked by the library functions that use them) into a `Setup`."""
    from curricula.stages import make_strategy
    from curricula.train import (
        default_lifelong_stage,
        default_schedule,
        default_table_sharing,
        default_wait_cost,
        fleet_schedule,
    )
    from warehouse.layout import resolve_layout
    from warehouse.qlearning import FAITHFUL, TUNED, TUNED4

    layout = resolve_layout(args.layout)
    episodes = parse_episodes(args.episodes)
    make_strategy(args.strategy, episodes)  # the strategy and a given schedule checked first
    if args.faithful and args.config not in (None, "faithful"):
        raise UsageError(f"--faithful: conflicts with --config {args.config}")
    config = "faithful" if args.faithful else (args.config or "tuned")
    hp = {"tuned": TUNED, "tuned4": TUNED4, "faithful": FAITHFUL}[config]
    if args.float32:
        hp = replace(hp, q_dtype="float32")
    if args.init is not None:
        value = args.init_value if args.init_value is not None else (100.0 if args.init == "shortest-path" else 50.0)
        hp = replace(hp, init=args.init, init_value=value)
    if args.lifelong_stage is not None and args.lifelong_stage < 0:  # the library says "lifelong_episodes"
        raise UsageError(f"--lifelong-stage: must be >= 0 episodes, got {args.lifelong_stage}")
    shared_hp, sharing = default_table_sharing(layout, hp, args.robots, args.shared_table)
    wait_hp, wait_source = default_wait_cost(shared_hp, args.wait_cost)
    resolved, lifelong_source = default_lifelong_stage(layout, wait_hp, args.robots, args.lifelong_stage)
    strategy, schedule_source, _ = default_schedule(layout, args.strategy, episodes, args.robots,
                                                    shared=fleet_schedule(resolved))
    priorities = parse_priority_options(args, config)
    return Setup(layout, episodes, strategy, schedule_source, config, hp, resolved, sharing, wait_source,
                 lifelong_source, priorities)


def parse_priority_options(args: argparse.Namespace, config: str) -> Priorities | None:
    """`--priorities` with `--min-dist`, `--obstacles`, `--human-weight`, `--human-reach` and `--human-detour` (None without
    `--priorities`);
    refused with the faithful configuration, which keeps the thesis's rewards."""
    from warehouse.route import RouteError, parse_priorities

    if args.priorities is None:
        given = [flag for flag, value, default in (("--min-dist", args.min_dist, 3.0), ("--obstacles", args.obstacles, 10),
                                                   ("--human-weight", args.human_weight, 3.0),
                                                   ("--human-reach", args.human_reach, None),
                                                   ("--human-detour", args.human_detour, None)) if value != default]
        if given:
            raise UsageError(f"{given[0]}: only with --priorities")
        return None
    if config == "faithful":
        raise UsageError("--priorities: the faithful configuration keeps the thesis's warehouse rewards "
                         "(eqs. 3.20-3.22) untouched; use --config tuned or tuned4 with priorities")
    try:
        return parse_priorities(args.priorities, min_dist=args.min_dist, obstacles=args.obstacles,
                                human_weight=args.human_weight, human_reach=args.human_reach,
                                human_detour=args.human_detour)
    except RouteError as exc:
        message = str(exc)
        for name, flag in (("min_dist", "--min-dist"), ("obstacles", "--obstacles")):
            if message.startswith(name + " "):
                raise UsageError(f"{flag}: {message[len(name) + 1:]}") from None
        if message.startswith("priorities: human_weight "):
            raise UsageError(f"--human-weight: {message[len('priorities: human_weight '):]}") from None
        for name, flag in (("human_reach", "--human-reach"), ("human_detour", "--human-detour")):
            if message.startswith(f"priorities: {name} "):
                raise UsageError(f"{flag}: {message[len(f'priorities: {name} '):]}") from None
        raise UsageError(f"--{message}") from None


def priorities_text(priorities: Priorities | None) -> str:
    """The priorities as `warehouse train` prints them (nothing without)."""
    if priorities is None:
        return ""
    p = priorities
    return (f", priorities length {p.length:g}, safety {p.safety:g}, energy {p.energy:g} (MinDist {p.min_dist:g}, "
            f"N {p.obstacles}, human weight {p.human_weight:g}"
            + ("" if p.human_reach is None else f", human reach {p.human_reach:g}")
            + ("" if p.human_detour is None else f", human detour {p.human_detour:g}") + ")")


def run(args: argparse.Namespace) -> int:
    from curricula.train import train_policy
    from warehouse.limits import longest_route, route_robots

    setup = configure(args)
    check_writable(Path(args.out))
    layout, strategy, hp = setup.layout, setup.strategy, setup.hp
    if not args.quiet:
        print(setup.line(args.init is not None), file=sys.stderr, flush=True)
    n_lifelong = setup.lifelong_episodes
    schedule = strategy.schedule + ((n_lifelong,) if n_lifelong and strategy.stages[-1].stage == 4 else ())
    progress = _TrainProgress(schedule, args.quiet, sys.stderr.isatty())
    policy, result = train_policy(
        layout, args.strategy, setup.episodes, seed=args.seed, robots=args.robots, humans=args.humans,
        max_steps=args.max_steps, hp=hp, on_progress=progress, notify=compile_notice(),
        init_source="--init" if args.init else "default",
        shared_table=args.shared_table, wait_cost=args.wait_cost, lifelong_episodes=args.lifelong_stage,
        priorities=setup.priorities,
    )
    progress.close()
    out = Path(args.out)
    size = policy.save(out)
    rate = result.agent_steps / result.wall_seconds if result.wall_seconds else 0.0
    meta = policy.metadata
    waits = f", wait cost {meta['wait_cost']:g} ({meta['wait_cost_source']})" if policy.wait else ""
    print(f"strategy {args.strategy} ({setup.config}), schedule "
          f"{','.join(map(str, strategy.schedule))} ({setup.schedule_source}), init {hp.init} "
          f"({meta['init_source']}), {setup.tables} ({meta['shared_table_source']}){waits}, "
          f"{lifelong_text(policy.hyperparameters.lifelong_episodes or 0, meta['lifelong_stage_source'], policy.hyperparameters.lifelong_alpha)}"
          f"{priorities_text(setup.priorities)}, seed {args.seed}, layout {layout.name} ({layout.height}x{layout.width})")
    for k, st in enumerate(result.stages):
        measure = (f"final moving throughput {st.final_throughput:.2f} deliveries per 100 ticks" if st.spec.lifelong
                   else f"final moving success {st.final_success:.2f}")
        print(f"  stage {k + 1}: env stage {st.spec.stage}{' lifelong' if st.spec.lifelong else ''}, "
              f"{st.spec.episodes} episodes, {st.robots} robot(s), entry {st.spec.entry}, {measure}; "
              f"{st.ticks:,} ticks, {st.agent_steps:,} agent-steps, {st.seconds:.2f} s")
    print(f"max steps {policy.metadata['max_steps']} ({policy.metadata['max_steps_source']}"
          + (f", L = {longest_route(layout, route_robots(layout, args.robots)).steps}"
             if args.max_steps is None else "") + ")")
    print(f"training: {result.wall_seconds:.2f} s, {result.agent_steps:,} agent-steps ({rate:,.0f}/s)")
    print(f"Q-tables: {policy.q_tables.shape[0]} x {policy.q_tables.shape[1]:,} states x {policy.n_actions} actions"
          f"{' (the moves and a wait)' if policy.wait else ''}, "
          f"{human_bytes(policy.nbytes)} in memory; policy file {out}: {human_bytes(size)}")
    return 0


def lifelong_text(episodes: int, source: str, alpha: float | None = None) -> str:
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
