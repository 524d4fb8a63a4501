"""`warehouse evaluate`: greedy evaluation of a policy on unseen episodes, or lifelong throughput of a fleet."""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Any, Literal

from warehouse.cli import UsageError, add_command, examples, help_value, warm_up

if TYPE_CHECKING:
    from warehouse.policy import Policy
    from warehouse.rules import GreedyRules

LIFELONG_PLANNERS = ("qtable", "pibt", "baseline", "gpibt", "wppl", "qtable-gpibt", "qtable-wppl",
                     "qtable-greedy")
"""The choices of ``--planner``: `warehouse.fleet.SIM_PLANNERS`, spelled out because importing `warehouse.fleet`
(the compiled core) would slow the start of every command (a test checks the two lists agree)."""
POLICY_FREE = ("pibt", "baseline", "gpibt", "wppl")
"""`warehouse.fleet.POLICY_FREE`, for the texts below (the same test checks it)."""
_POLICY_FREE_TEXT = ", ".join(POLICY_FREE[:-1]) + f" or {POLICY_FREE[-1]}"


def _evaluation() -> Any:
    import warehouse.evaluation

    return warehouse.evaluation


help_value("loop_break_wait", lambda: _evaluation().LOOP_BREAK_VISITS_WAIT)
help_value("loop_break_four", lambda: _evaluation().LOOP_BREAK_VISITS)
help_value("wait_break", lambda: _evaluation().WAIT_BREAK_TICKS)
help_value("give_way", lambda: _evaluation().GIVE_WAY_TICKS)
help_value("hold_back", lambda: _evaluation().HOLD_BACK_TICKS)
help_value("min_dist", lambda: f"{_evaluation().MIN_DIST:g}")

GREEDY_OPTIONS = (("--loop-break", "loop_break"), ("--wait-break", "wait_break"), ("--give-way", "give_way"),
                  ("--hold-back", "hold_back"))
"""The options of greedy play's rules: (option, the `warehouse.evaluation.evaluate` parameter)."""


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    e = add_command(sub, "evaluate", "greedy evaluation of a policy on unseen episodes, or lifelong throughput of a fleet",
                    epilog=examples("warehouse evaluate policy.npz", "warehouse evaluate policy.npz --episodes 500 --json",
                                    "warehouse evaluate policy.npz --verbose   # what each counter means",
                                    "warehouse evaluate policy.npz --starts random --loop-break 0 --wait-break 0 "
                                    "--give-way 0 --hold-back 0   # plain greedy play",
                                    "warehouse evaluate policy.npz --lifelong 1000   # served fleet, qtable planner",
                                    "warehouse evaluate --lifelong 1000 --planner baseline --layout pockets_21 --json",
                                    "warehouse evaluate --lifelong 500 --planner wppl --layout big_64 --robots 50")
                    + "\n\n--lifelong: every tick, idle robots take new tasks (desk and goal drawn from the seed, "
                      "see warehouse.lifelong);\nreports deliveries per 100 ticks and per tick, collisions, planning time per tick "
                      "(mean, median, p95,\nmax, first tick) and the peak memory of the process (peak_rss_mib).")
    e.add_argument("policy", nargs="?", help="policy file (.npz) from `warehouse train` (not needed for "
                   f"--lifelong with --planner {_POLICY_FREE_TEXT})")
    e.add_argument("--episodes", type=int, help="greedy episodes (default: 200)")
    e.add_argument("--seed", type=int, default=0, help="seed of the episodes (goals, humans) or of the lifelong tasks")
    e.add_argument("--robots", type=int, help="robots (default: as trained; --lifelong: the layout's robot start cells)")
    e.add_argument("--humans", type=int, help="humans (default: as trained; --lifelong: the layout's human start cells)")
    e.add_argument("--layout", metavar="NAME_OR_PATH",
                   help="check the policy against this layout (a built-in name, a layout file or a .map; default: "
                        "no check); --lifelong without a policy: the layout to run on (default: the built-in 21x21)")
    e.add_argument("--starts", choices=("fixed", "random"),
                   help="robot start cells: the layout's, or random free cells (default: fixed)")
    e.add_argument("--max-steps", type=int, help="steps per episode (default: the policy's; with --starts random "
                   "the map's random-starts limit when larger, unless the policy's came from --max-steps)")
    e.add_argument("--loop-break", type=int, metavar="K",
                   help="a robot about to enter a cell it entered K times this leg takes its least-visited "
                        "allowed neighbour instead (ties: nearest its destination, then by Q-value); 0: plain greedy "
                        "play (default: %(loop_break_wait)s for a policy with the wait action, %(loop_break_four)s "
                        "for a four-action one)")
    e.add_argument("--wait-break", type=int, metavar="W",
                   help="a robot whose greedy choice is the wait after W waits in a row takes its allowed move with "
                        "the highest Q-value instead, when it has one (ties: nearest its destination); 0: off "
                        "(default: %(wait_break)s)")
    e.add_argument("--give-way", type=int, metavar="G",
                   help="two robots facing each other (each one's next cell on its shortest route is the other's), "
                        "one of them after G waits in a row: one steps off the other's route until it has passed "
                        "(the lower-priority one when both can); 0: off (default: %(give_way)s)")
    e.add_argument("--hold-back", type=int, metavar="H",
                   help="a robot whose greedy move brings it no nearer its destination (shortest path) while a "
                        "neighbour is contested (the wait is open) waits instead, unless it has waited H ticks in a "
                        "row; 0: off (default: %(hold_back)s)")
    e.add_argument("--lifelong", type=int, metavar="TICKS",
                   help="instead of episodes: run the served fleet for TICKS ticks on a task queue that never runs dry "
                        "(default: episodes)")
    e.add_argument("--planner", choices=LIFELONG_PLANNERS,
                   help="--lifelong: who moves the robots (default: qtable, PIBT with the policy's Q-value "
                        "preferences; pibt: plain PIBT; baseline: prioritised space-time A*; gpibt: guided PIBT "
                        "with traffic costs; wppl: windowed guided PIBT with LNS repair, a fixed number of LNS "
                        "iterations per tick; qtable-gpibt: gpibt plus the policy's learned excess steps; "
                        "qtable-wppl: wppl on cost-to-go maps plus the policy's learned excess steps; "
                        "qtable-greedy: greedy Q-moves behind the world's move rule)")
    e.add_argument("--min-dist", type=float, metavar="D",
                   help="route metrics: a robot-tick with a human closer than D cells (Euclidean) counts in "
                        "ticks_near_humans (default: %(min_dist)s, the thesis's MinDist)")
    e.add_argument("--no-route-metrics", action="store_true",
                   help="leave out the route metrics (path length and turns per delivery, distances to humans and "
                        "shelves); episodes then run compiled in chunks, faster (default: measured)")
    e.add_argument("--json", action="store_true", help="print JSON (default: one line of text)")
    e.add_argument("--verbose", action="store_true",
                   help="after the line, one sentence per greedy-play counter saying what it counts (default: the line only)")
    e.set_defaults(func=run)


def greedy_options(args: argparse.Namespace, policy: Policy) -> GreedyRules:
    """The greedy-play rules the options ask for: the evaluation defaults for `policy`
    (`warehouse.evaluation.default_rules`) with every option given replacing its rule's threshold."""
    from warehouse.evaluation import default_rules

    given = {param: getattr(args, param) for _, param in GREEDY_OPTIONS if getattr(args, param) is not None}
    try:
        return replace(default_rules(policy), **given)
    except (TypeError, ValueError) as exc:
        option = next((o for o, param in GREEDY_OPTIONS if f".{param}:" in str(exc)), None)
        reason = (str(exc).partition(": ")[2] or str(exc)).removesuffix(" (0: off)")
        raise UsageError(f"{option}: {reason}" if option else str(exc)) from None


def explain_counters(data: dict[str, Any]) -> list[str]:
    """One sentence per greedy-play counter of an evaluation (`Evaluation.as_dict()`): what it counted,
    and the option that sets its threshold (or that the rule is off)."""
    rules = (
        ("loops broken", "loops_broken", "--loop-break", "loop_break",
         "times a robot about to enter a cell it had already entered {k} times on this leg took its "
         "least-visited allowed neighbour instead"),
        ("waits broken", "waits_broken", "--wait-break", "wait_break",
         "times a robot whose greedy choice was another wait after {k} waits in a row took its best allowed "
         "move instead"),
        ("gave way", "gave_way", "--give-way", "give_way",
         "times one of two robots facing each other, after {k} waits in a row, stepped off the other's route "
         "to let it pass"),
        ("held back", "held_back", "--hold-back", "hold_back",
         "times a robot waited (at most {k} ticks in a row) instead of a move that brought it no nearer its "
         "destination beside a contested cell"),
    )
    lines = []
    for name, counter, option, param, text in rules:
        k = data[param]
        what = text.format(k=k) + f" ({option} {k})" if k else f"the rule is off ({option} 0)"
        lines.append(f"{name} {data[counter]}: {what}")
    return lines


def _min_dist(args: argparse.Namespace) -> float:
    """``--min-dist``, checked (a finite number > 0), or the default MinDist."""
    from warehouse.path_metrics import MIN_DIST

    if args.min_dist is None:
        return MIN_DIST
    if not (args.min_dist > 0 and args.min_dist != float("inf")):  # NaN fails too
        raise UsageError(f"--min-dist: must be a finite number > 0, got {args.min_dist}")
    if args.no_route_metrics:
        raise UsageError("--min-dist: not used with --no-route-metrics")
    return float(args.min_dist)


def route_line(data: dict[str, Any]) -> str:
    """The route metrics of an evaluation's JSON as the text output's last clause ('' when not measured)."""
    if "ticks_near_humans" not in data or data["ticks_near_humans"] is None:
        return ""

    def num(key: str, fmt: str = ".2f") -> str:
        value = data.get(key)
        return "n/a" if value is None else format(value, fmt)

    return (f"; route: {num('path_length_mean')} cells and {num('turns_per_delivery')} turns per delivery, "
            f"distance to the nearest human {num('human_distance_mean')} (min {num('human_distance_min')}), "
            f"{data['ticks_near_humans']} robot-ticks within {data['min_dist']:g} of a human, "
            f"distance to the closest shelves {num('obstacle_distance_mean')}")


def run(args: argparse.Namespace) -> int:
    min_dist = _min_dist(args)
    if args.lifelong is not None:
        return _run_lifelong(args, min_dist)
    from warehouse.evaluation import evaluate
    from warehouse.layout import resolve_layout
    from warehouse.policy import load_policy

    if args.planner is not None:
        raise UsageError("--planner: only with --lifelong (episodic evaluation plays the policy's greedy moves)")
    if args.policy is None:
        raise UsageError("policy: give a policy file (.npz) from `warehouse train` (only --lifelong with "
                         f"--planner {_POLICY_FREE_TEXT} runs without one)")
    episodes = 200 if args.episodes is None else args.episodes
    starts: Literal["fixed", "random"] = "fixed" if args.starts is None else args.starts
    layout = resolve_layout(args.layout) if args.layout else None
    policy = load_policy(args.policy, layout)
    warm_up(str(policy.q_tables.dtype))
    start = time.perf_counter()
    ev = evaluate(policy, episodes=episodes, seed=args.seed, robots=args.robots, humans=args.humans,
                  starts=starts, max_steps=args.max_steps, rules=greedy_options(args, policy),
                  measure_routes=not args.no_route_metrics, min_dist=min_dist)
    data = ev.as_dict()
    line = (f"{episodes} greedy episodes, {ev.robots} robots: success {ev.success_rate:.3f} "
            f"(every robot: {ev.episode_success_rate:.3f}), collisions {ev.collision_rate:.3f}, "
            f"truncations {ev.truncation_rate:.3f}, mean steps {ev.mean_steps:.1f}; {ev.starts} "
            f"starts, max steps {ev.max_steps} ({ev.max_steps_source}), loops broken "
            f"{ev.loops_broken}, waits broken {ev.waits_broken}, gave way {ev.gave_way}, "
            f"held back {ev.held_back}") + route_line(data)
    if args.verbose:
        line += "\n" + "\n".join(f"  {sentence}" for sentence in explain_counters(data))
    return _print_evaluation(args, data, start, policy, line)


def _print_evaluation(args: argparse.Namespace, data: dict[str, Any], start: float, policy: Any, line: str) -> int:
    """`warehouse evaluate`'s output: `data` with the seconds since `start`, the policy file and its
    strategy, as JSON with ``--json``, else the `line`."""
    data["seconds"] = round(time.perf_counter() - start, 3)
    data["policy"] = None if args.policy is None else str(args.policy)
    data["strategy"] = None if policy is None else policy.metadata["strategy"]
    print(json.dumps(data, indent=2) if args.json else line)
    return 0


def _run_lifelong(args: argparse.Namespace, min_dist: float) -> int:
    """`warehouse evaluate --lifelong TICKS`: throughput of the served fleet (`warehouse.lifelong`)."""
    for flag, value in (("--episodes", args.episodes), ("--starts", args.starts), ("--max-steps", args.max_steps),
                        *((option, getattr(args, param)) for option, param in GREEDY_OPTIONS)):
        if value is not None:
            raise UsageError(f"{flag}: not used with --lifelong (robots start on their start cells and take "
                             "tasks until the last tick)")
    if args.lifelong < 1:
        raise UsageError(f"--lifelong: must be at least 1 tick, got {args.lifelong}")
    planner = args.planner or "qtable"
    from warehouse.fleet import NEEDS_POLICY
    from warehouse.layout import resolve_layout
    from warehouse.lifelong import check_fleet, run_lifelong
    from warehouse.policy import load_policy

    layout = resolve_layout(args.layout) if args.layout else None
    if args.policy is None and planner in NEEDS_POLICY:
        raise UsageError(f"policy: the {planner} planner needs a policy file (.npz) from `warehouse train` "
                         f"({_POLICY_FREE_TEXT} run without one, on --layout)")
    policy = load_policy(args.policy, layout) if args.policy is not None else None
    if policy is not None:
        layout = policy.layout
    if layout is None:
        layout = resolve_layout(None)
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
                           seed=args.seed, on_tick=(lambda t: bar.update(1)) if bar is not None else None,
                           measure_routes=not args.no_route_metrics, min_dist=min_dist)
    finally:
        if bar is not None:
            bar.close()
    data = res.as_dict()
    data["peak_rss_mib"] = peak_rss_mib()
    return _print_evaluation(args, data, start, policy,
                             f"{res.ticks} lifelong ticks, {res.robots} robots, {res.humans} humans, planner "
                             f"{planner}: {res.deliveries_per_100:.2f} deliveries per 100 ticks "
                             f"({res.deliveries_per_tick:.3f} per tick; {res.deliveries} "
                             f"deliveries, {res.completed} tasks completed, {res.requeued} re-queued, {res.failed} "
                             f"failed), collisions {res.collisions}, planning {res.ms_per_tick:.2f} ms per tick "
                             f"(median {res.ms_per_tick_median:.2f}, p95 {res.ms_per_tick_p95:.2f}, max "
                             f"{res.ms_per_tick_max:.2f}; first tick {res.first_tick_ms:.1f}), "
                             f"peak memory {data['peak_rss_mib']:.0f} MiB" + route_line(data))


def peak_rss_mib() -> float:
    """The largest resident set this process has had so far, MiB (``getrusage`` ``ru_maxrss``: KiB on Linux,
    bytes on macOS)."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return round(peak / (1024 * 1024) if sys.platform == "darwin" else peak / 1024, 1)
